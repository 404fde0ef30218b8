//! Motors on the real ELF: Timer2 PWM on PB3 (left, OC2A) and PD3 (right, OC2B) follows the
//! behaviour's command, with the 15 ms spin-up at 255. The expected command comes from the
//! same qs-core Behaviour run on the host with the firmware's default build parameters.
//!
//! simavr does not toggle the pins in phase-correct PWM, so the PWM is read at the register
//! level (`Kilobot::motor_pwm`: mode, COM bits, clock, DDR, OCR), sampled every 0.5 ms.

use integration_tests::firmware::{boot, default_elf, probe, start_running, TICK_CYCLES};
use qs_core::ark::{ArkCommand, ArkMessage, PositionFix};
use qs_core::behaviour::{Behaviour, SingleSensor};
use qs_core::params::{Arena, MotorCalibration, RobotParams, WalkParams};
use qs_core::protocol::{Protocol, ProtocolConfig};
use qs_core::quorum::{QuorumRule, Threshold};
use qs_core::timeout::{TimeBase, TimeoutMean};
use simavr_kilobot::{EepromImage, Kilobot};

/// firmware-kilobot/build.rs defaults.
fn default_params(uid: u16, duty: u8) -> RobotParams {
    let base = TimeBase { bits: 8, shift: 5 };
    RobotParams {
        uid,
        committed: false,
        arena: Arena {
            width_mm: 600,
            height_mm: 600,
        },
        protocol: ProtocolConfig {
            protocol: Protocol::AnT {
                mean: TimeoutMean::from_seconds(60, base).unwrap(),
            },
            time_base: base,
        },
        buffer_capacity: 24,
        threshold: Threshold::from_percent(50).unwrap(),
        rule: QuorumRule {
            min_messages: 5,
            count_own_state: false,
        },
        motors: MotorCalibration {
            turn_left: duty,
            turn_right: duty,
            straight_left: duty,
            straight_right: duty,
        },
        walk: WalkParams::AUTHORS,
        tx_period_ticks: 16,
        tx_timing: qs_core::TxTiming::Kilolib,
    }
}

fn fix_frame(uid: u16, fix: PositionFix) -> [u8; 12] {
    let mut m = ArkMessage::new();
    m.push(uid, ArkCommand::Position(fix)).unwrap();
    *m.frame().bytes()
}

#[test]
fn pwm_follows_the_behaviours_motor_command_with_spin_up() {
    let uid = 5;
    let duty = 80;
    let mut kb: Kilobot = boot(
        &default_elf(),
        &EepromImage::calibrated(uid).motors(duty, duty, duty, duty),
    );
    assert!(start_running(&mut kb));
    let run_tick = probe(&kb).ticks;
    // Running but no position yet: pins driven by the PWM at duty 0.
    kb.run_cycles(2 * TICK_CYCLES);
    assert_eq!(kb.motor_pwm(), (Some(0), Some(0)));

    let fix = PositionFix {
        x_cell: 5,
        y_cell: 5,
        sector: 0,
    };
    let end = kb.inject_frame_now(&fix_frame(uid, fix));
    kb.run_until(end);
    let fix_tick = probe(&kb).ticks;

    // The same behaviour on the host: same seed and parameters, RUN and the fix at the same ticks.
    let params = default_params(uid, duty);
    let seed = qs_core::abi::robot_seed(uid);
    let sink = SingleSensor::<u16, 24>::new(params.protocol, run_tick, seed).unwrap();
    let mut host: Behaviour<_, ()> = Behaviour::new_at(params, sink, seed, run_tick).unwrap();
    for t in run_tick + 1..=fix_tick {
        host.on_tick(t);
    }
    host.on_frame(&fix_frame(uid, fix), 60, (), fix_tick);
    let cmd = host.motors();
    assert!(
        cmd.left > 0 || cmd.right > 0,
        "the host behaviour does not move: {cmd:?}"
    );
    assert!(cmd.spin_up);

    // Sample the PWM every 0.5 ms for 40 ms: 255 on the running motors first, then the duties.
    let mut samples = Vec::new();
    for _ in 0..80 {
        kb.run_cycles(4_000);
        samples.push(kb.motor_pwm());
    }
    let kick = (Some(cmd.spin_up_duties().0), Some(cmd.spin_up_duties().1));
    let run = (Some(cmd.left), Some(cmd.right));
    // The main loop hands the frame to the behaviour within a millisecond or two.
    let before = samples
        .iter()
        .take_while(|&&s| s == (Some(0), Some(0)))
        .count();
    assert!(before <= 4, "no reaction within 2 ms: {samples:?}");
    let samples = &samples[before..];
    let kick_samples = samples.iter().take_while(|&&s| s == kick).count();
    // 15 ms of spin-up = 30 samples (give or take one for the sampling phase).
    assert!(
        (29..=31).contains(&kick_samples),
        "spin-up lasted {kick_samples} samples: {samples:?}"
    );
    assert!(
        samples[kick_samples..].iter().all(|&s| s == run),
        "after spin-up: {samples:?} want {run:?}"
    );
}
