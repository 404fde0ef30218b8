//! Trace replay for the equivalence tests: one trace (`qs_core::trace` format) fed into the
//! firmware ELF in simavr (its `trace-replay` build) and into the host build of qs-core, the
//! outputs compared byte for byte; and a deterministic generator of traces.

use std::fmt::Write as _;
use std::path::Path;

use qs_core::abi::mailbox;
use qs_core::ark::{ArkCommand, ArkMessage, PositionFix, PositionGrid, Slot};
use qs_core::behaviour::{Behaviour, SingleSensor};
use qs_core::frame::{message_type, Frame, QuorumMessage, FRAME_LEN};
use qs_core::trace::{apply, TraceHeader, TraceInput, TraceOutput, TraceReader};
use qs_core::RobotRng;
use simavr_kilobot::{EepromImage, Kilobot};

/// A trace file split into its header and inputs.
pub struct Trace {
    pub header: TraceHeader,
    pub inputs: Vec<TraceInput>,
}

impl Trace {
    /// Decodes a trace file (header, then input records).
    pub fn parse(file: &[u8]) -> Result<Trace, String> {
        let (header, reader) =
            TraceReader::open(file).map_err(|e| format!("trace header: {e:?}"))?;
        let inputs = reader
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| format!("trace input: {e:?}"))?;
        Ok(Trace { header, inputs })
    }

    /// The trace file.
    pub fn encode(&self) -> Vec<u8> {
        let mut file = self.header.encode().to_vec();
        let mut buf = [0u8; TraceInput::MAX_LEN];
        for input in &self.inputs {
            let n = input.encode(&mut buf);
            file.extend_from_slice(&buf[..n]);
        }
        file
    }
}

/// The host build of the firmware's robot, `Behaviour<SingleSensor<u16, B_M>, ()>`, for the
/// two buffer sizes the equivalence tests use (N = 25 and 100).
pub enum HostRobot {
    B24(Box<Behaviour<SingleSensor<u16, 24>, ()>>),
    B99(Box<Behaviour<SingleSensor<u16, 99>, ()>>),
}

impl HostRobot {
    /// `Behaviour::new_single(params, seed, start)`, as the firmware's `restart` builds it.
    pub fn new(h: &TraceHeader) -> Result<HostRobot, String> {
        let err = |e| format!("new_single: {e:?}");
        match h.params.buffer_capacity {
            24 => Ok(HostRobot::B24(Box::new(
                Behaviour::new_single(h.params, h.seed, h.start).map_err(err)?,
            ))),
            99 => Ok(HostRobot::B99(Box::new(
                Behaviour::new_single(h.params, h.seed, h.start).map_err(err)?,
            ))),
            b => Err(format!("no host robot for B_M = {b} (24 or 99)")),
        }
    }

    /// `qs_core::trace::apply`.
    pub fn apply(&mut self, input: &TraceInput) -> TraceOutput {
        match self {
            HostRobot::B24(r) => apply(r, input, ()),
            HostRobot::B99(r) => apply(r, input, ()),
        }
    }
}

/// Every output of the host build, in order.
pub fn replay_host(trace: &Trace) -> Result<Vec<TraceOutput>, String> {
    let mut robot = HostRobot::new(&trace.header)?;
    Ok(trace.inputs.iter().map(|i| robot.apply(i)).collect())
}

/// Cycles one record may take at most (a reception with B_M = 99 takes a few thousand).
const RECORD_BUDGET_CYCLES: u64 = 4_000_000;

/// The firmware's answers to a trace, and what simavr spent on them.
pub struct FirmwareRun {
    pub outputs: Vec<TraceOutput>,
    /// AVR cycles from the header to the last answer.
    pub cycles: u64,
}

/// Replays `trace` into a `trace-replay` firmware ELF in simavr: the header, then every input,
/// one mailbox record at a time. Stops at the first input whose answer is not an output.
pub fn replay_firmware(elf: &Path, trace: &Trace) -> Result<FirmwareRun, String> {
    let mut kb = Kilobot::load(elf, &EepromImage::calibrated(1)).map_err(|e| e.to_string())?;
    let (addr, size) = kb.symbol("TRACE_MAILBOX").map_err(|e| e.to_string())?;
    let capacity = size as usize - 2;
    if kb
        .run_until_byte(addr, RECORD_BUDGET_CYCLES, |s| s == mailbox::READY)
        .is_none()
    {
        return Err("the firmware never set TRACE_MAILBOX ready".into());
    }
    let start = kb.cycle();
    let post = |kb: &mut Kilobot, record: &[u8]| -> Result<Vec<u8>, String> {
        assert!(record.len() <= capacity);
        kb.write_data(addr + 2, record);
        kb.write_data(addr, &[mailbox::POSTED, record.len() as u8]);
        let state = kb
            .run_until_byte(addr, RECORD_BUDGET_CYCLES, |s| s != mailbox::POSTED)
            .ok_or_else(|| {
                format!(
                    "no answer within {RECORD_BUDGET_CYCLES} cycles (pc {:#x})",
                    kb.pc()
                )
            })?;
        let len = kb.data_byte(addr + 1) as usize;
        let bytes = kb.read_data(addr + 2, len.min(capacity));
        match state {
            mailbox::OUTPUT | mailbox::STARTED => Ok(bytes),
            mailbox::REJECTED => Err(format!(
                "firmware rejected the record (code {:?})",
                bytes.first()
            )),
            s => Err(format!("unexpected mailbox state {s}")),
        }
    };
    post(&mut kb, &trace.header.encode())?;
    let mut outputs = Vec::with_capacity(trace.inputs.len());
    let mut buf = [0u8; TraceInput::MAX_LEN];
    for (i, input) in trace.inputs.iter().enumerate() {
        let n = input.encode(&mut buf);
        let bytes = post(&mut kb, &buf[..n]).map_err(|e| format!("event {i} {input:?}: {e}"))?;
        outputs.push(TraceOutput::decode(&bytes).map_err(|e| format!("event {i}: output {e:?}"))?);
    }
    Ok(FirmwareRun {
        outputs,
        cycles: kb.cycle() - start,
    })
}

/// Where two output sequences first differ, with everything needed to read it.
pub fn first_divergence(
    inputs: &[TraceInput],
    a: &[TraceOutput],
    b: &[TraceOutput],
) -> Option<(usize, String)> {
    let n = a.len().min(b.len());
    let i = match (0..n).find(|&i| a[i].encode() != b[i].encode()) {
        Some(i) => i,
        None if a.len() == b.len() => return None,
        None => n,
    };
    let mut s = String::new();
    let _ = writeln!(s, "first diverging event: #{i} of {}", inputs.len());
    let _ = writeln!(s, "  input: {:?}", inputs.get(i));
    let _ = writeln!(
        s,
        "  firmware (simavr): {}",
        a.get(i).map(describe).unwrap_or_else(|| "(none)".into())
    );
    let _ = writeln!(
        s,
        "  host (qs-core):    {}",
        b.get(i).map(describe).unwrap_or_else(|| "(none)".into())
    );
    Some((i, s))
}

/// An output, field by field, flags decoded.
pub fn describe(o: &TraceOutput) -> String {
    let f = o.flags;
    let motion = ["stop", "straight", "left", "right"][((f >> 1) & 3) as usize];
    let walk = ["awaiting-fix", "to-waypoint", "escaping", "?"][((f >> 3) & 3) as usize];
    format!(
        "kind {} now {} motors {:?} [spin_up {} motion {motion} walk {walk} quorum {} committed {} transmit_due {}] \
         led {:#04x} estimate(stored, counted, committed) {:?} detail {} waypoint {:?} message_crc {:#06x} state_crc {:#06x}",
        o.kind,
        o.now,
        o.motors,
        f & 1,
        (f >> 5) & 1,
        (f >> 6) & 1,
        (f >> 7) & 1,
        o.led,
        o.estimate,
        o.detail,
        o.waypoint,
        o.message_crc,
        o.state_crc
    )
}

/// What [`generate`] makes.
#[derive(Clone, Debug)]
pub struct GenConfig {
    /// The robot.
    pub header: TraceHeader,
    /// Kilo-ticks after `header.start`.
    pub ticks: u32,
    /// Robots in range, each broadcasting every 16 ticks.
    pub neighbours: u8,
    /// Seed of the generator's own choices.
    pub seed: u64,
}

/// Counts of what a generated trace holds.
#[derive(Clone, Debug, Default)]
pub struct GenStats {
    pub ticks: u32,
    pub quorum_frames: u32,
    pub corrupted: u32,
    pub malformed: u32,
    pub ark_fixes: u32,
    pub ark_commands: u32,
    pub transmitted: u32,
    pub busy: u32,
}

struct GenRng(RobotRng);

impl GenRng {
    fn below(&mut self, n: u32) -> u32 {
        ((self.0.next_word() as u64 * n as u64) >> 32) as u32
    }
    /// True with probability `per_mille` / 1000.
    fn chance(&mut self, per_mille: u32) -> bool {
        self.below(1000) < per_mille
    }
}

/// A deterministic trace for one robot: a tick every kilo-tick; quorum frames from
/// `neighbours` robots (each every 16 ticks, 85 % heard, committed with probability 90 % and
/// 25 % in turn, 2.5 minutes each, so the estimate crosses tau); corrupted frames (bit flips),
/// malformed quorum payloads, unknown and system types; ARK position fixes each second from a
/// pose that follows the robot's own motor commands and is now and then shoved aside (so
/// waypoints are reached, pushes and escapes happen), with 7 s blackouts every 3 minutes (the fix watchdog), ARK slots for other robots,
/// commitment and threshold commands, and a malformed slot; a transmission or a busy channel
/// whenever the robot says one is due. Closed loop on the host build of the robot (only to
/// know its motion and when it transmits).
pub fn generate(cfg: &GenConfig) -> Result<(Trace, GenStats), String> {
    let h = cfg.header;
    let p = h.params;
    let mut robot = HostRobot::new(&h)?;
    let mut rng = GenRng(RobotRng::seed_from_u64(cfg.seed));
    let grid = PositionGrid::new(p.arena);
    let mut stats = GenStats::default();
    let mut inputs = Vec::new();
    let (w, hgt) = (p.arena.width_mm as f64, p.arena.height_mm as f64);
    let (mut x, mut y, mut heading) = (w * 0.3, hgt * 0.6, 1.0f64);
    let phases: Vec<u32> = (0..cfg.neighbours).map(|_| rng.below(16)).collect();
    let push =
        |inputs: &mut Vec<TraceInput>, robot: &mut HostRobot, input: TraceInput| -> TraceOutput {
            inputs.push(input);
            robot.apply(&input)
        };
    for dt in 1..=cfg.ticks {
        let now = h.start.wrapping_add(dt);
        let out = push(&mut inputs, &mut robot, TraceInput::Tick { now });
        stats.ticks += 1;
        if out.flags & 0x80 != 0 {
            if rng.chance(150) {
                push(&mut inputs, &mut robot, TraceInput::ChannelBusy { now });
                stats.busy += 1;
            } else {
                push(&mut inputs, &mut robot, TraceInput::Transmitted { now });
                stats.transmitted += 1;
            }
        }
        // The pose follows the motors: 10 mm/s straight, 45 deg/s pivots, walls stop it.
        match (out.flags >> 1) & 3 {
            1 => {
                x = (x + heading.cos() * 10.0 / 31.0).clamp(0.0, w);
                y = (y + heading.sin() * 10.0 / 31.0).clamp(0.0, hgt);
            }
            2 => heading += std::f64::consts::PI / 4.0 / 31.0,
            3 => heading -= std::f64::consts::PI / 4.0 / 31.0,
            _ => {}
        }
        // Now and then another robot shoves this one 4 cm aside (the walk sees the distance
        // grow: pushes and escapes).
        if rng.chance(3) {
            let a = rng.below(360) as f64 * std::f64::consts::PI / 180.0;
            x = (x + a.cos() * 40.0).clamp(0.0, w);
            y = (y + a.sin() * 40.0).clamp(0.0, hgt);
        }
        let mut frames: Vec<(u8, [u8; FRAME_LEN])> = Vec::new();
        // Fraction committed: 90 % and 25 % in turn, 2.5 minutes (4650 ticks) each.
        let g_per_mille = if (dt / 4650) % 2 == 0 { 900 } else { 250 };
        for &ph in &phases {
            if dt % 16 != ph || !rng.chance(850) {
                continue;
            }
            let committed = rng.below(1000) < g_per_mille;
            let mut bytes = *QuorumMessage { committed }.encode().bytes();
            let roll = rng.below(1000);
            if roll < 30 {
                let bit = rng.below(96);
                bytes[(bit / 8) as usize] ^= 1 << (bit % 8);
                stats.corrupted += 1;
            } else if roll < 36 {
                let mut data = [0u8; 9];
                data[0] = 2 + rng.below(200) as u8;
                bytes = *Frame::new(data, message_type::QUORUM).bytes();
                stats.malformed += 1;
            } else if roll < 40 {
                bytes = *Frame::new(
                    [rng.below(256) as u8; 9],
                    [0x05, 0x41, 0x80, 0x90][rng.below(4) as usize],
                )
                .bytes();
                stats.malformed += 1;
            } else {
                stats.quorum_frames += 1;
            }
            frames.push((33 + rng.below(120) as u8, bytes));
        }
        // ARK once a second, except for 7 s every 3 minutes.
        if dt % 31 == 0 && dt % 5580 > 217 {
            let mut msg = ArkMessage::new();
            if rng.chance(300) {
                msg.push(p.uid ^ 1, ArkCommand::SetCommitment(true))
                    .map_err(|e| format!("{e:?}"))?;
            }
            let turn = heading.rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU;
            let fix =
                PositionFix::quantise(&grid, x as u16, y as u16, (turn * 65536.0) as u32 as u16);
            msg.push(p.uid, ArkCommand::Position(fix))
                .map_err(|e| format!("{e:?}"))?;
            stats.ark_fixes += 1;
            frames.push((0, *msg.frame().bytes()));
        }
        if dt % 3100 == 1550 {
            let mut msg = ArkMessage::new();
            let command = if dt % 6200 == 1550 {
                ArkCommand::SetThreshold(50 + rng.below(45) as u8)
            } else {
                ArkCommand::SetCommitment(rng.chance(500))
            };
            msg.push(p.uid, command).map_err(|e| format!("{e:?}"))?;
            stats.ark_commands += 1;
            frames.push((0, *msg.frame().bytes()));
        }
        if dt % 4000 == 2000 {
            // A reserved control operation for this robot: malformed, dropped and counted.
            let slot = Slot {
                id: p.uid,
                kind: 15,
                data: 2 << 8,
            }
            .encode();
            let mut data = [0xFFu8; 9];
            data[..3].copy_from_slice(&slot);
            frames.push((0, *Frame::new(data, message_type::ARK).bytes()));
            stats.malformed += 1;
        }
        // Arrival order within the tick.
        for i in (1..frames.len()).rev() {
            frames.swap(i, rng.below(i as u32 + 1) as usize);
        }
        for (distance_mm, bytes) in frames {
            push(
                &mut inputs,
                &mut robot,
                TraceInput::Frame {
                    now,
                    distance_mm,
                    bytes,
                },
            );
        }
    }
    Ok((Trace { header: h, inputs }, stats))
}
