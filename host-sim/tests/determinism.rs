//! A seed fixes every output byte, whatever the thread count.

mod common_support;

use common_support::{assert_same_tree, small_experiment, tree};
use host_sim::sweep::{sweep, SweepOptions};

fn opts(out: &std::path::Path, jobs: usize) -> SweepOptions {
    SweepOptions {
        out: out.into(),
        jobs,
        resume: false,
        progress: false,
        stop_after: None,
        skip_figures: true,
        trace: Vec::new(),
        shard: None,
    }
}

#[test]
fn jobs_1_and_jobs_2_give_identical_bytes() {
    let exp = small_experiment(4, 40).resolve().unwrap();
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let ra = sweep(&exp, &opts(a.path(), 1)).unwrap();
    let rb = sweep(&exp, &opts(b.path(), 2)).unwrap();
    assert!(ra.complete && rb.complete);
    assert_eq!(ra.simulated, 8);
    assert_same_tree(a.path(), b.path());
    let t = tree(a.path());
    assert!(
        t.keys().any(|k| k.ends_with(".csv")),
        "no tables written: {:?}",
        t.keys().collect::<Vec<_>>()
    );
    assert_eq!(t.keys().filter(|k| k.ends_with(".qsrun")).count(), 8);
}

#[test]
fn another_seed_changes_the_runs() {
    let mut f = small_experiment(1, 30);
    f.scenarios.truncate(1);
    let exp1 = f.resolve().unwrap();
    f.seed += 1;
    let exp2 = f.resolve().unwrap();
    let (r1, _) = host_sim::sim::simulate(&exp1, &exp1.scenarios[0], 0).unwrap();
    let (r2, _) = host_sim::sim::simulate(&exp2, &exp2.scenarios[0], 0).unwrap();
    let (r1b, _) = host_sim::sim::simulate(&exp1, &exp1.scenarios[0], 0).unwrap();
    assert_eq!(r1, r1b);
    assert_ne!(r1.quorum_levels, r2.quorum_levels);
}

/// The earlier model of the paper's text stays a working, deterministic option: jobs 1 and 2
/// agree, and it differs from the authors' model on the same seed.
#[test]
fn the_paper_text_model_is_deterministic_and_distinct() {
    let mut f = small_experiment(2, 40);
    f.model = "paper-text".into();
    f.actuator_noise = 0.05;
    f.drift_deg_s = 2.0;
    let exp = f.resolve().unwrap();
    assert_eq!(exp.model, host_sim::experiment::Model::PaperText);
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    assert!(sweep(&exp, &opts(a.path(), 1)).unwrap().complete);
    assert!(sweep(&exp, &opts(b.path(), 2)).unwrap().complete);
    assert_same_tree(a.path(), b.path());
    let authors = small_experiment(2, 40).resolve().unwrap();
    let (pt, _) = host_sim::sim::simulate(&exp, &exp.scenarios[0], 0).unwrap();
    let (au, _) = host_sim::sim::simulate(&authors, &authors.scenarios[0], 0).unwrap();
    assert_ne!(pt.quorum_levels, au.quorum_levels);
    // A misspelt model is refused by name.
    let mut bad = small_experiment(1, 10);
    bad.model = "paper".into();
    assert_eq!(bad.resolve().unwrap_err().field, "model");
}
