//! The output-bytes guard: a small paper grid (all three scenarios, all 21 configurations x 13 G
//! x 51 tau, 3 runs of 120 s) must write the same CSV tables and summary, byte for byte, as the
//! SHA-256 list in `tests/data/output_checksums.sha256` records. An optimisation must leave it
//! green. Only an intended model change regenerates the list:
//!
//! ```sh
//! QS_BLESS_CHECKSUMS=1 cargo test --release -p host-sim --test output_checksums
//! ```
//!
//! and the commit says why the outputs changed. The list is in `sha256sum` format, so
//! `sha256sum -c` in the output directory of
//! `host-sim reproduce --runs 3 --duration 120 --no-figures` checks it too.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use host_sim::experiment::ExperimentFile;
use host_sim::sweep::{sweep, SweepOptions};
use sha2::{Digest, Sha256};

const RUNS: u32 = 3;
const DURATION_S: u32 = 120;

fn list_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/output_checksums.sha256")
}

/// SHA-256 of every CSV table and of summary.md in `dir`, by file name.
fn checksums(dir: &Path) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if p.is_file() && (name.ends_with(".csv") || name == "summary.md") {
            let digest = Sha256::digest(std::fs::read(&p).unwrap());
            let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
            out.insert(name, hex);
        }
    }
    out
}

fn render(sums: &BTreeMap<String, String>) -> String {
    sums.iter()
        .map(|(name, hex)| format!("{hex}  {name}\n"))
        .collect()
}

#[test]
fn small_paper_grid_outputs_match_the_committed_checksums() {
    let mut f = ExperimentFile::paper(&[]).unwrap();
    f.runs = RUNS;
    f.duration_s = DURATION_S;
    let exp = f.resolve().unwrap();
    assert_eq!(exp.scenarios.len(), 3);
    for sc in &exp.scenarios {
        assert_eq!(
            (
                sc.shape.configs.len(),
                sc.shape.g_percents.len(),
                sc.shape.tau_percents.len()
            ),
            (21, 13, 51),
            "{}: not the paper's whole grid",
            sc.shape.scenario
        );
    }
    let out = tempfile::tempdir().unwrap();
    let opts = SweepOptions {
        out: out.path().into(),
        jobs: 2,
        resume: false,
        progress: false,
        stop_after: None,
        skip_figures: true,
        trace: Vec::new(),
        shard: None,
    };
    let report = sweep(&exp, &opts).unwrap();
    assert!(report.complete);
    let got = checksums(out.path());
    for table in [
        "diversity.csv",
        "quorum_map.csv",
        "isolines.csv",
        "latency.csv",
        "resilience.csv",
        "km_curve.csv",
        "summary.md",
    ] {
        assert!(
            got.contains_key(table),
            "{table} was not written: {:?}",
            got.keys()
        );
    }
    let text = render(&got);
    if std::env::var_os("QS_BLESS_CHECKSUMS").is_some() {
        std::fs::write(list_path(), &text).unwrap();
        eprintln!("wrote {}:\n{text}", list_path().display());
        return;
    }
    let want = std::fs::read_to_string(list_path()).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; generate it with QS_BLESS_CHECKSUMS=1 (only for an intended model change)",
            list_path().display()
        )
    });
    if text != want {
        // Keep the outputs for a look at what changed.
        let kept = std::env::temp_dir().join("qs-output-checksums-mismatch");
        let _ = std::fs::remove_dir_all(&kept);
        std::fs::create_dir_all(&kept).unwrap();
        for name in got.keys() {
            std::fs::copy(out.path().join(name), kept.join(name)).unwrap();
        }
        panic!(
            "the small grid's outputs changed (outputs kept in {}):\nwanted:\n{want}\ngot:\n{text}\n\
             If the model change is intended, regenerate with QS_BLESS_CHECKSUMS=1 and say so in the commit.",
            kept.display()
        );
    }
}
