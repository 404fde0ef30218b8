//! A sweep killed by SIGKILL in the middle, then resumed, equals an uninterrupted one.

mod common_support;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common_support::assert_same_tree;

fn host_sim() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-sim"))
}

const ARGS: [&str; 10] = [
    "reproduce",
    "--runs",
    "8",
    "--scenario",
    "hd25",
    "--jobs",
    "1",
    "--quiet",
    "--no-figures",
    "--out",
];

#[test]
fn killed_then_resumed_equals_uninterrupted() {
    let (whole, parts) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    assert!(host_sim()
        .args(ARGS)
        .arg(whole.path())
        .status()
        .unwrap()
        .success());

    let mut child = host_sim()
        .args(ARGS)
        .arg(parts.path())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let runs = parts.path().join("runs/hd25");
    let finished = || {
        std::fs::read_dir(&runs)
            .map(|d| {
                d.filter(|e| {
                    e.as_ref()
                        .unwrap()
                        .path()
                        .extension()
                        .is_some_and(|x| x == "qsrun")
                })
                .count()
            })
            .unwrap_or(0)
    };
    let t0 = Instant::now();
    while finished() < 2 && t0.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(5));
    }
    // Still running: this is an interruption, not a finished sweep.
    assert!(
        child.try_wait().unwrap().is_none(),
        "the sweep finished before it could be killed"
    );
    child.kill().unwrap();
    child.wait().unwrap();
    let done = finished();
    assert!((2..8).contains(&done), "{done} runs finished at the kill");
    assert!(!parts.path().join("quorum_map.csv").exists());

    let o = host_sim()
        .args(ARGS)
        .arg(parts.path())
        .arg("--resume")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let msg = String::from_utf8_lossy(&o.stderr);
    assert!(
        msg.contains(&format!("{} runs simulated, {done} reused", 8 - done)),
        "{msg}"
    );
    // A kill between write and rename can leave a temporary file; nothing else may differ.
    for e in std::fs::read_dir(&runs).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "tmp") {
            std::fs::remove_file(p).unwrap();
        }
    }
    assert_same_tree(whole.path(), parts.path());
}
