//! An interrupted sweep, resumed, equals an uninterrupted one; damaged run files are redone, and
//! so are intact ones of another build or experiment (stale), which the merge also refuses.

mod common_support;

use common_support::{assert_same_tree, small_experiment};
use host_sim::runfile::{self, ModelFingerprint};
use host_sim::sweep::{experiment_text, run_path, sweep, SweepOptions};

fn opts(out: &std::path::Path, resume: bool, stop_after: Option<usize>) -> SweepOptions {
    SweepOptions {
        out: out.into(),
        jobs: 2,
        resume,
        progress: false,
        stop_after,
        skip_figures: true,
        trace: Vec::new(),
        shard: None,
    }
}

#[test]
fn interrupted_and_resumed_equals_uninterrupted() {
    let exp = small_experiment(3, 30).resolve().unwrap();
    let (whole, parts) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    assert!(
        sweep(&exp, &opts(whole.path(), false, None))
            .unwrap()
            .complete
    );

    let first = sweep(&exp, &opts(parts.path(), false, Some(2))).unwrap();
    assert!(!first.complete);
    assert_eq!(first.simulated, 2);
    // Without --resume the directory is refused rather than overwritten.
    assert!(sweep(&exp, &opts(parts.path(), false, None)).is_err());
    // A crash mid-write leaves a temporary file and maybe a damaged run file.
    let damaged = run_path(parts.path(), "tiny10", 2);
    std::fs::write(&damaged, b"QSRUN\0\0\x01 truncated").unwrap();
    std::fs::write(damaged.with_extension("tmp"), b"partial").unwrap();
    let second = sweep(&exp, &opts(parts.path(), true, Some(1))).unwrap();
    assert!(!second.complete);
    assert_eq!(second.reused, 2);
    let third = sweep(&exp, &opts(parts.path(), true, None)).unwrap();
    assert!(third.complete);
    assert_eq!(third.reused + third.simulated, 6);
    // The damaged run was simulated again; its atomic write replaced the stale temporary.
    assert!(!damaged.with_extension("tmp").exists());
    assert_same_tree(whole.path(), parts.path());
}

#[test]
fn resume_refuses_another_experiment() {
    let exp = small_experiment(1, 10).resolve().unwrap();
    let dir = tempfile::tempdir().unwrap();
    assert!(
        sweep(&exp, &opts(dir.path(), false, None))
            .unwrap()
            .complete
    );
    let mut other = small_experiment(1, 10);
    other.seed = 7;
    let e = sweep(&other.resolve().unwrap(), &opts(dir.path(), true, None)).unwrap_err();
    assert!(e.to_string().contains("different experiment"), "{e}");
}

#[test]
fn stale_run_files_are_redone_and_counted_and_never_merged() {
    let exp = small_experiment(2, 20).resolve().unwrap();
    let (whole, dir) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    assert!(
        sweep(&exp, &opts(whole.path(), false, None))
            .unwrap()
            .complete
    );
    assert!(
        sweep(&exp, &opts(dir.path(), false, None))
            .unwrap()
            .complete
    );
    let current = ModelFingerprint::current(&experiment_text(&exp.file).unwrap());
    // Two intact runs, as another build (model source) and another crate version made them.
    let builds = [
        ModelFingerprint {
            source_hash: current.source_hash ^ 1,
            ..current.clone()
        },
        ModelFingerprint {
            crate_version: "0.0.0".into(),
            ..current.clone()
        },
    ];
    for (path, fp) in [
        run_path(dir.path(), "small25", 1),
        run_path(dir.path(), "tiny10", 0),
    ]
    .iter()
    .zip(&builds)
    {
        let (found, run) = runfile::read(path).unwrap();
        assert_eq!(found, current);
        runfile::write_atomic(path, &runfile::encode(&run, fp)).unwrap();
    }
    // The merge names a stale run and writes nothing.
    let e = host_sim::merge::merge(&exp, dir.path()).unwrap_err();
    assert!(
        e.to_string()
            .contains("small25 run 1 (damaged: stale: made by host-sim"),
        "{e}"
    );
    let again = sweep(&exp, &opts(dir.path(), true, None)).unwrap();
    assert!(again.complete);
    assert_eq!((again.stale, again.simulated, again.reused), (2, 2, 2));
    assert_eq!(
        runfile::read(&run_path(dir.path(), "tiny10", 0)).unwrap().0,
        current
    );
    assert_same_tree(whole.path(), dir.path());
}
