//! Peak stack: run the firmware in simavr through a scripted worst case and track the lowest
//! stack pointer.
//!
//! The ATmega328P's stack starts at RAMEND (0x8FF) and grows down; a push stores at SP and then
//! decrements it, so the bytes in use when SP is lowest are RAMEND - min SP. The behaviour (and
//! with it the protocol buffer) lives in `main`'s frame, so it is part of this figure.
//!
//! The scenario: boot, the overhead controller's RUN, then a stream of quorum messages at the
//! IR receiver (some with a broken CRC) that fills the buffer and keeps arriving on a full one,
//! interleaved with ARK position fixes so the random walk drives the motors, while the firmware
//! evaluates the quorum on every pass of its loop and broadcasts its own message. A measurement
//! is refused unless the run shows that this happened: the firmware running, at least B_M
//! quorum messages received, messages transmitted, motors driven.
//!
//! The figure is the deepest stack this run reached, not a proof of the deepest possible: an
//! interrupt that arrives at a deeper point of the main loop than any seen here adds to it.

use std::path::Path;

use qs_core::ark::{ArkCommand, ArkMessage, PositionFix};
use qs_core::frame::{Frame, QuorumMessage, FRAME_LEN};
use serde::Serialize;
use simavr_kilobot::{waveform, EepromImage, Kilobot};

use crate::elf::FunctionMap;
use crate::error::Error;

/// Top of SRAM on the ATmega328P, where the stack starts.
pub const RAMEND: u16 = 0x08FF;

/// The OHC's RUN message type.
const RUN: u8 = 0x88;
/// Cycles per millisecond at the Kilobot's 8 MHz.
const CYCLES_PER_MS: u64 = simavr_kilobot::FREQUENCY_HZ as u64 / 1000;

/// The firmware's `FW_PROBE` record: the fields this module reads, at the offsets of
/// `qs_core::abi::Probe` (the firmware's own definition).
mod probe {
    pub use qs_core::abi::probe_offset::{LEN, MAGIC, RECEIVED, SENT, STATE};
    pub use qs_core::abi::state::RUNNING as STATE_RUNNING;
    pub use qs_core::abi::Probe;
    pub const SYMBOL: &str = "FW_PROBE";
    pub const MAGIC_VALUE: u8 = Probe::MAGIC;
}

/// The scripted worst case the firmware is run through.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Scenario {
    /// Robot id written to the EEPROM; ARK fixes are addressed to it.
    pub uid: u16,
    /// B_M: quorum messages that must reach the behaviour for the buffer to be full.
    pub buffer_capacity: u16,
    /// Simulated time from reset to the RUN message, in milliseconds.
    pub boot_ms: u32,
    /// Quorum messages injected at the IR receiver after RUN.
    pub receptions: u32,
    /// Simulated time between the starts of two injected quorum messages, in milliseconds.
    pub reception_interval_ms: u32,
    /// Every n-th injected quorum message has a broken CRC (0: none).
    pub corrupt_every: u32,
    /// Period of the ARK position fixes, in milliseconds.
    pub fix_interval_ms: u32,
    /// Simulated time after RUN, in milliseconds.
    pub duration_ms: u32,
}

impl Scenario {
    /// A buffer of `capacity` messages filled about twice over, then two more seconds of
    /// ticks on a full buffer, with position fixes every second.
    pub fn worst_case(capacity: u16) -> Scenario {
        let receptions = 2 * u32::from(capacity) + 40;
        let reception_interval_ms = 20;
        Scenario {
            uid: 7,
            buffer_capacity: capacity,
            boot_ms: 200,
            receptions,
            reception_interval_ms,
            corrupt_every: 10,
            fix_interval_ms: 1000,
            duration_ms: receptions * reception_interval_ms + 2_000,
        }
    }

    /// The frames to inject after RUN, with their start times in ms after RUN, in time order.
    fn script(&self) -> Result<Vec<(u64, [u8; FRAME_LEN])>, Error> {
        let mut events = Vec::new();
        let first = 50u64;
        let interval = u64::from(self.reception_interval_ms.max(6));
        for i in 0..self.receptions {
            let at = first + u64::from(i) * interval;
            if at >= u64::from(self.duration_ms) {
                break;
            }
            // Two thirds committed, so the committed count moves both ways as entries go.
            let mut bytes = *QuorumMessage {
                committed: i % 3 != 0,
            }
            .encode()
            .bytes();
            if self.corrupt_every > 0 && i % self.corrupt_every == self.corrupt_every - 1 {
                bytes[FRAME_LEN - 1] ^= 0x5A;
            }
            events.push((at, bytes));
        }
        let fix_interval = u64::from(self.fix_interval_ms.max(100));
        let mut k = 0u64;
        loop {
            // Half-way between two quorum messages, so the frames do not overlap.
            let at = first + interval / 2 + k * fix_interval;
            if at >= u64::from(self.duration_ms) {
                break;
            }
            // Corners of the arena in turn, headings round the compass: a new leg each fix.
            let fix = PositionFix {
                x_cell: if k & 1 == 0 { 3 } else { 28 },
                y_cell: if k % 4 < 2 { 3 } else { 28 },
                sector: (k * 4 % 15) as u8,
            };
            let mut msg = ArkMessage::new();
            msg.push(self.uid, ArkCommand::Position(fix))
                .map_err(|e| Error::Simulation(format!("ARK fix for uid {}: {e:?}", self.uid)))?;
            events.push((at, *msg.frame().bytes()));
            k += 1;
        }
        events.sort_by_key(|e| e.0);
        Ok(events)
    }
}

/// What the simulation measured.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct StackReport {
    /// RAMEND - min SP.
    pub bytes: u64,
    /// The lowest stack pointer seen.
    pub min_sp: u16,
    pub scenario: Scenario,
    /// Non-system frames the firmware handed to the behaviour (quorum messages and fixes).
    pub frames_received: u16,
    /// Frames the firmware transmitted.
    pub frames_sent: u16,
    /// Flash byte address of the instruction that took the stack to its lowest.
    pub deepest_pc: u32,
    /// The function holding that instruction, when the symbol table says.
    pub deepest_function: Option<String>,
    /// Every function that ran, by the deepest stack seen after one of its instructions.
    pub depth_by_function: Vec<FunctionDepth>,
    /// Deepest stack of the main program alone (outside interrupt handlers).
    pub main_bytes: u64,
    /// Largest interrupt-handler frame (from the return address the hardware pushed), and
    /// its vector number.
    pub handler_bytes: u64,
    pub handler_vector: u8,
}

impl StackReport {
    /// The stack if the largest handler frame landed on the main program's deepest point,
    /// which this run may not have hit: a bound for one level of interrupts.
    pub fn interrupt_bound(&self) -> u64 {
        self.main_bytes + self.handler_bytes
    }
}

impl StackReport {
    /// The report for a lowest stack pointer `min_sp`.
    pub fn from_min_sp(min_sp: u16, scenario: Scenario) -> StackReport {
        StackReport {
            bytes: u64::from(RAMEND.saturating_sub(min_sp)),
            min_sp,
            scenario,
            frames_received: 0,
            frames_sent: 0,
            deepest_pc: 0,
            deepest_function: None,
            depth_by_function: Vec::new(),
            main_bytes: 0,
            handler_bytes: 0,
            handler_vector: 0,
        }
    }
}

/// Runs `elf` through `scenario` in simavr and returns the deepest stack it reached.
pub fn measure_peak_stack(elf: &Path, scenario: &Scenario) -> Result<StackReport, Error> {
    let sim = |e: simavr_kilobot::Error| Error::Simulation(e.to_string());
    let script = scenario.script()?;
    let mut kb = Kilobot::load(elf, &EepromImage::calibrated(scenario.uid)).map_err(sim)?;
    if kb.symbol(probe::SYMBOL).map_err(sim)?.1 < probe::LEN as u64 {
        return Err(Error::Simulation(format!(
            "{} is smaller than the fields read",
            probe::SYMBOL
        )));
    }
    let read_probe = |kb: &Kilobot| kb.read_symbol(probe::SYMBOL).map_err(sim);
    let u16_at = |p: &[u8], at: usize| u16::from_le_bytes([p[at], p[at + 1]]);
    let alive = |kb: &Kilobot, when: &str| {
        if kb.is_stopped() {
            Err(Error::Simulation(format!(
                "the core stopped {when} (pc 0x{:04X})",
                kb.pc()
            )))
        } else {
            Ok(())
        }
    };

    let image = std::fs::read(elf).map_err(|e| Error::Io(elf.to_path_buf(), e))?;
    let functions = FunctionMap::from_image(&image);
    let mut deepest = StackWatch::new(functions);
    let run_at = u64::from(scenario.boot_ms) * CYCLES_PER_MS;
    deepest.run_until(&mut kb, run_at);
    alive(&kb, "during boot")?;
    if read_probe(&kb)?[probe::MAGIC] != probe::MAGIC_VALUE {
        return Err(Error::Simulation(
            "the firmware did not initialise FW_PROBE during boot".into(),
        ));
    }
    let run = Frame::new([0; 9], RUN);
    kb.inject_frame(run.bytes(), kb.cycle() + 100);

    let mut motors_ran = false;
    let mut fixes = 0u32;
    for (at_ms, bytes) in &script {
        let at = run_at + at_ms * CYCLES_PER_MS;
        deepest.run_until(&mut kb, at.saturating_sub(100));
        alive(&kb, "while receiving")?;
        let (left, right) = kb.motor_duties();
        motors_ran |= left > 0 || right > 0;
        if bytes[9] == qs_core::frame::message_type::ARK {
            fixes += 1;
        }
        // A frame must start in the future: simavr applies a past edge at once.
        kb.inject_frame(bytes, at.max(kb.cycle() + 100));
    }
    let end = run_at + u64::from(scenario.duration_ms) * CYCLES_PER_MS;
    while kb.cycle() < end {
        let next = (kb.cycle() + 50 * CYCLES_PER_MS).min(end);
        deepest.run_until(&mut kb, next);
        alive(&kb, "after the receptions")?;
        let (left, right) = kb.motor_duties();
        motors_ran |= left > 0 || right > 0;
    }
    // Let the last frame finish before reading the counters.
    let last = kb.cycle() + waveform::FRAME_CYCLES;
    deepest.run_until(&mut kb, last);

    let p = read_probe(&kb)?;
    let received = u16_at(&p, probe::RECEIVED);
    let sent = u16_at(&p, probe::SENT);
    let mut missing = Vec::new();
    if p[probe::STATE] != probe::STATE_RUNNING {
        missing.push(format!(
            "the firmware is in state {} instead of running",
            p[probe::STATE]
        ));
    }
    // Every fix may have been received: what is left is a lower bound on quorum messages.
    let quorum_received = u32::from(received).saturating_sub(fixes);
    if quorum_received < u32::from(scenario.buffer_capacity) {
        missing.push(format!(
            "at most {quorum_received} quorum messages received, fewer than B_M = {}",
            scenario.buffer_capacity
        ));
    }
    if sent == 0 {
        missing.push("nothing transmitted".into());
    }
    if !motors_ran {
        missing.push("the motors never ran".into());
    }
    if !missing.is_empty() {
        return Err(Error::Simulation(format!(
            "the worst case was not reached: {}",
            missing.join("; ")
        )));
    }
    let min_sp = kb.min_stack_pointer();
    let deepest_function = deepest
        .functions
        .index_of(deepest.pc)
        .map(|i| deepest.functions.name(i).to_owned());
    let mut depth_by_function: Vec<FunctionDepth> = deepest
        .min_sp_by_function
        .iter()
        .enumerate()
        .filter(|(_, &sp)| sp != u16::MAX)
        .map(|(i, &sp)| FunctionDepth {
            function: deepest.functions.name(i).to_owned(),
            bytes: u64::from(RAMEND.saturating_sub(sp)),
        })
        .collect();
    depth_by_function.sort_by(|a, b| {
        b.bytes
            .cmp(&a.bytes)
            .then_with(|| a.function.cmp(&b.function))
    });
    Ok(StackReport {
        frames_received: received,
        frames_sent: sent,
        deepest_pc: deepest.pc,
        deepest_function,
        depth_by_function,
        main_bytes: u64::from(RAMEND.saturating_sub(deepest.main_min_sp)),
        handler_bytes: u64::from(deepest.handler_bytes),
        handler_vector: deepest.handler_vector,
        ..StackReport::from_min_sp(min_sp, *scenario)
    })
}

/// The deepest stack reached while a function's instructions ran.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct FunctionDepth {
    pub function: String,
    /// RAMEND - the lowest SP seen right after one of its instructions.
    pub bytes: u64,
}

/// Where the stack pointer was lowest: the instruction that had just run, and the lowest SP
/// after the instructions of each function; and the stack of the main program and of the
/// interrupt handlers apart.
pub struct StackWatch {
    min_sp: u16,
    pc: u32,
    functions: FunctionMap,
    min_sp_by_function: Vec<u16>,
    /// Lowest SP outside interrupt handlers.
    main_min_sp: u16,
    /// While in a handler: the SP before the hardware pushed the return address, and the
    /// vector.
    in_handler: Option<(u16, u8)>,
    /// Deepest handler frame seen (return address included), and its vector.
    handler_bytes: u16,
    handler_vector: u8,
}

impl StackWatch {
    /// RAMEND - the lowest SP outside interrupt handlers.
    pub fn main_bytes(&self) -> u64 {
        u64::from(RAMEND.saturating_sub(self.main_min_sp))
    }

    /// The largest handler frame, return address included, and its vector.
    pub fn handler(&self) -> (u64, u8) {
        (u64::from(self.handler_bytes), self.handler_vector)
    }

    /// Flash byte address of the instruction after which the SP was lowest.
    pub fn deepest_pc(&self) -> u32 {
        self.pc
    }
}

/// The ATmega328P's 26 vectors of 4 bytes; vector 0 is reset.
const VECTOR_TABLE_END: u32 = 26 * 4;

impl StackWatch {
    /// A watch naming code by `functions`.
    pub fn new(functions: FunctionMap) -> StackWatch {
        StackWatch {
            min_sp: u16::MAX,
            pc: 0,
            min_sp_by_function: vec![u16::MAX; functions.len()],
            functions,
            main_min_sp: u16::MAX,
            in_handler: None,
            handler_bytes: 0,
            handler_vector: 0,
        }
    }

    /// Runs `kb` instruction by instruction up to `cycle`, noting the program counter at each
    /// new low of the stack pointer.
    pub fn run_until(&mut self, kb: &mut Kilobot, cycle: u64) {
        while kb.cycle() < cycle {
            let pc = kb.pc();
            if !kb.step() {
                break;
            }
            let sp = kb.min_stack_pointer();
            if sp < self.min_sp {
                self.min_sp = sp;
                self.pc = pc;
            }
            // The watermark is monotonic; the current SP is what this instruction left. Between
            // the writes of SP's two bytes it is neither the old nor the new value: no depth.
            let now = kb.stack_pointer();
            if !kb.stack_pointer_settled() {
                continue;
            }
            if let Some(i) = self.functions.index_of(pc) {
                let slot = &mut self.min_sp_by_function[i];
                *slot = (*slot).min(now);
            }
            let next = kb.pc();
            match self.in_handler {
                None if (4..VECTOR_TABLE_END).contains(&next) => {
                    // Only the hardware jumps into the vector table: an interrupt was taken.
                    let before = now.wrapping_add(2);
                    self.main_min_sp = self.main_min_sp.min(before);
                    self.in_handler = Some((before, (next / 4) as u8));
                }
                None => self.main_min_sp = self.main_min_sp.min(now),
                Some((entry, vector)) => {
                    let frame = entry.saturating_sub(now);
                    if frame > self.handler_bytes {
                        self.handler_bytes = frame;
                        self.handler_vector = vector;
                    }
                    if now >= entry {
                        self.in_handler = None;
                    }
                }
            }
        }
    }
}
