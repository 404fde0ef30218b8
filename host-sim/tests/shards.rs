//! Shards into one directory, then `host-sim merge`, give the same bytes as one machine; the
//! merge refuses to write anything while runs are missing or damaged; a shard of another
//! experiment or another split is refused. Through the binary, as a cluster job runs it.

mod common_support;

use std::path::Path;
use std::process::{Command, Output};

use common_support::assert_same_tree;

/// 3 scenarios x 3 runs x 30 s: 9 units, split 4 ways as 3 + 2 + 2 + 2.
const EXPERIMENT: [&str; 6] = ["reproduce", "--runs", "3", "--duration", "30", "--quiet"];

fn host_sim(args: &[&str], out: &Path) -> Output {
    // The test may itself run inside a Slurm job: only the variables a case sets apply.
    let mut c = Command::new(env!("CARGO_BIN_EXE_host-sim"));
    for (k, _) in std::env::vars().filter(|(k, _)| k.starts_with("SLURM_")) {
        c.env_remove(k);
    }
    c.args(args).arg("--out").arg(out).output().unwrap()
}

fn shard(i: u32, extra: &[&str], out: &Path) -> Output {
    let s = format!("{i}/4");
    let mut args = EXPERIMENT.to_vec();
    args.extend_from_slice(&["--shard", &s]);
    args.extend_from_slice(extra);
    host_sim(&args, out)
}

fn merge(out: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_host-sim"))
        .arg("merge")
        .arg(out)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn run_files(out: &Path) -> Vec<String> {
    let mut v = Vec::new();
    for s in ["hd100", "hd25", "ld25"] {
        if let Ok(d) = std::fs::read_dir(out.join("runs").join(s)) {
            v.extend(d.map(|e| format!("{s}/{}", e.unwrap().file_name().to_string_lossy())));
        }
    }
    v.sort();
    v
}

fn outputs_written(out: &Path) -> bool {
    [
        "quorum_map.csv",
        "summary.md",
        "manifest.json",
        "fig_latency.png",
    ]
    .iter()
    .any(|f| out.join(f).exists())
}

#[test]
fn four_shards_and_a_merge_equal_one_machine() {
    let (whole, parts) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let o = host_sim(&EXPERIMENT, whole.path());
    assert!(o.status.success(), "{}", stderr(&o));

    // Shard 2: units 1, 5 of hd25 (0-2), ld25 (3-5), hd100 (6-8).
    let o = shard(2, &[], parts.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("shard 2/4: 2 of its 2 runs simulated"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        run_files(parts.path()),
        ["hd25/run-00001.qsrun", "ld25/run-00002.qsrun"]
    );
    assert_eq!(
        std::fs::read_to_string(parts.path().join("shards.toml")).unwrap(),
        "count = 4\n"
    );

    // The merge lists what is missing, names the shards that own it, and writes nothing.
    let o = merge(parts.path());
    assert!(!o.status.success());
    let msg = stderr(&o);
    assert!(msg.contains("7 of 9 runs are missing"), "{msg}");
    assert!(
        msg.contains("hd25 run 0 (absent)") && msg.contains("hd100 runs 0-2 (absent)"),
        "{msg}"
    );
    assert!(msg.contains("shard 1/4, 3/4, 4/4"), "{msg}");
    assert!(!outputs_written(parts.path()));

    // A shard of another experiment, or of another split, is refused before it simulates.
    let o = host_sim(
        &[
            "reproduce",
            "--runs",
            "3",
            "--duration",
            "31",
            "--quiet",
            "--shard",
            "1/4",
        ],
        parts.path(),
    );
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("different experiment than this shard 1/4"),
        "{}",
        stderr(&o)
    );
    let o = host_sim(
        &[
            "reproduce",
            "--runs",
            "3",
            "--duration",
            "30",
            "--quiet",
            "--shard",
            "1/3",
        ],
        parts.path(),
    );
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("split into 4 shards") && stderr(&o).contains("pass --shard I/4"),
        "{}",
        stderr(&o)
    );
    assert_eq!(run_files(parts.path()).len(), 2);

    // Shard 3 from a Slurm array's environment: --array=5-8, task 7 is the third.
    let mut c = Command::new(env!("CARGO_BIN_EXE_host-sim"));
    c.args(EXPERIMENT).arg("--out").arg(parts.path());
    for (k, v) in [
        ("SLURM_ARRAY_TASK_ID", "7"),
        ("SLURM_ARRAY_TASK_MIN", "5"),
        ("SLURM_ARRAY_TASK_MAX", "8"),
        ("SLURM_ARRAY_TASK_COUNT", "4"),
    ] {
        c.env(k, v);
    }
    c.env_remove("SLURM_ARRAY_TASK_STEP");
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("shard 3/4"), "{}", stderr(&o));

    for i in [4, 1] {
        let o = shard(i, &[], parts.path());
        assert!(o.status.success(), "{}", stderr(&o));
    }
    assert_eq!(run_files(parts.path()).len(), 9);
    // A shard run again keeps its finished runs.
    let o = shard(1, &[], parts.path());
    assert!(
        stderr(&o).contains("0 of its 3 runs simulated, 3 reused"),
        "{}",
        stderr(&o)
    );

    // A damaged run is named and blocks the merge too.
    let victim = parts.path().join("runs/hd100/run-00001.qsrun");
    let good = std::fs::read(&victim).unwrap();
    std::fs::write(&victim, &good[..good.len() / 2]).unwrap();
    let o = merge(parts.path());
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("hd100 run 1 (damaged: run file: checksum mismatch)")
            && stderr(&o).contains("shard 4/4"),
        "{}",
        stderr(&o)
    );
    assert!(!outputs_written(parts.path()));
    std::fs::write(&victim, &good).unwrap();

    let o = merge(parts.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        parts.path().join("quorum_map.csv").is_file()
            && parts.path().join("fig_latency.svg").is_file()
    );
    // Byte for byte: run files, CSVs, summary and figures. Only the manifest (wall time) and
    // the shard count differ.
    std::fs::remove_file(parts.path().join("shards.toml")).unwrap();
    assert_same_tree(whole.path(), parts.path());
}

/// Any split, shards run at the same time into one directory (racing to write
/// `experiment.toml` and `shards.toml`), merges to the bytes of one machine.
#[test]
fn concurrent_shards_of_any_split_equal_one_machine() {
    use host_sim::shard::Shard;
    use host_sim::sweep::{sweep, SweepOptions};

    let exp = common_support::small_experiment(3, 20).resolve().unwrap();
    let opts = |out: &Path, shard: Option<Shard>| SweepOptions {
        out: out.into(),
        jobs: 1,
        resume: false,
        progress: false,
        stop_after: None,
        skip_figures: true,
        trace: Vec::new(),
        shard,
    };
    let whole = tempfile::tempdir().unwrap();
    assert!(sweep(&exp, &opts(whole.path(), None)).unwrap().complete);
    for count in [1, 2, 5, 8] {
        let parts = tempfile::tempdir().unwrap();
        let reports: Vec<_> = std::thread::scope(|s| {
            let handles: Vec<_> = (1..=count)
                .map(|i| {
                    let o = opts(parts.path(), Some(Shard::new(i, count).unwrap()));
                    let exp = &exp;
                    s.spawn(move || sweep(exp, &o).unwrap())
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        // 6 units: every shard simulated its own, none merged.
        assert_eq!(
            reports.iter().map(|r| r.simulated).sum::<usize>(),
            6,
            "{count} shards"
        );
        assert!(reports.iter().all(|r| !r.complete && r.reused == 0));
        host_sim::merge::merge_directory(parts.path(), true).unwrap();
        std::fs::remove_file(parts.path().join("shards.toml")).unwrap();
        assert_same_tree(whole.path(), parts.path());
    }
}
