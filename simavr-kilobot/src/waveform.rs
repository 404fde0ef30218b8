//! The Kilobot IR frame on the wire, as kilolib's transmitter runs it at 8 MHz (cycles):
//! pulses 9 cycles high; leading start pulse at 0 and its stop pulse at 2420; byte n starts at
//! 2706 + 2712 n; within a byte, slot s (start, 8 data bits LSB first, stop) at 270 s; a
//! pulse is a 1. The last falling edge is at 34,977.

use crate::PinEdge;

pub const PULSE_CYCLES: u64 = 9;
pub const SLOT_CYCLES: u64 = 270;
pub const LEADING_STOP: u64 = 2420;
pub const FIRST_BYTE: u64 = 2706;
pub const BYTE_PERIOD: u64 = 2712;
/// First rising edge to last falling edge.
pub const FRAME_CYCLES: u64 = FIRST_BYTE + 11 * BYTE_PERIOD + 9 * SLOT_CYCLES + PULSE_CYCLES;

/// Rising-edge offsets of a whole frame.
pub fn frame_pulses(bytes: &[u8; 12]) -> Vec<u64> {
    let mut rises = vec![0, LEADING_STOP];
    for (n, &b) in bytes.iter().enumerate() {
        let start = FIRST_BYTE + BYTE_PERIOD * n as u64;
        let value = 0x201u16 | (u16::from(b) << 1);
        for s in 0..10 {
            if value & (1 << s) != 0 {
                rises.push(start + SLOT_CYCLES * s);
            }
        }
    }
    rises
}

/// A frame read back from recorded edges.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DecodedFrame {
    /// Cycle of the first rising edge.
    pub start: u64,
    pub bytes: [u8; 12],
}

/// Why recorded edges are not a frame with exactly the documented timing.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DecodeError {
    /// A pulse that is not 9 cycles long (its rising edge's cycle and its length).
    PulseWidth { at: u64, cycles: u64 },
    /// A pulse off every slot (cycle offset from the frame start).
    OffSlot { offset: u64 },
    /// A start or stop slot without its pulse.
    MissingFraming { byte: usize },
    /// The recording ends inside a frame.
    Truncated,
}

/// Reads frames from one pin's edges, strictly: every pulse 9 cycles, every rising edge
/// exactly on a slot of the documented timing. Frames are split at gaps of more than 10,000
/// cycles.
pub fn decode(edges: &[PinEdge]) -> Result<Vec<DecodedFrame>, DecodeError> {
    let mut pulses = Vec::new();
    let mut rise: Option<u64> = None;
    for e in edges {
        match (e.high, rise) {
            (true, None) => rise = Some(e.cycle),
            (false, Some(r)) => {
                if e.cycle - r != PULSE_CYCLES {
                    return Err(DecodeError::PulseWidth {
                        at: r,
                        cycles: e.cycle - r,
                    });
                }
                pulses.push(r);
                rise = None;
            }
            _ => {}
        }
    }
    if rise.is_some() {
        return Err(DecodeError::Truncated);
    }
    let mut frames = Vec::new();
    let mut i = 0;
    while i < pulses.len() {
        let start = pulses[i];
        let mut j = i;
        while j + 1 < pulses.len() && pulses[j + 1] - pulses[j] <= 10_000 {
            j += 1;
        }
        frames.push(decode_one(start, &pulses[i..=j])?);
        i = j + 1;
    }
    Ok(frames)
}

fn decode_one(start: u64, rises: &[u64]) -> Result<DecodedFrame, DecodeError> {
    let mut slots = [[false; 10]; 12];
    let mut leading = [false; 2];
    for &r in rises {
        let offset = r - start;
        if offset == 0 || offset == LEADING_STOP {
            leading[(offset != 0) as usize] = true;
            continue;
        }
        if offset < FIRST_BYTE {
            return Err(DecodeError::OffSlot { offset });
        }
        let rel = offset - FIRST_BYTE;
        let n = (rel / BYTE_PERIOD) as usize;
        let within = rel % BYTE_PERIOD;
        if n >= 12 || !within.is_multiple_of(SLOT_CYCLES) || within / SLOT_CYCLES >= 10 {
            return Err(DecodeError::OffSlot { offset });
        }
        slots[n][(within / SLOT_CYCLES) as usize] = true;
    }
    if !leading[1] {
        return Err(DecodeError::Truncated);
    }
    let mut bytes = [0u8; 12];
    for (n, s) in slots.iter().enumerate() {
        if !s[0] || !s[9] {
            return Err(DecodeError::MissingFraming { byte: n });
        }
        for bit in 0..8 {
            if s[bit + 1] {
                bytes[n] |= 1 << bit;
            }
        }
    }
    Ok(DecodedFrame { start, bytes })
}

/// A frame with its CRC (kilolib's CRC-16 over data and type, little-endian).
pub fn frame(data: [u8; 9], msg_type: u8) -> [u8; 12] {
    let mut bytes = [0u8; 12];
    bytes[..9].copy_from_slice(&data);
    bytes[9] = msg_type;
    let crc = qs_core::crc::crc16(&bytes[..10]);
    bytes[10] = crc as u8;
    bytes[11] = (crc >> 8) as u8;
    bytes
}

/// A system message from the overhead controller (data all zero unless given).
pub fn ohc(msg_type: u8, data: [u8; 9]) -> [u8; 12] {
    frame(data, msg_type)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn edges(rises: &[u64], width: u64) -> Vec<PinEdge> {
        rises
            .iter()
            .flat_map(|&r| {
                [
                    PinEdge {
                        cycle: r,
                        port: 'B',
                        pin: 0,
                        high: true,
                    },
                    PinEdge {
                        cycle: r + width,
                        port: 'B',
                        pin: 0,
                        high: false,
                    },
                ]
            })
            .collect()
    }

    #[test]
    fn kilolib_crc_examples() {
        let f = frame([1, 2, 3, 4, 5, 6, 7, 8, 9], 0x00);
        assert_eq!((f[10], f[11]), (0x18, 0xA7));
        assert_eq!(&frame([0; 9], 0x80)[10..], &[0x8F, 0x18]);
    }

    #[test]
    fn encode_then_decode_round_trips() {
        let bytes = frame([0xA5, 0, 0xFF, 1, 2, 3, 4, 5, 0x80], 0x02);
        let rises = frame_pulses(&bytes);
        assert_eq!(rises[0], 0);
        assert_eq!(*rises.last().unwrap() + PULSE_CYCLES, FRAME_CYCLES);
        let mut e = edges(&rises, PULSE_CYCLES);
        let second: Vec<u64> = rises.iter().map(|r| r + 1_000_000).collect();
        e.extend(edges(&second, PULSE_CYCLES));
        let frames = decode(&e).unwrap();
        assert_eq!(frames.len(), 2);
        assert_eq!(frames[0].bytes, bytes);
        assert_eq!(frames[1].start, 1_000_000);
    }

    #[test]
    fn decode_rejects_wrong_timing() {
        let bytes = frame([7; 9], 0x02);
        let mut rises = frame_pulses(&bytes);
        assert!(matches!(
            decode(&edges(&rises, 8)),
            Err(DecodeError::PulseWidth { .. })
        ));
        rises[5] += 1;
        assert!(matches!(
            decode(&edges(&rises, PULSE_CYCLES)),
            Err(DecodeError::OffSlot { .. })
        ));
    }
}
