//! Measuring the firmware's IR receiver in simavr: when each comparator edge is serviced, and
//! what became of each injected frame.

use simavr_kilobot::waveform::frame_pulses;
use simavr_kilobot::{Kilobot, PcHit};

use crate::firmware::probe;
use qs_core::abi::Probe;

/// `lds Rd, k` (two words: 1001 000d dddd 0000, then k).
fn is_lds_from(kb: &Kilobot, at: u32, address: u16) -> bool {
    kb.flash_word(at) & 0xFE0F == 0x9000 && kb.flash_word(at + 2) == address
}

const RETI: u16 = 0x9518;
/// TCNT1's data-space address (low byte).
const TCNT1L: u16 = 0x84;

/// Where the receive interrupt and the tick interrupt start, read Timer1, and return.
#[derive(Clone, Debug)]
pub struct RxAddresses {
    pub comparator_entry: u32,
    pub tcnt1_read: u32,
    pub comparator_returns: Vec<u32>,
    pub tick_entry: u32,
    pub tick_returns: Vec<u32>,
}

fn returns(kb: &Kilobot, start: u32, size: u64) -> Vec<u32> {
    (start..start + size as u32)
        .step_by(2)
        .filter(|&a| kb.flash_word(a) == RETI)
        .collect()
}

impl RxAddresses {
    /// From the ELF's `__vector_23` (ANALOG_COMP) and `__vector_14` (TIMER0_COMPA).
    pub fn locate(kb: &Kilobot) -> RxAddresses {
        let (comp, comp_size) = kb.function("__vector_23").expect("ANALOG_COMP handler");
        let (tick, tick_size) = kb.function("__vector_14").expect("TIMER0_COMPA handler");
        let tcnt1_read = (comp..comp + comp_size as u32)
            .step_by(2)
            .find(|&a| is_lds_from(kb, a, TCNT1L))
            .expect("the comparator interrupt reads TCNT1L");
        RxAddresses {
            comparator_entry: comp,
            tcnt1_read,
            comparator_returns: returns(kb, comp, comp_size),
            tick_entry: tick,
            tick_returns: returns(kb, tick, tick_size),
        }
    }

    /// Traces all of them in `kb`.
    pub fn trace(&self, kb: &mut Kilobot) {
        kb.trace_pc(self.comparator_entry);
        kb.trace_pc(self.tcnt1_read);
        for &a in self.comparator_returns.iter().chain(&self.tick_returns) {
            kb.trace_pc(a);
        }
        kb.trace_pc(self.tick_entry);
    }
}

/// How one comparator edge was serviced (cycles from the edge).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EdgeService {
    /// Rising edge at the comparator.
    pub edge: u64,
    /// To the start of the instruction that reads TCNT1.
    pub to_read: u64,
    /// To the end of the handler's `reti` (4 cycles after it starts).
    pub handled: u64,
}

/// Matches `edges` (in order) with the traced handler runs that followed them: the first
/// TCNT1 read at or after each edge not yet used, and the next return. `None` for an edge
/// that no handler run served.
pub fn serviced(a: &RxAddresses, hits: &[PcHit], edges: &[u64]) -> Vec<Option<EdgeService>> {
    let mut from = 0;
    edges
        .iter()
        .map(|&edge| {
            let read = hits[from..]
                .iter()
                .position(|h| h.address == a.tcnt1_read && h.cycle >= edge)?;
            let read_i = from + read;
            let ret = hits[read_i..]
                .iter()
                .find(|h| a.comparator_returns.contains(&h.address))?;
            from = read_i + 1;
            Some(EdgeService {
                edge,
                to_read: hits[read_i].cycle - edge,
                handled: ret.cycle + 4 - edge,
            })
        })
        .collect()
}

/// The comparator's rising edges of `bytes` sent from `start`.
pub fn edges(bytes: &[u8; 12], start: u64) -> Vec<u64> {
    frame_pulses(bytes).into_iter().map(|r| start + r).collect()
}

/// What became of an injected frame, from the probe's counters.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Fate {
    Received,
    BadCrc,
    Overrun,
    Framing,
    Timeout,
    Collision,
    /// No counter moved.
    Vanished,
}

/// The fate of a frame between two probe readings (the first counter that moved).
pub fn fate(before: &Probe, after: &Probe) -> Fate {
    if after.received > before.received {
        Fate::Received
    } else if after.dropped > before.dropped {
        Fate::BadCrc
    } else if after.overruns > before.overruns {
        Fate::Overrun
    } else if after.framing > before.framing {
        Fate::Framing
    } else if after.timeouts > before.timeouts {
        Fate::Timeout
    } else if after.collisions > before.collisions {
        Fate::Collision
    } else {
        Fate::Vanished
    }
}

/// What of the robot's own transmitter ran during an interval.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OwnTransmission {
    /// A whole frame of its own.
    Frame,
    /// An attempt that carrier sense aborted (its leading pulse only).
    Aborted,
}

/// Whether the robot's transmitter ran during `from..to`. It keeps interrupts off from its
/// first pulse to the end of its last slot, 270 cycles after the last pulse (300 counted
/// here); an attempt aborted by carrier sense leaves only its first pulse, with interrupts
/// off for up to 2,412 cycles after it.
pub fn own_transmission(kb: &Kilobot, from: u64, to: u64) -> Option<OwnTransmission> {
    let rises: Vec<u64> = kb
        .pin_edges('B', 0)
        .iter()
        .filter(|e| e.high)
        .map(|e| e.cycle)
        .collect();
    // Group pulses into attempts (gaps above 10,000 cycles split them).
    let mut i = 0;
    while i < rises.len() {
        let start = rises[i];
        let mut j = i;
        while j + 1 < rises.len() && rises[j + 1] - rises[j] <= 10_000 {
            j += 1;
        }
        let end = (rises[j] + 300).max(start + 2_412);
        if start < to && end > from {
            return Some(if j > i {
                OwnTransmission::Frame
            } else {
                OwnTransmission::Aborted
            });
        }
        i = j + 1;
    }
    None
}

/// Whether the robot's transmitter ran during `from..to` (see [`own_transmission`]).
pub fn overlaps_own_transmission(kb: &Kilobot, from: u64, to: u64) -> bool {
    own_transmission(kb, from, to).is_some()
}

/// Reads the probe (re-exported for the tests using this module).
pub fn counters(kb: &Kilobot) -> Probe {
    probe(kb)
}
