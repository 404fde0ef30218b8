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
    // max(1 s, 100 x 0.05 / 3 s) = 1.667 s, served at the first step after it: every 1.7 s,
    // all robots together (init, state, then fixes): 35 messages per robot in 60 s.
    assert_eq!(stats.fixes, 35 * 100, "ARK messages");
    // Robots drive at most 1 cm/s; the walk keeps them going most of the time.
    let mm_per_robot_s = stats.driven_mm as f64 / 6000.0;
    assert!(
        mm_per_robot_s > 4.0 && mm_per_robot_s < 10.6,
        "{mm_per_robot_s} mm/s"
    );
    // Broadcasts about every 16 ticks (0.516 s): ~1.9 sends per robot-second at most.
    let sends = stats.frames_sent as f64 / 6000.0;
    assert!(
        sends > 1.2 && sends < 1.95,
        "{sends} frames per robot-second"
    );
    assert!(stats.receptions > 0 && stats.pushes > 0);
    // Buffers fill: at the end, AN's quorum count at G = 1.00, tau = 0.50 is most robots.
    let (n_g, n_tau, d) = (13, 51, 60);
    let (config, g, tau) = (0usize, 12usize, 0usize); // AN, G = 1.00, tau = 0.50
    let idx = ((config * n_g + g) * n_tau + tau) * d + (d - 1);
    let count = result.quorum_levels.counts()[idx];
    assert!(count > 50, "{count}");
}

#[test]
fn hd25_fixes_every_second() {
    let mut f = ExperimentFile::paper(&["hd25".into()]).unwrap();
    f.duration_s = 40;
    f.runs = 1;
    let exp = f.resolve().unwrap();
    let (_, stats) = simulate(&exp, &exp.scenarios[0], 3).unwrap();
    assert_eq!(stats.fixes, 40 * 25, "one ARK message per robot per second");
}

/// The authors' start-up: ARK's init (1.7 s) and state (3.4 s) messages first, the first fix
/// at 5.1 s at N = 100. Nobody moves or broadcasts before it; then all robots start together.
#[test]
fn no_walking_or_broadcasting_before_the_first_fix() {
    use host_sim::sim::simulate_traced;
    use host_sim::trace::TraceRecorder;
    use qs_core::trace::{TraceHeader, TraceInput};
    let mut f = ExperimentFile::paper(&["hd100".into()]).unwrap();
    f.duration_s = 8;
    let exp = f.resolve().unwrap();
    let ids: Vec<u16> = (0..100).collect();
    let mut rec = TraceRecorder::new(100, &ids);
    simulate_traced(&exp, &exp.scenarios[0], 2, &mut rec).unwrap();
    // 5.1 s = step 51 = kilo-tick 51 * 31 / 10 = 158.
    let first_fix_tick = 158;
    for (id, bytes) in rec.traces() {
        let header = TraceHeader::decode(bytes).unwrap();
        let sink =
            qs_core::behaviour::SingleSensor::<u16, 99>::for_params(&header.params, header.seed)
                .unwrap();
        let mut robot: qs_core::Behaviour<_, ()> =
            qs_core::Behaviour::new(header.params, sink, header.seed).unwrap();
        let mut at = TraceHeader::LEN;
        let (mut ark_frames, mut first_attempt, mut first_motion) = (Vec::new(), None, None);
        while at < bytes.len() {
            let (input, len) = TraceInput::decode(&bytes[at..]).unwrap();
            at += len;
            qs_core::trace::apply(&mut robot, &input, ());
            let m = robot.motors();
            if m.left > 0 || m.right > 0 {
                first_motion.get_or_insert(input.now());
            }
            match input {
                TraceInput::Frame { now, bytes, .. } if bytes[9] <= 1 => {
                    ark_frames.push((now, bytes[9]))
                }
                TraceInput::Transmitted { now } | TraceInput::ChannelBusy { now } => {
                    first_attempt.get_or_insert(now);
                }
                _ => {}
            }
        }
        // Init and state (type 0, three-in-one), then fixes (type 1).
        assert_eq!(
            ark_frames[..3],
            [(52, 0), (105, 0), (first_fix_tick, 1)],
            "robot {id}"
        );
        assert_eq!(
            first_attempt,
            Some(first_fix_tick),
            "robot {id}: first attempt"
        );
        assert_eq!(
            first_motion,
            Some(first_fix_tick),
            "robot {id}: first motion"
        );
    }
}
