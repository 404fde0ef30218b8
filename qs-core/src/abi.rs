//! The Kilobot ABI: what the firmware and the host tools that run it (simavr-kilobot, the
//! tests, host-sim) must agree on, defined once here and used by both sides.
//!
//! - [`Probe`]: the firmware's test and debug record in SRAM (ELF symbol `FW_PROBE`);
//! - [`state`]: the firmware's state codes, as the probe reports them;
//! - [`mailbox`]: the `trace-replay` build's mailbox states and refusal codes;
//! - [`robot_seed`]: how the firmware derives a robot's seed from its uid;
//! - [`protocol_name`] / [`parse_protocol_name`]: the protocols' names, the same in the
//!   firmware's `QS_PROTOCOL` and host-sim's TOML.

use crate::frame::FRAME_LEN;
use crate::protocol::Protocol;

/// The firmware's record for tests and debugging, at ELF symbol `FW_PROBE`.
///
/// Every field sits at a multiple of its own size, so `repr(C)` lays it out the same on the
/// AVR (alignment 1) and on the host; the offsets are checked at compile time below, and the
/// host reads a copy of the SRAM bytes with [`Probe::from_bytes`].
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Probe {
    /// 0x4B ('K') once initialised ([`Probe::MAGIC`]).
    pub magic: u8,
    /// The firmware state ([`state`]).
    pub state: u8,
    /// The robot's uid.
    pub uid: u16,
    /// Kilo-ticks.
    pub ticks: u32,
    /// Frames sent.
    pub sent: u16,
    /// Transmit attempts that found the channel busy.
    pub busy: u16,
    /// Frames handed to the behaviour.
    pub received: u16,
    /// Frames dropped by the CRC check.
    pub dropped: u16,
    /// Frames lost because the receive mailbox was still full.
    pub overruns: u16,
    /// Type of the last system message.
    pub last_system: u8,
    /// Distance estimate of the last frame handed on, mm.
    pub last_distance: u8,
    /// High-gain amplitude of the last frame handed on.
    pub last_high_gain: u16,
    /// Low-gain amplitude of the last frame handed on.
    pub last_low_gain: u16,
    /// The last frame handed to the behaviour.
    pub last_frame: [u8; FRAME_LEN],
    /// size_of the behaviour, bytes.
    pub robot_size: u16,
    /// size_of the whole runtime state (on main's stack), bytes.
    pub runtime_size: u16,
    /// Receiver losses: edges off every bit slot (framing errors).
    pub framing: u16,
    /// Receiver losses: frames that stopped before their last byte.
    pub timeouts: u16,
    /// Receiver losses: pulses inside the leading byte (collisions).
    pub collisions: u16,
    /// Zero: pads the record to a multiple of 4 bytes, so the host (u32 alignment) and the
    /// AVR (none) lay out the same 48 bytes.
    pub reserved: u16,
}

/// Byte offsets of the probe's fields, the documented layout both sides check against.
pub mod probe_offset {
    /// `magic`.
    pub const MAGIC: usize = 0;
    /// `state`.
    pub const STATE: usize = 1;
    /// `uid`.
    pub const UID: usize = 2;
    /// `ticks`.
    pub const TICKS: usize = 4;
    /// `sent`.
    pub const SENT: usize = 8;
    /// `busy`.
    pub const BUSY: usize = 10;
    /// `received`.
    pub const RECEIVED: usize = 12;
    /// `dropped`.
    pub const DROPPED: usize = 14;
    /// `overruns`.
    pub const OVERRUNS: usize = 16;
    /// `last_system`.
    pub const LAST_SYSTEM: usize = 18;
    /// `last_distance`.
    pub const LAST_DISTANCE: usize = 19;
    /// `last_high_gain`.
    pub const LAST_HIGH_GAIN: usize = 20;
    /// `last_low_gain`.
    pub const LAST_LOW_GAIN: usize = 22;
    /// `last_frame`.
    pub const LAST_FRAME: usize = 24;
    /// `robot_size`.
    pub const ROBOT_SIZE: usize = 36;
    /// `runtime_size`.
    pub const RUNTIME_SIZE: usize = 38;
    /// `framing`.
    pub const FRAMING: usize = 40;
    /// `timeouts`.
    pub const TIMEOUTS: usize = 42;
    /// `collisions`.
    pub const COLLISIONS: usize = 44;
    /// `reserved`.
    pub const RESERVED: usize = 46;
    /// The whole record.
    pub const LEN: usize = 48;
}

const _PROBE_LAYOUT: () = {
    use core::mem::{offset_of, size_of};
    use probe_offset as o;
    assert!(offset_of!(Probe, magic) == o::MAGIC);
    assert!(offset_of!(Probe, state) == o::STATE);
    assert!(offset_of!(Probe, uid) == o::UID);
    assert!(offset_of!(Probe, ticks) == o::TICKS);
    assert!(offset_of!(Probe, sent) == o::SENT);
    assert!(offset_of!(Probe, busy) == o::BUSY);
    assert!(offset_of!(Probe, received) == o::RECEIVED);
    assert!(offset_of!(Probe, dropped) == o::DROPPED);
    assert!(offset_of!(Probe, overruns) == o::OVERRUNS);
    assert!(offset_of!(Probe, last_system) == o::LAST_SYSTEM);
    assert!(offset_of!(Probe, last_distance) == o::LAST_DISTANCE);
    assert!(offset_of!(Probe, last_high_gain) == o::LAST_HIGH_GAIN);
    assert!(offset_of!(Probe, last_low_gain) == o::LAST_LOW_GAIN);
    assert!(offset_of!(Probe, last_frame) == o::LAST_FRAME);
    assert!(offset_of!(Probe, robot_size) == o::ROBOT_SIZE);
    assert!(offset_of!(Probe, runtime_size) == o::RUNTIME_SIZE);
    assert!(offset_of!(Probe, framing) == o::FRAMING);
    assert!(offset_of!(Probe, timeouts) == o::TIMEOUTS);
    assert!(offset_of!(Probe, collisions) == o::COLLISIONS);
    assert!(offset_of!(Probe, reserved) == o::RESERVED);
    assert!(size_of::<Probe>() == o::LEN);
};

impl Probe {
    /// `magic` once the firmware has initialised the record.
    pub const MAGIC: u8 = 0x4B;

    /// The record before the firmware initialises it.
    pub const ZERO: Probe = Probe {
        magic: 0,
        state: 0,
        uid: 0,
        ticks: 0,
        sent: 0,
        busy: 0,
        received: 0,
        dropped: 0,
        overruns: 0,
        last_system: 0,
        last_distance: 0,
        last_high_gain: 0,
        last_low_gain: 0,
        last_frame: [0; FRAME_LEN],
        robot_size: 0,
        runtime_size: 0,
        framing: 0,
        timeouts: 0,
        collisions: 0,
        reserved: 0,
    };

    /// The record from a copy of its SRAM bytes (little-endian); `None` if `b` is too short.
    pub fn from_bytes(b: &[u8]) -> Option<Probe> {
        use probe_offset as o;
        let u16_at =
            |i: usize| -> Option<u16> { Some(u16::from_le_bytes([*b.get(i)?, *b.get(i + 1)?])) };
        let mut last_frame = [0u8; FRAME_LEN];
        last_frame.copy_from_slice(b.get(o::LAST_FRAME..o::LAST_FRAME + FRAME_LEN)?);
        let ticks = b.get(o::TICKS..o::TICKS + 4)?;
        Some(Probe {
            magic: *b.get(o::MAGIC)?,
            state: *b.get(o::STATE)?,
            uid: u16_at(o::UID)?,
            ticks: u32::from_le_bytes([ticks[0], ticks[1], ticks[2], ticks[3]]),
            sent: u16_at(o::SENT)?,
            busy: u16_at(o::BUSY)?,
            received: u16_at(o::RECEIVED)?,
            dropped: u16_at(o::DROPPED)?,
            overruns: u16_at(o::OVERRUNS)?,
            last_system: *b.get(o::LAST_SYSTEM)?,
            last_distance: *b.get(o::LAST_DISTANCE)?,
            last_high_gain: u16_at(o::LAST_HIGH_GAIN)?,
            last_low_gain: u16_at(o::LAST_LOW_GAIN)?,
            last_frame,
            robot_size: u16_at(o::ROBOT_SIZE)?,
            runtime_size: u16_at(o::RUNTIME_SIZE)?,
            framing: u16_at(o::FRAMING)?,
            timeouts: u16_at(o::TIMEOUTS)?,
            collisions: u16_at(o::COLLISIONS)?,
            reserved: u16_at(o::RESERVED)?,
        })
    }
}

/// The firmware's states, as [`Probe::state`] reports them.
pub mod state {
    /// Powered down, woken by the watchdog to listen for WAKEUP.
    pub const SLEEPING: u8 = 0;
    /// Waiting for RUN.
    pub const IDLE: u8 = 1;
    /// Showing the battery voltage.
    pub const BATTERY: u8 = 2;
    /// The behaviour runs.
    pub const RUNNING: u8 = 4;
    /// Charging.
    pub const CHARGING: u8 = 5;
    /// Calibration and uid read-out driven by the overhead controller.
    pub const MOVING: u8 = 6;
    /// The build parameters or the EEPROM data were rejected: nothing runs.
    pub const ERROR: u8 = 7;
}

/// The `trace-replay` firmware's mailbox (ELF symbol `TRACE_MAILBOX`: `state`, `len`, bytes).
pub mod mailbox {
    /// The firmware waits for a record.
    pub const READY: u8 = 1;
    /// The harness wrote a record.
    pub const POSTED: u8 = 2;
    /// An input was applied; the bytes hold its `TraceOutput`.
    pub const OUTPUT: u8 = 3;
    /// A header was decoded and the robot restarted.
    pub const STARTED: u8 = 4;
    /// The record was refused; `bytes[0]` holds a [`reject`] code.
    pub const REJECTED: u8 = 5;

    /// Why a record was refused.
    pub mod reject {
        /// `len` is 0 or above the mailbox.
        pub const LENGTH: u8 = 1;
        /// The header did not decode.
        pub const HEADER: u8 = 2;
        /// The robot refused the header's parameters.
        pub const RESTART: u8 = 3;
        /// The input did not decode.
        pub const INPUT: u8 = 4;
        /// An input came before any header.
        pub const NOT_STARTED: u8 = 5;
    }
}

/// Salt of a robot's seed: "Kilobot" in ASCII.
pub const ROBOT_SEED_SALT: u64 = 0x4b69_6c6f_626f_7400;

/// The seed the firmware gives the robot with uid `uid` at RUN.
pub const fn robot_seed(uid: u16) -> u64 {
    uid as u64 ^ ROBOT_SEED_SALT
}

/// The protocol's name, as `QS_PROTOCOL` and host-sim's TOML `protocol` spell it.
pub const fn protocol_name(p: &Protocol) -> &'static str {
    match p {
        Protocol::An => "an",
        Protocol::AnT { .. } => "an-t",
        Protocol::AnTk { .. } => "an-tk",
    }
}

/// Which protocol a name means, without its parameters: 0 AN, 1 AN_t, 2 AN_t^k.
pub fn parse_protocol_name(name: &str) -> Option<u8> {
    match name {
        "an" => Some(0),
        "an-t" => Some(1),
        "an-tk" => Some(2),
        _ => None,
    }
}

/// Every protocol name, in the order of [`parse_protocol_name`]'s codes.
pub const PROTOCOL_NAMES: [&str; 3] = ["an", "an-t", "an-tk"];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn probe_bytes_round_trip_at_the_documented_offsets() {
        let mut b = [0u8; probe_offset::LEN];
        for (i, x) in b.iter_mut().enumerate() {
            *x = i as u8;
        }
        let p = Probe::from_bytes(&b).unwrap();
        assert_eq!(p.ticks, u32::from_le_bytes([4, 5, 6, 7]));
        assert_eq!(p.runtime_size, u16::from_le_bytes([38, 39]));
        assert_eq!(p.last_frame[0], 24);
        assert_eq!(Probe::from_bytes(&b[..probe_offset::LEN - 1]), None);
    }

    #[test]
    fn protocol_names_parse_back() {
        use crate::timeout::TimeoutMean;
        let all = [
            Protocol::An,
            Protocol::AnT {
                mean: TimeoutMean::ZERO,
            },
            Protocol::AnTk {
                mean: TimeoutMean::ZERO,
                k: 1,
                mask_when_above_k: false,
            },
        ];
        for (i, p) in all.iter().enumerate() {
            assert_eq!(parse_protocol_name(protocol_name(p)), Some(i as u8));
            assert_eq!(PROTOCOL_NAMES[i], protocol_name(p));
        }
        assert_eq!(parse_protocol_name("antk"), None);
    }
}
