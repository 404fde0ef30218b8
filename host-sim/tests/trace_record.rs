//! Recording robots' behaviour inputs: the run is unchanged, and the traces replay into a fresh
//! qs-core behaviour consistently.

use host_sim::experiment::ExperimentFile;
use host_sim::sim::{simulate, simulate_traced};
use host_sim::trace::TraceRecorder;
use qs_core::behaviour::{Behaviour, SingleSensor};
use qs_core::trace::{apply, TraceHeader, TraceInput};

#[test]
fn traces_leave_the_run_unchanged_and_replay() {
    let mut f = ExperimentFile::paper(&["hd25".into()]).unwrap();
    f.duration_s = 60;
    let exp = f.resolve().unwrap();
    let sc = &exp.scenarios[0];
    let (plain, plain_stats) = simulate(&exp, sc, 1).unwrap();
    let mut rec = TraceRecorder::new(25, &[3, 17]);
    let (traced, traced_stats) = simulate_traced(&exp, sc, 1, &mut rec).unwrap();
    assert_eq!(plain, traced);
    assert_eq!(plain_stats, traced_stats);
    assert_eq!(rec.traces().len(), 2);

    for (id, bytes) in rec.traces() {
        let header = TraceHeader::decode(bytes).unwrap();
        assert_eq!(header.params.uid, *id);
        let sink = SingleSensor::<u16, 24>::for_params(&header.params, header.seed).unwrap();
        let mut robot: Behaviour<_, ()> = Behaviour::new(header.params, sink, header.seed).unwrap();
        let mut at = TraceHeader::LEN;
        let (mut ticks, mut frames, mut sent, mut busy) = (0u32, 0u32, 0u32, 0u32);
        let mut moving = 0u32;
        while at < bytes.len() {
            let (input, len) = TraceInput::decode(&bytes[at..]).unwrap();
            at += len;
            match input {
                TraceInput::Tick { .. } => ticks += 1,
                TraceInput::Frame { .. } => frames += 1,
                TraceInput::Poll { .. } => {}
                // The simulator only sends when the robot's own schedule says so.
                TraceInput::Transmitted { now } | TraceInput::ChannelBusy { now } => {
                    assert!(
                        robot.transmit_due(now),
                        "robot {id}: attempt at {now} while not due"
                    );
                    if matches!(input, TraceInput::Transmitted { .. }) {
                        sent += 1
                    } else {
                        busy += 1
                    }
                }
            }
            apply(&mut robot, &input, ());
            moving += (robot.motors().left > 0 || robot.motors().right > 0) as u32;
        }
        assert_eq!(at, bytes.len());
        // 60 s at 31 ticks a second; at most one send per 16 ticks (fewer where neighbours
        // contend); fixes and messages received.
        assert_eq!(ticks, 60 * 31);
        assert!(
            (40..=117).contains(&sent),
            "robot {id}: {sent} sends ({busy} busy)"
        );
        // 60 s of the authors' ARK: init, state, then a fix a second from 3 s on.
        assert!(
            robot.counters().ark_applied >= 59,
            "robot {id}: {} ARK messages",
            robot.counters().ark_applied
        );
        assert!(robot.counters().quorum > 0 && frames > robot.counters().ark_applied as u32);
        assert!(moving > ticks / 2, "robot {id} hardly moved in the replay");
    }
}
