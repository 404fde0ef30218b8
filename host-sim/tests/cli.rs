//! The command line: the paper's reproduce command from scratch, and config errors.

use std::process::Command;

fn host_sim() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-sim"))
}

#[test]
fn reproduce_three_hd25_runs() {
    let out = tempfile::tempdir().unwrap();
    let status = host_sim()
        .args([
            "reproduce",
            "--runs",
            "3",
            "--scenario",
            "hd25",
            "--duration",
            "30",
            "--quiet",
            "--no-figures",
            "--out",
        ])
        .arg(out.path())
        .status()
        .unwrap();
    assert!(status.success());
    for run in 0..3 {
        assert!(out
            .path()
            .join(format!("runs/hd25/run-{run:05}.qsrun"))
            .is_file());
    }
    assert!(out.path().join("experiment.toml").is_file());
    assert!(std::fs::read_dir(out.path()).unwrap().any(|e| e
        .unwrap()
        .path()
        .extension()
        .is_some_and(|x| x == "csv")));
}

#[test]
fn unknown_scenario_and_bad_fields_are_named() {
    let o = host_sim()
        .args(["reproduce", "--scenario", "hd26", "--runs", "1"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("hd26"));

    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("x.toml");
    std::fs::write(
        &cfg,
        "runs = 2\nsteps_per_second = 0\n[[scenarios]]\nname = \"a\"\nrobots = 25\nwidth_m = 0.5\n",
    )
    .unwrap();
    let o = host_sim()
        .args(["run", "--quiet", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(dir.path().join("o"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("steps_per_second"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );

    std::fs::write(&cfg, "runs = \"two\"\n").unwrap();
    let o = host_sim()
        .args(["run", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("runs"));
}

#[test]
fn custom_run_from_toml() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("x.toml");
    std::fs::write(
        &cfg,
        "runs = 2\nduration_s = 20\ncontention = \"csma\"\ndrop_probability = 0.1\n\
         [[scenarios]]\nname = \"rect\"\nrobots = 20\nwidth_m = 0.6\nheight_m = 0.4\nbuffer_max = 19\n\
         [[scenarios.protocols]]\nprotocol = \"an\"\n[[scenarios.protocols]]\nprotocol = \"an-tk\"\nt_m_s = 120\nk = 4\n",
    )
    .unwrap();
    let out = dir.path().join("o");
    let o = host_sim()
        .args(["run", "--quiet", "--no-figures", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("runs/rect/run-00001.qsrun").is_file());
}

#[test]
fn the_example_experiment_resolves() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/example.toml"
    ))
    .unwrap();
    let exp = host_sim::experiment::ExperimentFile::from_toml(&text)
        .unwrap()
        .resolve()
        .unwrap();
    assert_eq!(exp.scenarios.len(), 2);
    assert_eq!(exp.scenarios[0].protocols.len(), 21);
    assert_eq!(exp.scenarios[1].protocols.len(), 4);
}

/// The figures of a bench line after the timings (receptions, distance driven, calibration),
/// which depend on the trajectories only.
fn trajectory_figures(stdout: &str) -> Vec<String> {
    stdout
        .lines()
        .filter(|l| l.trim_start().starts_with("hd25:"))
        .map(|l| {
            l.split_once("run, ")
                .map_or(l, |(_, rest)| rest)
                .to_string()
        })
        .collect()
}

#[test]
fn bench_single_times_one_configuration_on_the_same_trajectories() {
    let args = [
        "bench",
        "--runs",
        "1",
        "--jobs",
        "1",
        "--duration",
        "120",
        "--scenario",
        "hd25",
    ];
    let single = host_sim().args(args).arg("--single").output().unwrap();
    assert!(
        single.status.success(),
        "{}",
        String::from_utf8_lossy(&single.stderr)
    );
    let single = String::from_utf8(single.stdout).unwrap();
    assert!(
        single
            .lines()
            .next()
            .unwrap()
            .contains("1 configuration (AN, G = 0.76, tau = 0.70)"),
        "{single}"
    );
    assert!(
        single.contains("robot-s per wall-s (") && single.contains("per core-s)"),
        "{single}"
    );
    assert!(!single.contains("full grid"), "{single}");

    let bank = host_sim().args(args).output().unwrap();
    assert!(bank.status.success());
    let bank = String::from_utf8(bank.stdout).unwrap();
    assert!(
        bank.lines()
            .next()
            .unwrap()
            .contains("21 configurations x 13 G x 51 tau"),
        "{bank}"
    );
    // The bank observes the robots and never steers them: one configuration sees the same
    // world, channel, transmissions and contact-solver work (speed, calibration and solver
    // lines).
    let (s, b) = (trajectory_figures(&single), trajectory_figures(&bank));
    assert_eq!(s.len(), 3, "{single}");
    assert_eq!(s, b);
}
