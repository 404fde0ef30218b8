//! Traces: the timed inputs one robot receives and the outputs it gives, as fixed-size binary
//! records, so the firmware (in simavr) and the host build of this crate can be fed the same
//! events and compared byte for byte.
//!
//! A trace file is a [`TraceHeader`] (the robot's parameters, seed and start tick) followed by
//! input records, back to back; [`TraceReader`] walks one.
//! [`apply`] is the one definition of how an input drives a [`Behaviour`]; after each input it
//! returns a [`TraceOutput`] snapshot (motors, LED, estimate, quorum bit, walk, the frame to
//! broadcast). Both sides run `apply`; a difference is a bug in integer widths, overflow, the
//! random streams or the AVR build, never in two copies of the logic.
//!
//! Encoding (little-endian throughout, no allocation, decoding never panics):
//! - header: `"QST1"`, then [`TraceHeader::LEN`] - 4 bytes of fields in declaration order;
//! - input: 1 kind byte (1 tick, 2 frame, 3 transmitted, 4 channel busy, 5 poll), `now: u32`, and for a
//!   frame `distance_mm: u8` and the 12 frame bytes;
//! - output: [`TraceOutput::LEN`] bytes, see [`TraceOutput::encode`].

use crate::behaviour::{Behaviour, FrameOutcome, QuorumSink};
use crate::digest::StateDigest;
use crate::frame::FRAME_LEN;
use crate::params::{Arena, MotorCalibration, RobotParams, TxTiming, WalkParams, WalkStyle};
use crate::protocol::{Protocol, ProtocolConfig};
use crate::quorum::{QuorumRule, Threshold};
use crate::timeout::{TimeBase, TimeoutMean};
use crate::waypoint::{Motion, WalkState};
use fixed::types::U24F8;

/// One event a robot receives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TraceInput {
    /// The kilo-tick counter reached `now`.
    Tick {
        /// Kilo-ticks.
        now: u32,
    },
    /// A frame arrived.
    Frame {
        /// Kilo-ticks.
        now: u32,
        /// The receiver's distance estimate.
        distance_mm: u8,
        /// The 12 bytes as received (possibly corrupted).
        bytes: [u8; FRAME_LEN],
    },
    /// The robot's broadcast went out.
    Transmitted {
        /// Kilo-ticks.
        now: u32,
    },
    /// The channel was busy when the robot tried to send.
    ChannelBusy {
        /// Kilo-ticks.
        now: u32,
    },
    /// The runtime asked whether a frame is ready ([`Behaviour::poll_transmit`]; only the
    /// authors' transmit timing prepares anything there).
    Poll {
        /// Kilo-ticks.
        now: u32,
    },
}

/// Why a record could not be decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TraceError {
    /// Fewer bytes than the record needs.
    Truncated,
    /// Unknown input kind or header magic.
    BadTag(u8),
    /// The header's parameters do not validate.
    BadParams,
}

impl core::fmt::Display for TraceError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            TraceError::Truncated => write!(f, "trace record is truncated"),
            TraceError::BadTag(t) => write!(
                f,
                "trace record kind or header magic byte {t:#04x} is unknown"
            ),
            TraceError::BadParams => write!(f, "trace header parameters do not validate"),
        }
    }
}

impl core::error::Error for TraceError {}

impl TraceInput {
    /// Longest encoded input.
    pub const MAX_LEN: usize = 18;

    /// The event's kilo-tick.
    pub const fn now(&self) -> u32 {
        match *self {
            TraceInput::Tick { now }
            | TraceInput::Frame { now, .. }
            | TraceInput::Transmitted { now }
            | TraceInput::ChannelBusy { now }
            | TraceInput::Poll { now } => now,
        }
    }

    const fn kind(&self) -> u8 {
        match self {
            TraceInput::Tick { .. } => 1,
            TraceInput::Frame { .. } => 2,
            TraceInput::Transmitted { .. } => 3,
            TraceInput::ChannelBusy { .. } => 4,
            TraceInput::Poll { .. } => 5,
        }
    }

    /// Encoded length of a record starting with kind byte `kind`.
    pub const fn len_for_kind(kind: u8) -> Option<usize> {
        match kind {
            1 | 3 | 4 | 5 => Some(5),
            2 => Some(18),
            _ => None,
        }
    }

    /// Writes the record into `out`; returns its length.
    pub fn encode(&self, out: &mut [u8; Self::MAX_LEN]) -> usize {
        out[0] = self.kind();
        out[1..5].copy_from_slice(&self.now().to_le_bytes());
        if let TraceInput::Frame {
            distance_mm, bytes, ..
        } = *self
        {
            out[5] = distance_mm;
            out[6..18].copy_from_slice(&bytes);
            18
        } else {
            5
        }
    }

    /// Reads one record from the front of `bytes`; returns it and its length.
    pub fn decode(bytes: &[u8]) -> Result<(TraceInput, usize), TraceError> {
        let kind = *bytes.first().ok_or(TraceError::Truncated)?;
        let len = Self::len_for_kind(kind).ok_or(TraceError::BadTag(kind))?;
        let rec = bytes.get(..len).ok_or(TraceError::Truncated)?;
        let now = match rec.get(1..5) {
            Some(&[a, b, c, d]) => u32::from_le_bytes([a, b, c, d]),
            _ => return Err(TraceError::Truncated),
        };
        let input = match kind {
            1 => TraceInput::Tick { now },
            3 => TraceInput::Transmitted { now },
            4 => TraceInput::ChannelBusy { now },
            5 => TraceInput::Poll { now },
            _ => {
                // Checked accesses, so no slice-index panic is linked into the AVR build.
                let (Some(&distance_mm), Some(body)) = (rec.get(5), rec.get(6..18)) else {
                    return Err(TraceError::Truncated);
                };
                let mut frame = [0u8; FRAME_LEN];
                frame.copy_from_slice(body);
                TraceInput::Frame {
                    now,
                    distance_mm,
                    bytes: frame,
                }
            }
        };
        Ok((input, len))
    }
}

/// The robot's parameters, seed and start: everything besides the inputs that decides its
/// outputs. The robot is `Behaviour::new_single(params, seed, start)` (the firmware's
/// `restart` with the same arguments), so one seed feeds the motion, channel and timeout
/// streams (each salted differently).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TraceHeader {
    /// The parameters.
    pub params: RobotParams,
    /// The robot's seed.
    pub seed: u64,
    /// Kilo-tick at which the robot starts (RUN).
    pub start: u32,
}

/// Little-endian cursor over a fixed buffer; out-of-range reads yield `None`.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let s = self.bytes.get(self.at..self.at + N)?;
        self.at += N;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Some(a)
    }
    fn u8(&mut self) -> Option<u8> {
        Some(self.take::<1>()?[0])
    }
    fn u16(&mut self) -> Option<u16> {
        Some(u16::from_le_bytes(self.take()?))
    }
    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take()?))
    }
    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take()?))
    }
}

struct Writer<'a> {
    bytes: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn put(&mut self, b: &[u8]) {
        if let Some(d) = self.bytes.get_mut(self.at..self.at + b.len()) {
            d.copy_from_slice(b);
        }
        self.at += b.len();
    }
}

const MAGIC: [u8; 4] = *b"QST2";

impl TraceHeader {
    /// Encoded length.
    pub const LEN: usize =
        4 + 2 + 1 + 4 + (1 + 4 + 1 + 1 + 1 + 1) + 1 + 4 + 2 + 4 + (3 + 16) + 2 + 8 + 4;

    /// Encodes the header.
    pub fn encode(&self) -> [u8; Self::LEN] {
        let mut out = [0u8; Self::LEN];
        let p = &self.params;
        let mut w = Writer {
            bytes: &mut out,
            at: 0,
        };
        w.put(&MAGIC);
        w.put(&p.uid.to_le_bytes());
        w.put(&[p.committed as u8]);
        w.put(&p.arena.width_mm.to_le_bytes());
        w.put(&p.arena.height_mm.to_le_bytes());
        let (kind, mean, k, above) = match p.protocol.protocol {
            Protocol::An => (0u8, 0u32, 0u8, false),
            Protocol::AnT { mean } => (1, mean.0.to_bits(), 0, false),
            Protocol::AnTk {
                mean,
                k,
                mask_when_above_k,
            } => (2, mean.0.to_bits(), k, mask_when_above_k),
        };
        w.put(&[kind]);
        w.put(&mean.to_le_bytes());
        w.put(&[
            k,
            above as u8,
            p.protocol.time_base.bits,
            p.protocol.time_base.shift,
        ]);
        w.put(&[p.buffer_capacity]);
        w.put(&p.threshold.num().to_le_bytes());
        w.put(&p.threshold.den().to_le_bytes());
        w.put(&[p.rule.min_messages, p.rule.count_own_state as u8]);
        let m = &p.motors;
        w.put(&[m.turn_left, m.turn_right, m.straight_left, m.straight_right]);
        let wk = &p.walk;
        let style = match wk.style {
            WalkStyle::Paper => 0u8,
            WalkStyle::Authors => 1,
        };
        w.put(&[style, wk.straight_speed_mm_s, wk.turn_speed_deg_s]);
        for v in [
            wk.wall_margin_mm,
            wk.far_wall_margin_mm,
            wk.arrival_mm,
            wk.push_mm,
            wk.escape_clear_mm,
            wk.give_up_percent,
            wk.escape_limit_ticks,
            wk.fix_timeout_ticks,
        ] {
            w.put(&v.to_le_bytes());
        }
        let timing = match p.tx_timing {
            TxTiming::Kilolib => 0u8,
            TxTiming::Authors => 1,
        };
        w.put(&[p.tx_period_ticks, timing]);
        w.put(&self.seed.to_le_bytes());
        w.put(&self.start.to_le_bytes());
        out
    }

    /// Decodes and validates a header.
    pub fn decode(bytes: &[u8]) -> Result<TraceHeader, TraceError> {
        let mut r = Reader { bytes, at: 0 };
        let magic = r.take::<4>().ok_or(TraceError::Truncated)?;
        if magic != MAGIC {
            return Err(TraceError::BadTag(magic[0]));
        }
        Self::decode_fields(&mut r)
            .ok_or(TraceError::Truncated)?
            .ok_or(TraceError::BadParams)
    }

    fn decode_fields(r: &mut Reader<'_>) -> Option<Option<TraceHeader>> {
        let uid = r.u16()?;
        let committed = r.u8()? != 0;
        let arena = Arena {
            width_mm: r.u16()?,
            height_mm: r.u16()?,
        };
        let kind = r.u8()?;
        let mean = TimeoutMean(U24F8::from_bits(r.u32()?));
        let k = r.u8()?;
        let above = r.u8()? != 0;
        let time_base = TimeBase {
            bits: r.u8()?,
            shift: r.u8()?,
        };
        let buffer_capacity = r.u8()?;
        let (num, den) = (r.u16()?, r.u16()?);
        let rule = QuorumRule {
            min_messages: r.u8()?,
            count_own_state: r.u8()? != 0,
        };
        let motors = MotorCalibration {
            turn_left: r.u8()?,
            turn_right: r.u8()?,
            straight_left: r.u8()?,
            straight_right: r.u8()?,
        };
        let style = match r.u8()? {
            0 => WalkStyle::Paper,
            1 => WalkStyle::Authors,
            _ => return Some(None),
        };
        let walk = WalkParams {
            style,
            straight_speed_mm_s: r.u8()?,
            turn_speed_deg_s: r.u8()?,
            wall_margin_mm: r.u16()?,
            far_wall_margin_mm: r.u16()?,
            arrival_mm: r.u16()?,
            push_mm: r.u16()?,
            escape_clear_mm: r.u16()?,
            give_up_percent: r.u16()?,
            escape_limit_ticks: r.u16()?,
            fix_timeout_ticks: r.u16()?,
        };
        let tx_period_ticks = r.u8()?;
        let tx_timing = match r.u8()? {
            0 => TxTiming::Kilolib,
            1 => TxTiming::Authors,
            _ => return Some(None),
        };
        let seed = r.u64()?;
        let start = r.u32()?;
        let protocol = match kind {
            0 => Protocol::An,
            1 => Protocol::AnT { mean },
            2 => Protocol::AnTk {
                mean,
                k,
                mask_when_above_k: above,
            },
            _ => return Some(None),
        };
        let threshold = match Threshold::new(num, den) {
            Some(t) => t,
            None => return Some(None),
        };
        let params = RobotParams {
            uid,
            committed,
            arena,
            protocol: ProtocolConfig {
                protocol,
                time_base,
            },
            buffer_capacity,
            threshold,
            rule,
            motors,
            walk,
            tx_period_ticks,
            tx_timing,
        };
        match params.validate() {
            Ok(params) => Some(Some(TraceHeader {
                params,
                seed,
                start,
            })),
            Err(_) => Some(None),
        }
    }
}

/// What the robot shows after one input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TraceOutput {
    /// The input's kind byte (1..=4), so records line up.
    pub kind: u8,
    /// The input's kilo-tick.
    pub now: u32,
    /// Left and right motor duty.
    pub motors: (u8, u8),
    /// bit 0 spin-up, bits 1-2 motion (stop, straight, left, right), bits 3-4 walk state,
    /// bit 5 quorum bit, bit 6 own commitment, bit 7 transmit due.
    pub flags: u8,
    /// LED as `r << 4 | g << 2 | b`.
    pub led: u8,
    /// stored, counted, committed.
    pub estimate: (u8, u8, u8),
    /// Per input: the frame outcome code, the busy back-off, or 0.
    pub detail: u8,
    /// The current waypoint, (0xFFFF, 0xFFFF) when none.
    pub waypoint: (u16, u16),
    /// CRC of the frame the robot would broadcast now.
    pub message_crc: u16,
    /// CRC-16 of the robot's whole state ([`crate::digest::state_digest`], an explicit byte
    /// encoding): buffer entries and stamps, random generators, timers, walk, counters.
    /// Catches a difference before it shows in an output.
    pub state_crc: u16,
}

impl TraceOutput {
    /// Encoded length.
    pub const LEN: usize = 21;

    /// Encodes the record.
    pub fn encode(&self) -> [u8; Self::LEN] {
        let mut out = [0u8; Self::LEN];
        let mut w = Writer {
            bytes: &mut out,
            at: 0,
        };
        w.put(&[self.kind]);
        w.put(&self.now.to_le_bytes());
        w.put(&[self.motors.0, self.motors.1, self.flags, self.led]);
        w.put(&[
            self.estimate.0,
            self.estimate.1,
            self.estimate.2,
            self.detail,
        ]);
        w.put(&self.waypoint.0.to_le_bytes());
        w.put(&self.waypoint.1.to_le_bytes());
        w.put(&self.message_crc.to_le_bytes());
        w.put(&self.state_crc.to_le_bytes());
        out
    }

    /// Decodes a record.
    pub fn decode(b: &[u8]) -> Result<TraceOutput, TraceError> {
        let mut r = Reader { bytes: b, at: 0 };
        let f = || TraceError::Truncated;
        Ok(TraceOutput {
            kind: r.u8().ok_or_else(f)?,
            now: r.u32().ok_or_else(f)?,
            motors: (r.u8().ok_or_else(f)?, r.u8().ok_or_else(f)?),
            flags: r.u8().ok_or_else(f)?,
            led: r.u8().ok_or_else(f)?,
            estimate: (
                r.u8().ok_or_else(f)?,
                r.u8().ok_or_else(f)?,
                r.u8().ok_or_else(f)?,
            ),
            detail: r.u8().ok_or_else(f)?,
            waypoint: (r.u16().ok_or_else(f)?, r.u16().ok_or_else(f)?),
            message_crc: r.u16().ok_or_else(f)?,
            state_crc: r.u16().ok_or_else(f)?,
        })
    }
}

/// Walks the input records of a trace file after its header.
#[derive(Clone, Debug)]
pub struct TraceReader<'a> {
    rest: &'a [u8],
}

impl<'a> TraceReader<'a> {
    /// Splits a trace file into its header and a reader over its inputs.
    pub fn open(file: &'a [u8]) -> Result<(TraceHeader, TraceReader<'a>), TraceError> {
        let header = TraceHeader::decode(file)?;
        let rest = file.get(TraceHeader::LEN..).ok_or(TraceError::Truncated)?;
        Ok((header, TraceReader { rest }))
    }
}

impl Iterator for TraceReader<'_> {
    type Item = Result<TraceInput, TraceError>;
    fn next(&mut self) -> Option<Self::Item> {
        if self.rest.is_empty() {
            return None;
        }
        match TraceInput::decode(self.rest) {
            Ok((input, len)) => {
                self.rest = self.rest.get(len..).unwrap_or(&[]);
                Some(Ok(input))
            }
            Err(e) => {
                self.rest = &[];
                Some(Err(e))
            }
        }
    }
}

/// A one-byte code for a frame outcome (the trace's `detail`).
pub const fn outcome_code(o: &FrameOutcome) -> u8 {
    use crate::behaviour::DropReason;
    match o {
        FrameOutcome::Quorum { committed: false } => 1,
        FrameOutcome::Quorum { committed: true } => 2,
        FrameOutcome::Ark { .. } => 3,
        FrameOutcome::ArkNotForMe => 4,
        FrameOutcome::System(_) => 5,
        FrameOutcome::Dropped(DropReason::BadCrc) => 6,
        FrameOutcome::Dropped(DropReason::MalformedQuorum) => 7,
        FrameOutcome::Dropped(DropReason::MalformedArk(_)) => 8,
        FrameOutcome::Dropped(DropReason::UnknownType(_)) => 9,
    }
}

/// Feeds one input to `robot` and snapshots its outputs. `tag` goes with a received frame.
pub fn apply<S: QuorumSink<T> + StateDigest, T: Copy>(
    robot: &mut Behaviour<S, T>,
    input: &TraceInput,
    tag: T,
) -> TraceOutput {
    let detail = match *input {
        TraceInput::Tick { now } => {
            robot.on_tick(now);
            0
        }
        TraceInput::Frame {
            now,
            distance_mm,
            bytes,
        } => outcome_code(&robot.on_frame(&bytes, distance_mm, tag, now)),
        TraceInput::Transmitted { now } => {
            robot.on_transmitted(now);
            0
        }
        TraceInput::ChannelBusy { now } => robot.on_channel_busy(now),
        TraceInput::Poll { now } => robot.poll_transmit(now) as u8,
    };
    snapshot(robot, input, detail)
}

fn snapshot<S: QuorumSink<T> + StateDigest, T: Copy>(
    robot: &Behaviour<S, T>,
    input: &TraceInput,
    detail: u8,
) -> TraceOutput {
    let now = input.now();
    let m = robot.motors();
    let motion = match m.motion {
        Motion::Stop => 0u8,
        Motion::Straight => 1,
        Motion::Left => 2,
        Motion::Right => 3,
    };
    let walk = match robot.walk_state() {
        WalkState::AwaitingFix => 0u8,
        WalkState::ToWaypoint => 1,
        WalkState::Escaping => 2,
    };
    let flags = (m.spin_up as u8)
        | motion << 1
        | walk << 3
        | (robot.quorum_bit() as u8) << 5
        | (robot.committed() as u8) << 6
        | (robot.transmit_due(now) as u8) << 7;
    let led = robot.led();
    let e = robot.estimate();
    let (wx, wy) = robot.waypoint().unwrap_or((0xFFFF, 0xFFFF));
    let msg = robot.message();
    let crc = u16::from_le_bytes([msg.bytes()[10], msg.bytes()[11]]);
    TraceOutput {
        kind: input.kind(),
        now,
        motors: (m.left, m.right),
        flags,
        led: (led.r & 3) << 4 | (led.g & 3) << 2 | (led.b & 3),
        estimate: (e.stored, e.counted, e.committed),
        detail,
        waypoint: (wx, wy),
        message_crc: crc,
        state_crc: crate::digest::state_digest(robot),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn header_round_trip() {
        let base = TimeBase { bits: 15, shift: 0 };
        let params = RobotParams {
            uid: 17,
            committed: true,
            arena: Arena::SMALL,
            protocol: ProtocolConfig {
                protocol: Protocol::AnTk {
                    mean: TimeoutMean::from_seconds(300, base).unwrap(),
                    k: 5,
                    mask_when_above_k: false,
                },
                time_base: base,
            },
            buffer_capacity: 24,
            threshold: Threshold::from_percent(64).unwrap(),
            rule: QuorumRule::PAPER,
            motors: MotorCalibration::TYPICAL,
            walk: WalkParams::PAPER,
            tx_period_ticks: 16,
            tx_timing: crate::params::TxTiming::Kilolib,
        };
        let h = TraceHeader {
            params,
            seed: 0x1234_5678_9abc_def0,
            start: 42,
        };
        assert_eq!(TraceHeader::decode(&h.encode()), Ok(h));
        let mut bad = h.encode();
        bad[4 + 2 + 1 + 4] = 9; // protocol kind
        assert_eq!(TraceHeader::decode(&bad), Err(TraceError::BadParams));
        assert_eq!(
            TraceHeader::decode(&h.encode()[..20]),
            Err(TraceError::Truncated)
        );
    }

    #[test]
    fn the_state_digest_sees_what_outputs_do_not() {
        use crate::behaviour::SingleSensor;
        use crate::digest::state_digest;
        type Robot = Behaviour<SingleSensor<u16, 24>, ()>;
        let base = TimeBase { bits: 15, shift: 0 };
        let params = RobotParams {
            uid: 1,
            committed: false,
            arena: Arena::SMALL,
            protocol: ProtocolConfig {
                protocol: Protocol::AnT {
                    mean: TimeoutMean::from_seconds(60, base).unwrap(),
                },
                time_base: base,
            },
            buffer_capacity: 24,
            threshold: Threshold::from_percent(60).unwrap(),
            rule: QuorumRule::PAPER,
            motors: MotorCalibration::TYPICAL,
            walk: WalkParams::PAPER,
            tx_period_ticks: 16,
            tx_timing: crate::params::TxTiming::Kilolib,
        };
        let mut a = Robot::new_single(params, 5, 0).unwrap();
        let mut b = Robot::new_single(params, 5, 0).unwrap();
        let mut c = Robot::new_single(params, 6, 0).unwrap();
        assert_eq!(state_digest(&a), state_digest(&b));
        // Another seed: same visible outputs at the start, different generator state.
        assert_ne!(state_digest(&a), state_digest(&c));
        let q = *crate::frame::QuorumMessage { committed: true }
            .encode()
            .bytes();
        let input = TraceInput::Frame {
            now: 3,
            distance_mm: 40,
            bytes: q,
        };
        let (oa, ob) = (apply(&mut a, &input, ()), apply(&mut b, &input, ()));
        assert_eq!(oa, ob);
        let _ = apply(&mut c, &input, ());
        // Same message, different drawn timeout: estimates agree, the digest does not.
        assert_eq!(a.estimate(), c.estimate());
        assert_ne!(state_digest(&a), state_digest(&c));
    }

    proptest! {
        #[test]
        fn input_round_trip(kind in 1u8..=4, now: u32, d: u8, bytes in proptest::array::uniform12(any::<u8>())) {
            let input = match kind {
                1 => TraceInput::Tick { now },
                2 => TraceInput::Frame { now, distance_mm: d, bytes },
                3 => TraceInput::Transmitted { now },
                _ => TraceInput::ChannelBusy { now },
            };
            let mut buf = [0u8; TraceInput::MAX_LEN];
            let n = input.encode(&mut buf);
            prop_assert_eq!(TraceInput::decode(&buf[..n]), Ok((input, n)));
            prop_assert_eq!(TraceInput::decode(&buf[..n - 1]), Err(TraceError::Truncated));
        }

        #[test]
        fn decoding_garbage_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..80)) {
            let _ = TraceInput::decode(&bytes);
            let _ = TraceOutput::decode(&bytes);
            let _ = TraceHeader::decode(&bytes);
        }
    }
}
