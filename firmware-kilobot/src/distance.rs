//! Distance from the received amplitudes and the EEPROM tables, in integer arithmetic.
//!
//! kilolib's rule (soft float there): each table holds the amplitude at 0, 0.5, ..., 6.5 cm,
//! decreasing. Interpolate the high-gain table while high < 900, the low-gain table while
//! high > 700, blend linearly between, add 33 mm (the body). Each estimate is
//! `(amp - b) * 10 / slope` mm with slope = 2 (t[i] - t[i-1]) per cm and
//! b = t[i] - (t[i] - t[i-1]) i, computed here exactly in i32 and truncated toward zero, as
//! kilolib's casts do (its `int` is 16 bits; i32 keeps extreme tables from
//! wrapping). Results are clamped to 0..=255 (kilolib's u8 would wrap).
// Only the probe-frames build estimates distances (the behaviour ignores them, see
// `Runtime::on_frame`); the default build keeps just the amplitudes' type.
#![cfg_attr(not(feature = "probe-frames"), allow(dead_code))]

use crate::eeprom::{addr, Eeprom};

/// Amplitudes of one received frame (10-bit ADC readings).
#[derive(Clone, Copy, Debug, Default)]
pub struct Amplitudes {
    pub high_gain: u16,
    pub low_gain: u16,
}

/// The calibration tables, amplitudes at 0.5 cm steps: 14 big-endian u16 each, read from
/// EEPROM when a frame comes (about 60 reads) rather than kept in RAM.
pub struct DistanceTables<'a> {
    pub eeprom: &'a Eeprom,
}

/// One table in EEPROM.
struct Table<'a> {
    eeprom: &'a Eeprom,
    base: u16,
}

impl Table<'_> {
    fn at(&self, i: usize) -> u16 {
        self.eeprom.read_u16_be(self.base + 2 * i as u16)
    }
}

const BODY_MM: i32 = 33;
const NO_ESTIMATE: i32 = 255;

/// One table's estimate in mm (before the body offset), or None when the reading is below the
/// table and `beyond` is None.
fn interpolate(table: &Table, amp: u16, beyond: Option<i32>) -> i32 {
    if amp > table.at(0) {
        return 0;
    }
    let mut index: usize = 13;
    let mut found = false;
    let mut i: usize = 1;
    while i < 14 {
        if amp > table.at(i) {
            index = i;
            found = true;
            break;
        }
        i += 1;
    }
    if !found {
        if let Some(d) = beyond {
            return d;
        }
    }
    let t_index = i32::from(table.at(index));
    let step = t_index - i32::from(table.at(index - 1));
    if step == 0 {
        return 5 * index as i32;
    }
    let b = t_index - step * index as i32;
    quotient_u8((i32::from(amp) - b) * 10, 2 * step)
}

/// `clamp_u8(n / d)` (quotient truncated toward zero), `d` != 0, |d| < 2^30.
///
/// A quotient of opposite signs is at most 0 and clamps to 0, so only magnitudes are divided,
/// by [`divide`]: the i32 division it replaces linked 1.4 KB of library code.
fn quotient_u8(n: i32, d: i32) -> i32 {
    if (n < 0) != (d < 0) {
        return 0;
    }
    clamp_u8(divide(n.unsigned_abs(), d.unsigned_abs()) as i32)
}

/// floor(n / d) for 0 < `d` < 2^30 by shift and subtract: 32 steps, one quotient bit each.
fn divide(n: u32, d: u32) -> u32 {
    let mut quotient = n;
    let mut remainder: u32 = 0;
    let mut step: u8 = 0;
    while step < 32 {
        remainder = (remainder << 1) | (quotient >> 31);
        quotient <<= 1;
        if remainder >= d {
            remainder -= d;
            quotient |= 1;
        }
        step += 1;
    }
    quotient
}

// Not `i32::clamp`: it carries a panic path (min > max), and the firmware links none.
#[allow(clippy::manual_clamp)]
fn clamp_u8(v: i32) -> i32 {
    v.clamp(0, 255)
}

impl DistanceTables<'_> {
    /// Distance estimate in mm (kilolib `estimate_distance`), 33..=255.
    pub fn estimate_mm(&self, a: Amplitudes) -> u8 {
        let high = a.high_gain;
        let high_table = Table {
            eeprom: self.eeprom,
            base: addr::IR_HIGH_GAIN,
        };
        let low_table = Table {
            eeprom: self.eeprom,
            base: addr::IR_LOW_GAIN,
        };
        let dist_high = if high < 900 {
            interpolate(&high_table, high, None)
        } else {
            NO_ESTIMATE
        };
        let dist_low = if high > 700 {
            interpolate(&low_table, a.low_gain, Some(90))
        } else {
            NO_ESTIMATE
        };
        let d = if dist_low != NO_ESTIMATE {
            if dist_high != NO_ESTIMATE {
                let h = i32::from(high);
                // Both terms are >= 0 here (distances 0..=255, 700 < h < 900).
                BODY_MM + divide((dist_high * (900 - h) + dist_low * (h - 700)) as u32, 200) as i32
            } else {
                BODY_MM + dist_low
            }
        } else {
            BODY_MM + dist_high
        };
        clamp_u8(d) as u8
    }
}
