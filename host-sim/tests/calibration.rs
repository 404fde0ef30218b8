//! The world against the authors' own measurements: robot frames received and own successful
//! transmissions per robot-second (t >= 100 s), which their ARGoS code gives as HD25 6.47 /
//! 1.55, LD25 2.14 / -, HD100 6.59 / 1.43 (means over seeds). The parity issue asks for 5 %.
//! The runs are seeded, so this is exact and repeatable: it fails when a model change moves
//! the world away from theirs (`host-sim bench --single --runs 8` prints the same figures).

use host_sim::bench::{timed_experiment, Configurations};
use host_sim::metrics::paper;
use host_sim::sim::simulate;

const RUNS: u32 = 8;

/// (frames received, own successful sends) per robot-second after t = 100 s, over `RUNS` runs.
fn rates(scenario: &str) -> (f64, f64) {
    // `bench --single`'s experiment: AN, G = 0.76, tau = 0.70, the paper's 900 s.
    let f = timed_experiment(scenario, RUNS, paper::DURATION_S, Configurations::Single).unwrap();
    let exp = f.resolve().unwrap();
    let exp = &exp;
    let stats: Vec<_> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..2u32)
            .map(|half| {
                s.spawn(move || {
                    (half..RUNS)
                        .step_by(2)
                        .map(|r| simulate(exp, &exp.scenarios[0], r).unwrap().1)
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    let late_s: u64 = stats.iter().map(|s| s.late_robot_s).sum();
    let rx: u64 = stats.iter().map(|s| s.late_receptions).sum();
    let tx: u64 = stats.iter().map(|s| s.late_frames_sent).sum();
    (rx as f64 / late_s as f64, tx as f64 / late_s as f64)
}

fn within_5_percent(what: &str, here: f64, authors: f64) {
    let off = here / authors - 1.0;
    eprintln!(
        "{what}: {here:.3} here, {authors} the authors ({:+.1} %)",
        off * 100.0
    );
    assert!(off.abs() <= 0.05, "{what}: {here:.3} against {authors}");
}

#[test]
fn hd25_rates_match_the_authors() {
    let (rx, tx) = rates("hd25");
    within_5_percent("hd25 received", rx, 6.47);
    within_5_percent("hd25 sent", tx, 1.55);
}

#[test]
fn ld25_rates_match_the_authors() {
    let (rx, _) = rates("ld25");
    within_5_percent("ld25 received", rx, 2.14);
}

#[test]
fn hd100_rates_match_the_authors() {
    let (rx, tx) = rates("hd100");
    within_5_percent("hd100 received", rx, 6.59);
    within_5_percent("hd100 sent", tx, 1.43);
}
