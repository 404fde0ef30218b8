//! The experiment's parameters, fixed at build time (see build.rs and README.md) and checked at
//! compile time: a combination qs-core rejects does not build.

use qs_core::params::{Arena, MotorCalibration, RobotParams, TxTiming, Variants, WalkParams};
use qs_core::protocol::{Protocol, ProtocolConfig};
use qs_core::quorum::{QuorumRule, Threshold};
use qs_core::timeout::{TimeBase, TimeoutMean};

include!(concat!(env!("OUT_DIR"), "/params.rs"));

#[allow(dead_code)] // unused when QS_PROTOCOL=an
const fn mean(seconds: u16) -> TimeoutMean {
    match TimeoutMean::from_seconds(seconds, TIME_BASE) {
        Some(m) => m,
        None => panic!("QS_TM_SECONDS does not fit the timeout unit (QS_TICK_SHIFT)"),
    }
}

const THRESHOLD: Threshold = match Threshold::from_percent(TAU_PERCENT) {
    Some(t) => t,
    None => panic!("QS_TAU_PERCENT must be 1..=100"),
};

/// The build-time parameters; uid and motor duties are replaced from EEPROM at boot.
pub const PARAMS: RobotParams = match (RobotParams {
    uid: DEFAULT_UID,
    committed: COMMITTED,
    arena: Arena {
        width_mm: ARENA_MM,
        height_mm: ARENA_MM,
    },
    protocol: ProtocolConfig {
        protocol: PROTOCOL,
        time_base: TIME_BASE,
    },
    buffer_capacity: BUFFER_CAPACITY as u8,
    threshold: THRESHOLD,
    rule: QuorumRule {
        min_messages: MIN_MESSAGES,
        count_own_state: COUNT_OWN_STATE,
    },
    motors: MotorCalibration::TYPICAL,
    walk: WALK,
    tx_period_ticks: TX_PERIOD_TICKS,
    tx_timing: TX_TIMING,
})
.validate()
{
    Ok(p) => p,
    Err(_) => panic!("the QS_* build parameters are rejected by RobotParams::validate"),
};

/// The walk, transmit timing and ARK id width of this build (`QS_WALK`, `QS_TX_TIMING`,
/// `QS_ARK_IDS`): the only ones the firmware links (the other walk and timing cost about 0.9 KB
/// of flash, ARK's wide frames about 0.2 KB).
#[allow(dead_code)] // unused by the trace-replay build, which links every variant
pub struct BuildVariants;

impl Variants for BuildVariants {
    const WALK: Option<WalkParams> = Some(WALK);
    const TX_TIMING: Option<TxTiming> = Some(TX_TIMING);
    const WIDE_ARK: bool = WIDE_ARK;
}

/// The stored duty, or the typical one when the EEPROM holds 0 or 255 (blank / uncalibrated).
const fn duty_or(stored: u8, typical: u8) -> u8 {
    if stored == 0 || stored == 255 {
        typical
    } else {
        stored
    }
}

/// PARAMS with this robot's uid and calibration; falls back to the build-time values where the
/// EEPROM's are out of range.
pub fn for_robot(uid: u16, motors: MotorCalibration) -> RobotParams {
    let t = MotorCalibration::TYPICAL;
    let mut p = PARAMS;
    if uid <= 1022 {
        p.uid = uid;
    }
    p.motors = MotorCalibration {
        turn_left: duty_or(motors.turn_left, t.turn_left),
        turn_right: duty_or(motors.turn_right, t.turn_right),
        straight_left: duty_or(motors.straight_left, t.straight_left),
        straight_right: duty_or(motors.straight_right, t.straight_right),
    };
    p
}
