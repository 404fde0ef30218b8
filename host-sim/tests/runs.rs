//! Whole runs: robots walk, hear each other, get ARK fixes at the model's period.

use host_sim::experiment::ExperimentFile;
use host_sim::sim::simulate;

#[test]
fn hd100_run_has_the_ark_period_and_moving_robots() {
    let mut f = ExperimentFile::paper(&["hd100".into()]).unwrap();
    f.duration_s = 60;
    f.runs = 1;
    let exp = f.resolve().unwrap();
    let (result, stats) = simulate(&exp, &exp.scenarios[0], 0).unwrap();
    // max(1 s, 100 x 0.05 / 3 s) = 1.667 s: 36 fixes per robot in 60 s (one more for some).
    let per_robot = stats.fixes as f64 / 100.0;
    assert!((36.0..=37.0).contains(&per_robot), "{per_robot} fixes per robot");
    // Robots drive at most 1 cm/s; the walk keeps them going most of the time.
    let mm_per_robot_s = stats.driven_mm as f64 / 6000.0;
    assert!(mm_per_robot_s > 4.0 && mm_per_robot_s < 10.6, "{mm_per_robot_s} mm/s");
    // Broadcasts about every 16 ticks (0.516 s): ~1.9 sends per robot-second at most.
    let sends = stats.frames_sent as f64 / 6000.0;
    assert!(sends > 1.2 && sends < 1.95, "{sends} frames per robot-second");
    assert!(stats.receptions > 0 && stats.pushes > 0);
    // Buffers fill: at the end, AN's quorum count at G = 1.00, tau = 0.50 is most robots.
    let (n_g, n_tau, d) = (13, 51, 60);
    let (config, g, tau) = (0usize, 12usize, 0usize); // AN, G = 1.00, tau = 0.50
    let idx = ((config * n_g + g) * n_tau + tau) * d + (d - 1);
    assert!(result.quorum_counts[idx] > 50, "{}", result.quorum_counts[idx]);
}

#[test]
fn hd25_fixes_every_second() {
    let mut f = ExperimentFile::paper(&["hd25".into()]).unwrap();
    f.duration_s = 40;
    f.runs = 1;
    let exp = f.resolve().unwrap();
    let (_, stats) = simulate(&exp, &exp.scenarios[0], 3).unwrap();
    let per_robot = stats.fixes as f64 / 25.0;
    assert!((40.0..=41.0).contains(&per_robot), "{per_robot}");
}
