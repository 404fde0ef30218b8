//! The main loop's cycles per received quorum frame, measured in simavr.
//!
//! Why: the receive interrupt hands a frame to the main loop, which must have dealt with it
//! before the next one can come (a frame lasts 34,977 cycles); the target is 10 % of that.
//! What is timed: each run of the firmware's `Runtime::on_frame` (found by name in the ELF)
//! for a quorum frame, from its first instruction to its `ret`: the CRC check, the distance
//! estimate (probe-frames builds only) and the behaviour's reception (buffer placement, protocol and estimate update).
//! Interrupts that land inside (the tick, the next frame's edges) are included; frames are
//! spaced so that at most the tick can.

use std::path::Path;

use qs_core::frame::QuorumMessage;
use serde::Serialize;
use simavr_kilobot::waveform::{self, ohc};
use simavr_kilobot::{EepromImage, Kilobot};

use crate::error::Error;

/// What the measurement found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct ReceptionCycles {
    /// Quorum frames injected and timed.
    pub frames: u32,
    /// The longest `on_frame` run.
    pub worst: u64,
    /// The mean, rounded down.
    pub mean: u64,
}

/// The target: 10 % of a frame's airtime.
pub const TARGET_CYCLES: u64 = 3_500;

/// `RET`.
const RET: u16 = 0x9508;
/// The OHC's RUN message type.
const RUN: u8 = 0x88;
/// `FW_PROBE`'s state byte and its "running" value.
const PROBE_STATE: usize = 1;
const STATE_RUNNING: u8 = 4;

/// Runs `elf` (robot `uid`), starts it and times `frames` quorum frames with commitment bits
/// from `seed` (xorshift64).
pub fn measure_cycles_per_reception(
    elf: &Path,
    uid: u16,
    frames: u32,
    seed: u64,
) -> Result<ReceptionCycles, Error> {
    let sim = |e: simavr_kilobot::Error| Error::Simulation(e.to_string());
    let mut kb = Kilobot::load(elf, &EepromImage::calibrated(uid)).map_err(sim)?;
    let (entry, size) = kb
        .function_containing("Runtime8on_frame")
        .ok_or_else(|| Error::Simulation("no Runtime::on_frame in the ELF".into()))?;
    let returns: Vec<u32> = (entry..entry + size as u32)
        .step_by(2)
        .filter(|&a| kb.flash_word(a) == RET)
        .collect();
    if returns.is_empty() {
        return Err(Error::Simulation("Runtime::on_frame has no ret".into()));
    }
    kb.run_ms(200);
    let end = kb.inject_frame_now(&ohc(RUN, [0; 9]));
    kb.run_until(end + 300_000);
    let state = kb.read_symbol("FW_PROBE").map_err(sim)?[PROBE_STATE];
    if state != STATE_RUNNING {
        return Err(Error::Simulation(format!(
            "the firmware is in state {state} after RUN"
        )));
    }
    kb.trace_pc(entry);
    for &r in &returns {
        kb.trace_pc(r);
    }
    let mut x = seed | 1;
    let mut worst = 0u64;
    let mut total = 0u64;
    let mut timed = 0u32;
    for _ in 0..frames {
        let frame = next_quorum_frame(&mut x);
        kb.clear_pc_hits();
        let end = kb.inject_frame_now(&frame);
        // Room for the main loop to take it, and for a broadcast of its own before that.
        kb.run_until(end + 2 * waveform::FRAME_CYCLES);
        let hits = kb.pc_hits();
        let Some(start) = hits.iter().find(|h| h.address == entry) else {
            continue; // lost to the robot's own transmission: the next one will do
        };
        let Some(ret) = hits
            .iter()
            .find(|h| h.cycle > start.cycle && returns.contains(&h.address))
        else {
            return Err(Error::Simulation("Runtime::on_frame did not return".into()));
        };
        let cycles = ret.cycle - start.cycle;
        worst = worst.max(cycles);
        total += cycles;
        timed += 1;
    }
    if timed * 10 < frames * 9 {
        return Err(Error::Simulation(format!(
            "only {timed} of {frames} frames reached the main loop"
        )));
    }
    Ok(ReceptionCycles {
        frames: timed,
        worst,
        mean: total / u64::from(timed.max(1)),
    })
}

/// The next of a xorshift64 stream of quorum frames (`x` nonzero): committed or not at random,
/// as the timing tools inject them.
pub fn next_quorum_frame(x: &mut u64) -> [u8; 12] {
    *x ^= *x << 13;
    *x ^= *x >> 7;
    *x ^= *x << 17;
    *QuorumMessage {
        committed: *x & 1 == 1,
    }
    .encode()
    .bytes()
}
