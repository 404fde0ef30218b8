//! The firmware's way of building a robot (at compile time, then restarted in place at RUN)
//! gives exactly the robot the ordinary constructor gives.

use qs_core::frame::QuorumMessage;
use qs_core::*;

const CAP: usize = 24;
type Robot = Behaviour<SingleSensor<u16, CAP>, ()>;

const fn params(uid: u16, committed: bool, tm: u16) -> RobotParams {
    let base = TimeBase { bits: 15, shift: 3 };
    let mean = match TimeoutMean::from_seconds(tm, base) {
        Some(m) => m,
        None => TimeoutMean::ZERO,
    };
    RobotParams {
        uid,
        committed,
        arena: Arena::SMALL,
        protocol: ProtocolConfig {
            protocol: Protocol::AnTk {
                mean,
                k: 5,
                mask_when_above_k: false,
            },
            time_base: base,
        },
        buffer_capacity: CAP as u8,
        threshold: match Threshold::from_percent(64) {
            Some(t) => t,
            None => Threshold::from_percent(50).unwrap(),
        },
        rule: QuorumRule::PAPER,
        motors: MotorCalibration::TYPICAL,
        walk: WalkParams::PAPER,
        tx_period_ticks: 16,
        tx_timing: qs_core::TxTiming::Kilolib,
    }
}

/// Evaluated by the compiler, as the firmware's `static` is.
const AT_COMPILE_TIME: Result<Robot, ParamError> = Robot::new_single(params(3, false, 60), 77, 0);

fn debug(r: &Robot) -> String {
    format!("{r:?}")
}

fn exercise(r: &mut Robot, from: u32) {
    for t in from..from + 400 {
        r.on_tick(t);
        if t % 3 == 0 {
            let f = QuorumMessage {
                committed: t % 7 < 4,
            }
            .encode();
            r.on_frame(f.bytes(), 50, (), t);
        }
        if r.transmit_due(t) {
            r.on_transmitted(t);
        }
    }
}

#[test]
fn new_single_equals_new_at() {
    let p = params(9, true, 300);
    let a = Robot::new_single(p, 1234, 55).unwrap();
    let b = Robot::new_at(
        p,
        SingleSensor::new(p.protocol, 55, 1234).unwrap(),
        1234,
        55,
    )
    .unwrap();
    assert_eq!(debug(&a), debug(&b));
}

#[test]
fn restart_in_place_equals_a_fresh_robot() {
    let mut r = AT_COMPILE_TIME.clone().unwrap();
    exercise(&mut r, 0);
    let p = params(17, true, 180);
    r.restart(p, 4242, 1000).unwrap();
    let fresh = Robot::new_single(p, 4242, 1000).unwrap();
    assert_eq!(debug(&r), debug(&fresh));
    // And they stay equal under the same inputs.
    let mut fresh = fresh;
    exercise(&mut r, 1000);
    exercise(&mut fresh, 1000);
    assert_eq!(debug(&r), debug(&fresh));
    assert!(r.estimate().stored > 0);
}

#[test]
fn restart_with_bad_params_changes_nothing() {
    let mut r = AT_COMPILE_TIME.clone().unwrap();
    exercise(&mut r, 0);
    let before = debug(&r);
    let mut bad = params(17, true, 180);
    bad.buffer_capacity = 99; // not this sink's CAP
    assert!(matches!(
        r.restart(bad, 1, 1),
        Err(ParamError::SinkCapacity {
            params: 99,
            sink: 24
        })
    ));
    let mut bad = params(17, true, 180);
    bad.walk.push_mm = 0;
    assert!(r.restart(bad, 1, 1).is_err());
    assert_eq!(debug(&r), before);
}

#[test]
fn compile_time_robot_equals_run_time_robot() {
    let run_time = Robot::new_single(params(3, false, 60), 77, 0).unwrap();
    assert_eq!(debug(AT_COMPILE_TIME.as_ref().unwrap()), debug(&run_time));
}
