//! The helper scripts in `host-sim/scripts` that run host-sim: what they print and refuse.

use std::process::{Command, Output};

fn ab(args: &[&str]) -> Output {
    Command::new("bash")
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/ab.sh"))
        .args(args)
        .output()
        .expect("bash runs")
}

/// `ab.sh` runs both builds' `bench` every round and prints, per scenario, both medians and
/// the rounds' ratios (a build against itself here: the figures are not checked, their form
/// is).
#[test]
fn ab_compares_two_builds_round_by_round() {
    let bin = env!("CARGO_BIN_EXE_host-sim");
    let out = ab(&[
        "--rounds",
        "3",
        bin,
        bin,
        "--single",
        "--runs",
        "1",
        "--jobs",
        "1",
        "--duration",
        "5",
        "--scenario",
        "ld25",
        "--scenario",
        "hd25",
    ]);
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert_eq!(stderr.matches("ab: round ").count(), 3, "{stderr}");
    for scenario in ["ld25", "hd25"] {
        let line = stdout
            .lines()
            .find(|l| l.starts_with(&format!("{scenario}: OLD median ")))
            .unwrap_or_else(|| panic!("no {scenario} line in:\n{stdout}"));
        assert!(line.ends_with(" of 3"), "{line}");
        let medians: Vec<f64> = line
            .split(" median ")
            .skip(1)
            .map(|m| m.split([',', ' ']).next().unwrap().parse().unwrap())
            .collect();
        assert_eq!(medians.len(), 3, "{line}");
        assert!(medians.iter().all(|&m| m > 0.0), "{line}");
    }
}

/// Without `--runs` or `--jobs` among its bench arguments, `ab.sh` times two runs on one thread
/// (issue 13's measure), and never passes either twice (bench refuses that).
#[test]
fn ab_times_two_runs_on_one_thread_unless_told() {
    let bin = env!("CARGO_BIN_EXE_host-sim");
    let header = |args: &[&str]| {
        let out = ab(args);
        let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(out.status.success(), "{args:?}: {stdout}");
        stdout.lines().next().unwrap_or_default().to_string()
    };
    let common = [
        "--rounds",
        "1",
        bin,
        bin,
        "--single",
        "--duration",
        "5",
        "--scenario",
        "ld25",
    ];
    let plain = header(&common);
    assert!(
        plain.contains("bench --single --duration 5 --scenario ld25 --runs 2 --jobs 1"),
        "{plain}"
    );
    let told = header(&[&common[..], &["--runs=1", "--jobs", "2"]].concat());
    assert!(
        told.ends_with(&format!("--runs=1 --jobs 2, OLD {bin}, NEW {bin}")),
        "{told}"
    );
}

#[test]
fn ab_refuses_what_it_cannot_time() {
    let bin = env!("CARGO_BIN_EXE_host-sim");
    let refused = |args: &[&str], code: i32, says: &str| {
        let out = ab(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(code), "{args:?}: {stderr}");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
    };
    refused(&["--rounds", "0", bin, bin], 2, "whole number above 0");
    refused(&["--rounds", "x", bin, bin], 2, "whole number above 0");
    refused(&[bin], 2, "usage");
    refused(&["/nonexistent/host-sim", bin], 2, "not an executable");
    // A bench that fails stops the comparison with its error.
    refused(
        &["--rounds", "1", bin, bin, "--runs", "zero"],
        1,
        "bench --runs zero --jobs 1 failed",
    );
}
