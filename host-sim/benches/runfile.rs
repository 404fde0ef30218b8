//! A run file's two hot paths, on a real HD100 run of the paper's grid (21 configurations x 13
//! G x 51 tau, 900 s, N = 100; simulated once, about two seconds): the sweep's write
//! (`runfile::encode_into`: the body, zstd, the CRC) and the merge's read
//! (`runfile::decode_adding_changes`: the checksum, zstd, every level change added into the
//! scenario's sums). `cargo bench -p host-sim --bench runfile -- --warm-up-time 1
//! --measurement-time 5`

use criterion::{criterion_group, criterion_main, Criterion};
use host_sim::experiment::ExperimentFile;
use host_sim::runfile::{self, ModelFingerprint};

fn write_and_read(c: &mut Criterion) {
    let exp = ExperimentFile::paper(&["hd100".to_string()])
        .and_then(|f| f.resolve())
        .expect("the paper's hd100");
    let (run, _) = host_sim::sim::simulate(&exp, &exp.scenarios[0], 0).expect("run 0 of hd100");
    let fingerprint = ModelFingerprint::current("bench");
    let mut file = Vec::new();
    runfile::encode_into(&run, &fingerprint, &mut file);
    eprintln!(
        "hd100 run 0: {} counts coded in {} bytes, file {} bytes",
        run.quorum_levels.len(),
        run.quorum_levels.coded().len(),
        file.len()
    );
    c.bench_function("write an hd100 run file", |b| {
        b.iter(|| runfile::encode_into(&run, &fingerprint, &mut file))
    });
    let mut sums = vec![0u32; run.quorum_levels.len()];
    c.bench_function("read an hd100 run file into the sums", |b| {
        b.iter(|| runfile::decode_adding_changes(&file, &mut sums).map(|(_, r)| r.episodes.len()))
    });
}

criterion_group!(benches, write_and_read);
criterion_main!(benches);
