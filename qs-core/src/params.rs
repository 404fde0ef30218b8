//! Everything a robot is configured with, in one struct checked once.
//!
//! [`RobotParams::validate`] is a `const fn`: the firmware validates its build-time parameters
//! at compile time (a bad value fails the build with the field's name), the simulator at start-up
//! (a bad value is a clear error, never a panic). [`crate::Behaviour::new`] validates again, so no
//! unvalidated parameters ever reach the behaviour.
//!
//! # What is set where
//! - Build-time (firmware) / configuration (simulator): arena, protocol (AN / AN_t / AN_t^k,
//!   T_m, k, B_t), B_M, B_m, the initial tau and commitment, walk constants, transmit period.
//! - Run-time by ARK message: the commitment ([`crate::ark::ArkCommand::SetCommitment`]) and
//!   tau ([`crate::ark::ArkCommand::SetThreshold`]), which only the quorum bit and the LED
//!   read. Nothing that shapes the buffer or the walk can change at run-time: the protocol and
//!   the arena define an experiment and are flashed with it (a buffer whose B_t or T_m changed
//!   under it, or a waypoint outside a shrunk arena, would make the run meaningless).
//! - Motor calibration: the firmware reads it from EEPROM (kilolib order) and puts it here.

use crate::digest::{Digest, StateDigest};
use crate::protocol::{ConfigError, ProtocolConfig};
use crate::quorum::{QuorumRule, Threshold};
use crate::timeout::MAX_TIMEOUT_BITS;

/// Rectangular arena, origin at one corner, x along the width, y along the height, in mm.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Arena {
    /// Extent along x, mm.
    pub width_mm: u16,
    /// Extent along y, mm.
    pub height_mm: u16,
}

impl Arena {
    /// Smallest side accepted: the 5 cm wall margin must leave room for waypoints.
    pub const MIN_SIDE_MM: u16 = 200;
    /// Largest side accepted: 32 m keeps the waypoint geometry in i32 (products of a
    /// coordinate and a Q14 cosine) and squared distances in u32, and fits the individual fixes'
    /// 12-bit cells (ARK's own camera covers 2 m x 2 m; larger swarms are host-sim's scaling study).
    pub const MAX_SIDE_MM: u16 = 32_000;
    /// The paper's small arena, 0.25 m^2 (HD25).
    pub const SMALL: Arena = Arena {
        width_mm: 500,
        height_mm: 500,
    };
    /// The paper's large arena, 1 m^2 (LD25, HD100).
    pub const LARGE: Arena = Arena {
        width_mm: 1000,
        height_mm: 1000,
    };
}

/// Motor duties as the calibration tools store them (kilolib's EEPROM order:
/// turn_left 0x05, turn_right 0x09, straight_left 0x0C, straight_right 0x14).
///
/// Applied as kilolib does: straight = (straight_left, straight_right), left turn =
/// (turn_left, 0), right turn = (0, turn_right).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct MotorCalibration {
    /// Left-motor duty for a left (counter-clockwise) pivot.
    pub turn_left: u8,
    /// Right-motor duty for a right (clockwise) pivot.
    pub turn_right: u8,
    /// Left-motor duty when moving straight.
    pub straight_left: u8,
    /// Right-motor duty when moving straight.
    pub straight_right: u8,
}

impl MotorCalibration {
    /// Typical values of a calibrated Kilobot (running duty about 60-90).
    pub const TYPICAL: MotorCalibration = MotorCalibration {
        turn_left: 70,
        turn_right: 70,
        straight_left: 70,
        straight_right: 70,
    };
}

/// Whose walk the robot runs: the paper's text, or what the authors' controller (`bestN.c`)
/// actually does. Both are the same random-waypoint walk; they differ in the push-back escape
/// and in how the give-up time is measured (see [`crate::waypoint`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum WalkStyle {
    /// The paper's text: pushed when the distance to the goal rises `push_mm` above the leg's
    /// smallest; the escape holds left, right or straight until the distance falls
    /// `escape_clear_mm` below its peak.
    #[default]
    Paper,
    /// The authors' controller: pushed when the distance in whole cm is above the previous
    /// fix's; "left" or "right" then alternate a one-motor turn and a straight step every
    /// [`AUTHORS_ARC_TOGGLE_TICKS`] (one 10 Hz control step of their simulation) until the first
    /// fix whose whole-cm distance is below the previous one; "straight" is no manoeuvre at
    /// all. The give-up time is computed from the distance in whole cm.
    Authors,
}

/// Kilo-ticks between the turn and straight halves of the authors' escape arc: their
/// controller switches once per ARGoS control step (0.1 s = 3.1 kilo-ticks).
pub const AUTHORS_ARC_TOGGLE_TICKS: u8 = 3;

/// When the robot prepares a broadcast.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum TxTiming {
    /// kilolib's schedule: an attempt is due `tx_period_ticks` after the last successful send;
    /// a busy channel retries at the next tick. Broadcasting starts at once.
    #[default]
    Kilolib,
    /// The authors' controller (`talk()`): a message is prepared when at least
    /// `tx_period_ticks` have passed since the previous one was prepared, and held until it is
    /// sent; nothing is prepared before the first position fix. Preparation happens when the
    /// runtime polls ([`crate::Behaviour::poll_transmit`]).
    Authors,
}

/// The random-waypoint walk's constants.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct WalkParams {
    /// The paper's walk or the authors' controller's.
    pub style: WalkStyle,
    /// Top straight speed, mm/s: sets the give-up time (Kilobot ~10).
    pub straight_speed_mm_s: u8,
    /// Pivot speed, degrees/s (Kilobot ~45). Not used by the walk's decisions (the give-up time
    /// is the straight-line time, as the authors had it); kept for the world models.
    pub turn_speed_deg_s: u8,
    /// Waypoints are drawn at least this far from the walls at x = 0 and y = 0, mm (paper: 50).
    pub wall_margin_mm: u16,
    /// ... and at least this far from the walls at x = width and y = height, mm (paper: 50;
    /// the authors' arenas: 100, since their goal area [0.05, 0.50] m or [0.05, 1.00] m sits in
    /// walls of 0.6 m or 1.1 m).
    pub far_wall_margin_mm: u16,
    /// Reached when |dx| and |dy| are both below this, mm (paper: 20). Raised to half a
    /// position cell when ARK's grid is coarser (see [`crate::ark::PositionGrid`]).
    pub arrival_mm: u16,
    /// Pushed when the distance to the goal exceeds the leg's smallest by this much, mm (10).
    pub push_mm: u16,
    /// An escape ends when the distance falls this far below its peak during the escape, mm (10).
    pub escape_clear_mm: u16,
    /// Give-up time as a percentage of the straight-line time at top speed (paper: 133).
    pub give_up_percent: u16,
    /// An escape that has not seen the distance fall after this many kilo-ticks ends anyway;
    /// 0 = never (the paper's rule alone). Default: one full pivot at the turn speed (8 s), so a
    /// robot that drew "turn" in a world where pivoting does not move it does not spin until
    /// the leg gives up. This bound is this project's addition, not the paper's.
    pub escape_limit_ticks: u16,
    /// Stop the motors when no position fix came for this many kilo-ticks; 0 = never.
    pub fix_timeout_ticks: u16,
}

impl WalkParams {
    /// The paper's walk on a Kilobot: 1 cm/s, 45 deg/s, 5 cm margin, 2 cm arrival, 1 cm push,
    /// +33 %, escapes bounded by one full pivot (8 s), motors stopped after 5 s without a fix.
    pub const PAPER: WalkParams = WalkParams {
        style: WalkStyle::Paper,
        straight_speed_mm_s: 10,
        turn_speed_deg_s: 45,
        wall_margin_mm: 50,
        far_wall_margin_mm: 50,
        arrival_mm: 20,
        push_mm: 10,
        escape_clear_mm: 10,
        give_up_percent: 133,
        escape_limit_ticks: 8 * 31,
        fix_timeout_ticks: 5 * 31,
    };

    /// The authors' controller (`bestN.c` on their `Parker_replica` branch) in their 0.6 m or
    /// 1.1 m walls: goal area from 50 mm to 100 mm short of the far walls, 2 cm arrival, their
    /// escape ([`WalkStyle::Authors`]), give-up after `trunc(d_cm) * 1.3 * 31` control steps of
    /// 0.1 s, i.e. 4.03 s per cm (403 % of the straight-line time at 1 cm/s), no escape bound
    /// and no fix watchdog (their controller has neither).
    pub const AUTHORS: WalkParams = WalkParams {
        style: WalkStyle::Authors,
        straight_speed_mm_s: 10,
        turn_speed_deg_s: 45,
        wall_margin_mm: 50,
        far_wall_margin_mm: 100,
        arrival_mm: 20,
        push_mm: 10,
        escape_clear_mm: 10,
        give_up_percent: 403,
        escape_limit_ticks: 0,
        fix_timeout_ticks: 0,
    };
}

/// Which walks and transmit timings a build's code handles. [`AllVariants`] (host-sim, the trace
/// replay) follows whatever [`RobotParams`] say at run time; the firmware fixes both at build
/// time, so that the optimiser drops the code of the others (about 0.9 KB of flash on the
/// ATmega328P), and [`crate::Behaviour`] then refuses parameters that name others
/// ([`ParamError::NotLinked`]). Results are the same either way: a fixed variant equals the
/// parameters' own.
pub trait Variants {
    /// The walk constants of every robot of this build; `None`: the parameters' `walk`.
    const WALK: Option<WalkParams>;
    /// The transmit timing of every robot of this build; `None`: the parameters' `tx_timing`.
    const TX_TIMING: Option<TxTiming>;
    /// Whether this build reads ARK's wide frames (robot ids 1023..=65534, fix cells above
    /// 255: swarms beyond 1,022 robots or arenas beyond 5.1 m); without, it reads the narrow
    /// forms only (about 0.2 KB less flash) and no wide frame addresses it.
    const WIDE_ARK: bool;
}

/// Every walk and timing, as the parameters say (the default).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct AllVariants;

impl Variants for AllVariants {
    const WALK: Option<WalkParams> = None;
    const TX_TIMING: Option<TxTiming> = None;
    const WIDE_ARK: bool = true;
}

/// The transmit timing a build of variants `V` runs when `asked` is the parameters': `V`'s when
/// it fixes one (a constant the optimiser folds).
pub const fn tx_timing_in_force<V: Variants>(asked: TxTiming) -> TxTiming {
    match V::TX_TIMING {
        Some(t) => t,
        None => asked,
    }
}

/// `Ok` when a build of variants `V` runs `params` as they say (`const`: the firmware checks its
/// parameters at compile time).
pub const fn check_variants<V: Variants>(params: &RobotParams) -> Result<(), ParamError> {
    if let Some(w) = V::WALK {
        if !params.walk.same_as(&w) {
            return Err(ParamError::NotLinked { field: "walk" });
        }
    }
    if let Some(t) = V::TX_TIMING {
        if params.tx_timing as u8 != t as u8 {
            return Err(ParamError::NotLinked { field: "tx_timing" });
        }
    }
    Ok(())
}

impl WalkParams {
    /// Field-by-field equality, usable in `const`.
    pub const fn same_as(&self, other: &WalkParams) -> bool {
        self.style as u8 == other.style as u8
            && self.straight_speed_mm_s == other.straight_speed_mm_s
            && self.turn_speed_deg_s == other.turn_speed_deg_s
            && self.wall_margin_mm == other.wall_margin_mm
            && self.far_wall_margin_mm == other.far_wall_margin_mm
            && self.arrival_mm == other.arrival_mm
            && self.push_mm == other.push_mm
            && self.escape_clear_mm == other.escape_clear_mm
            && self.give_up_percent == other.give_up_percent
            && self.escape_limit_ticks == other.escape_limit_ticks
            && self.fix_timeout_ticks == other.fix_timeout_ticks
    }
}

/// A robot's whole configuration.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct RobotParams {
    /// The robot's id: the ARK slot it reads (0..=1022; 1023 marks an empty slot).
    pub uid: u16,
    /// Initial commitment b_c (ARK may reassign it).
    pub committed: bool,
    /// The arena.
    pub arena: Arena,
    /// Protocol, T_m, k, B_t and the timeout unit.
    pub protocol: ProtocolConfig,
    /// B_M, the buffer capacity the sink was built with.
    pub buffer_capacity: u8,
    /// tau.
    pub threshold: Threshold,
    /// B_m and the own-state variant.
    pub rule: QuorumRule,
    /// Motor duties.
    pub motors: MotorCalibration,
    /// Walk constants.
    pub walk: WalkParams,
    /// Kilo-ticks between broadcasts (kilolib: 16, ~0.52 s; the authors' `talk()`: more than
    /// 15 since the previous one, i.e. 16).
    pub tx_period_ticks: u8,
    /// How broadcasts are scheduled.
    pub tx_timing: TxTiming,
}

/// Which parameter is wrong and why.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ParamError {
    /// A numeric field outside its range.
    OutOfRange {
        /// The field, as written in [`RobotParams`] (e.g. `walk.push_mm`).
        field: &'static str,
        /// The value given.
        value: u32,
        /// Smallest accepted.
        min: u32,
        /// Largest accepted.
        max: u32,
    },
    /// The protocol configuration is inconsistent (B_t, unit, k against B_M).
    Protocol(ConfigError),
    /// The quorum sink was built for another B_M than the parameters say.
    SinkCapacity {
        /// `buffer_capacity` in the parameters.
        params: u8,
        /// The sink's capacity.
        sink: u8,
    },
    /// A build whose code handles one walk or transmit timing ([`Variants`]) was given another.
    NotLinked {
        /// `walk` or `tx_timing`.
        field: &'static str,
    },
}

impl core::fmt::Display for ParamError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            ParamError::OutOfRange {
                field,
                value,
                min,
                max,
            } => {
                write!(
                    f,
                    "parameter `{field}` = {value} is out of range {min}..={max}"
                )
            }
            ParamError::Protocol(e) => write!(f, "parameter `protocol`: {e}"),
            ParamError::SinkCapacity { params, sink } => write!(
                f,
                "parameter `buffer_capacity` = {params} but the quorum sink holds {sink} messages"
            ),
            ParamError::NotLinked { field } => write!(
                f,
                "parameter `{field}` names a variant this build does not link"
            ),
        }
    }
}

impl core::error::Error for ParamError {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            ParamError::Protocol(e) => Some(e),
            _ => None,
        }
    }
}

impl From<ConfigError> for ParamError {
    fn from(e: ConfigError) -> Self {
        ParamError::Protocol(e)
    }
}

const fn check(field: &'static str, value: u32, min: u32, max: u32) -> Result<(), ParamError> {
    if value < min || value > max {
        Err(ParamError::OutOfRange {
            field,
            value,
            min,
            max,
        })
    } else {
        Ok(())
    }
}

/// `?` for const fns.
macro_rules! tri {
    ($e:expr) => {
        match $e {
            Ok(v) => v,
            Err(e) => return Err(e),
        }
    };
}

impl RobotParams {
    /// Checks every field; returns the parameters unchanged when they make sense.
    ///
    /// Motor duties must be 1..=254: 0 never moves, and 255 is what an erased (uncalibrated)
    /// EEPROM reads and would hold the motors at full power, which the Kilobot must not do for
    /// more than 50 ms.
    pub const fn validate(self) -> Result<RobotParams, ParamError> {
        // 65535 is no robot (`ark::NO_ROBOT`); ids from 1023 on take ARK's wide frames.
        tri!(check("uid", self.uid as u32, 0, 65534));
        tri!(check(
            "arena.width_mm",
            self.arena.width_mm as u32,
            Arena::MIN_SIDE_MM as u32,
            Arena::MAX_SIDE_MM as u32
        ));
        tri!(check(
            "arena.height_mm",
            self.arena.height_mm as u32,
            Arena::MIN_SIDE_MM as u32,
            Arena::MAX_SIDE_MM as u32
        ));
        tri!(check(
            "buffer_capacity",
            self.buffer_capacity as u32,
            1,
            255
        ));
        match self
            .protocol
            .validate(self.buffer_capacity, MAX_TIMEOUT_BITS)
        {
            Ok(_) => {}
            Err(e) => return Err(ParamError::Protocol(e)),
        }
        tri!(check(
            "rule.min_messages",
            self.rule.min_messages as u32,
            0,
            self.buffer_capacity as u32
        ));
        let m = self.motors;
        tri!(check("motors.turn_left", m.turn_left as u32, 1, 254));
        tri!(check("motors.turn_right", m.turn_right as u32, 1, 254));
        tri!(check(
            "motors.straight_left",
            m.straight_left as u32,
            1,
            254
        ));
        tri!(check(
            "motors.straight_right",
            m.straight_right as u32,
            1,
            254
        ));
        let w = self.walk;
        tri!(check(
            "walk.straight_speed_mm_s",
            w.straight_speed_mm_s as u32,
            1,
            100
        ));
        tri!(check(
            "walk.turn_speed_deg_s",
            w.turn_speed_deg_s as u32,
            1,
            255
        ));
        // Waypoints need a non-empty band inside the margins on both axes.
        let min_side = if self.arena.width_mm < self.arena.height_mm {
            self.arena.width_mm
        } else {
            self.arena.height_mm
        };
        tri!(check(
            "walk.wall_margin_mm",
            w.wall_margin_mm as u32,
            0,
            (min_side as u32 - 1) / 2
        ));
        tri!(check(
            "walk.far_wall_margin_mm",
            w.far_wall_margin_mm as u32,
            0,
            min_side as u32 - 1 - w.wall_margin_mm as u32
        ));
        tri!(check("walk.arrival_mm", w.arrival_mm as u32, 1, 500));
        tri!(check("walk.push_mm", w.push_mm as u32, 1, 1000));
        tri!(check(
            "walk.escape_clear_mm",
            w.escape_clear_mm as u32,
            1,
            1000
        ));
        tri!(check(
            "walk.give_up_percent",
            w.give_up_percent as u32,
            100,
            1000
        ));
        tri!(check(
            "tx_period_ticks",
            self.tx_period_ticks as u32,
            1,
            255
        ));
        Ok(self)
    }
}

impl StateDigest for Arena {
    fn digest(&self, d: &mut Digest) {
        let Arena {
            width_mm,
            height_mm,
        } = self;
        d.put(width_mm).put(height_mm);
    }
}

impl StateDigest for MotorCalibration {
    fn digest(&self, d: &mut Digest) {
        let MotorCalibration {
            turn_left,
            turn_right,
            straight_left,
            straight_right,
        } = self;
        d.put(turn_left)
            .put(turn_right)
            .put(straight_left)
            .put(straight_right);
    }
}

impl StateDigest for WalkParams {
    fn digest(&self, d: &mut Digest) {
        let WalkParams {
            style,
            straight_speed_mm_s,
            turn_speed_deg_s,
            wall_margin_mm,
            far_wall_margin_mm,
            arrival_mm,
            push_mm,
            escape_clear_mm,
            give_up_percent,
            escape_limit_ticks,
            fix_timeout_ticks,
        } = self;
        d.put(style)
            .put(straight_speed_mm_s)
            .put(turn_speed_deg_s)
            .put(wall_margin_mm);
        d.put(far_wall_margin_mm).put(arrival_mm).put(push_mm);
        d.put(escape_clear_mm)
            .put(give_up_percent)
            .put(escape_limit_ticks)
            .put(fix_timeout_ticks);
    }
}

impl StateDigest for RobotParams {
    fn digest(&self, d: &mut Digest) {
        let RobotParams {
            uid,
            committed,
            arena,
            protocol,
            buffer_capacity,
            threshold,
            rule,
            motors,
            walk,
            tx_period_ticks,
            tx_timing,
        } = self;
        d.put(uid)
            .put(committed)
            .put(arena)
            .put(protocol)
            .put(buffer_capacity)
            .put(threshold);
        d.put(rule)
            .put(motors)
            .put(walk)
            .put(tx_period_ticks)
            .put(tx_timing);
    }
}

impl StateDigest for WalkStyle {
    fn digest(&self, d: &mut Digest) {
        d.put(&match self {
            WalkStyle::Paper => 0u8,
            WalkStyle::Authors => 1,
        });
    }
}

impl StateDigest for TxTiming {
    fn digest(&self, d: &mut Digest) {
        d.put(&match self {
            TxTiming::Kilolib => 0u8,
            TxTiming::Authors => 1,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::Protocol;
    use crate::timeout::{TimeBase, TimeoutMean};
    extern crate std;
    use std::string::ToString;

    fn good() -> RobotParams {
        let time_base = TimeBase { bits: 15, shift: 0 };
        RobotParams {
            uid: 7,
            committed: true,
            arena: Arena::LARGE,
            protocol: ProtocolConfig {
                protocol: Protocol::AnTk {
                    mean: TimeoutMean::from_seconds(60, time_base).unwrap(),
                    k: 5,
                    mask_when_above_k: false,
                },
                time_base,
            },
            buffer_capacity: 24,
            threshold: Threshold::from_percent(60).unwrap(),
            rule: QuorumRule::PAPER,
            motors: MotorCalibration::TYPICAL,
            walk: WalkParams::PAPER,
            tx_period_ticks: 16,
            tx_timing: TxTiming::Kilolib,
        }
    }

    #[test]
    fn good_params_pass() {
        assert_eq!(good().validate(), Ok(good()));
    }

    #[test]
    fn each_bad_field_is_named() {
        type Spoil = fn(&mut RobotParams);
        let cases: [(Spoil, &str); 10] = [
            (|p| p.uid = u16::MAX, "uid"),
            (|p| p.arena.width_mm = 50, "arena.width_mm"),
            (|p| p.arena.height_mm = 60000, "arena.height_mm"),
            (|p| p.motors.straight_left = 255, "motors.straight_left"),
            (|p| p.motors.turn_right = 0, "motors.turn_right"),
            (
                |p| p.walk.straight_speed_mm_s = 0,
                "walk.straight_speed_mm_s",
            ),
            (|p| p.walk.wall_margin_mm = 500, "walk.wall_margin_mm"),
            (|p| p.walk.give_up_percent = 50, "walk.give_up_percent"),
            (|p| p.rule.min_messages = 25, "rule.min_messages"),
            (|p| p.tx_period_ticks = 0, "tx_period_ticks"),
        ];
        for (spoil, field) in cases {
            let mut p = good();
            spoil(&mut p);
            let err = p.validate().unwrap_err();
            let text = err.to_string();
            assert!(text.contains(&std::format!("`{field}`")), "{text}");
        }
    }

    #[test]
    fn protocol_errors_pass_through() {
        let mut p = good();
        p.buffer_capacity = 5; // k = 5 is not below B_M = 5
        p.rule.min_messages = 5;
        assert!(matches!(
            p.validate(),
            Err(ParamError::Protocol(ConfigError::MaskTooLarge { .. }))
        ));
        assert!(p.validate().unwrap_err().to_string().contains("`protocol`"));
    }

    #[test]
    fn validates_at_compile_time() {
        const P: Result<RobotParams, ParamError> = RobotParams {
            uid: 1,
            committed: false,
            arena: Arena::SMALL,
            protocol: ProtocolConfig {
                protocol: Protocol::An,
                time_base: TimeBase { bits: 7, shift: 0 },
            },
            buffer_capacity: 24,
            threshold: match Threshold::from_percent(50) {
                Some(t) => t,
                None => panic!(),
            },
            rule: QuorumRule::PAPER,
            motors: MotorCalibration::TYPICAL,
            walk: WalkParams::PAPER,
            tx_period_ticks: 16,
            tx_timing: TxTiming::Kilolib,
        }
        .validate();
        assert!(P.is_ok());
    }
}
