//! Message timeouts: their unit, their width, and the fixed-point exponential draw.
//!
//! A timeout is stored in `B_t` bits and counts in *timeout units* of `2^shift` kilo-ticks
//! (kilolib counts 31 ticks a second). With `shift = 0` a unit is one tick; `B_t = 15` then
//! spans 32,767 ticks (17.6 min). A coarser unit lets a small `B_t` cover a long `T_m`: with
//! `shift = 5` (1.03 s) `B_t = 7` spans 131 s. Values beyond the largest representable one
//! saturate, as the paper prescribes.
//!
//! The draw is `round(T_m * -ln U)` in timeout units, computed with integer and `fixed`
//! arithmetic only (no floats, no division), so AVR and host give the same bits for the same
//! random words.

use crate::digest::{Digest, StateDigest};
use fixed::types::{U16F16, U24F8};
use rand_core::Rng;

use crate::wide::{mul_u16, mul_u32, mul_u8_u16};

/// Kilo-ticks per second, as kilolib's `TICKS_PER_SEC` and the authors' simulations count.
pub const TICKS_PER_SECOND: u32 = 31;

/// Largest supported timeout width in bits (one bit of a `u16` holds the commitment).
pub const MAX_TIMEOUT_BITS: u8 = 15;

/// How timeouts are counted: `bits` = B_t, one unit = `2^shift` kilo-ticks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TimeBase {
    /// B_t, the width of a stored timeout (1..=15).
    pub bits: u8,
    /// log2 of the kilo-ticks in one timeout unit (0..=15).
    pub shift: u8,
}

impl TimeBase {
    /// Largest storable timeout, in units.
    pub const fn max_units(self) -> u16 {
        ((1u32 << self.bits) - 1) as u16
    }

    /// The unit clock for a kilo-tick count. It wraps at 2^(32 - shift), not at 2^32: compare
    /// two readings with [`TimeBase::units_between`].
    pub const fn units(self, ticks: u32) -> u32 {
        ticks >> self.shift
    }

    /// Whole units elapsed from kilo-tick `from` to kilo-tick `to`, counting a `to` behind
    /// `from` as a wrap of the u32 tick counter. The unit clock wraps at 2^(32 - shift), so the
    /// difference is taken modulo that: across the wrap the step stays small, not the
    /// near-2^32 jump a plain wrapping subtraction of unit readings gives for `shift > 0`.
    pub const fn units_between(self, from: u32, to: u32) -> u32 {
        // A valid base has shift <= 15; clamp so that no input can overflow the shift.
        let shift = if self.shift > 31 { 31 } else { self.shift };
        #[cfg(target_arch = "avr")]
        {
            shift_loop(from, to, shift)
        }
        // The host has a barrel shifter: the same three shifts, one instruction each (the
        // simulator's bank runs this at every reception, in each of its six sensors).
        #[cfg(not(target_arch = "avr"))]
        {
            (to >> shift).wrapping_sub(from >> shift) & (u32::MAX >> shift)
        }
    }

    /// Whether the fields are in range.
    pub const fn is_valid(self) -> bool {
        self.bits >= 1 && self.bits <= MAX_TIMEOUT_BITS && self.shift <= 15
    }
}

/// [`TimeBase::units_between`] on the robot: the three shifts by `shift` in one loop, as the
/// AVR has no barrel shifter and each variable shift would be a loop of its own.
#[cfg(any(target_arch = "avr", test))]
const fn shift_loop(from: u32, to: u32, shift: u8) -> u32 {
    let (mut to_units, mut from_units, mut mask) = (to, from, u32::MAX);
    let mut i = 0;
    while i < shift {
        to_units >>= 1;
        from_units >>= 1;
        mask >>= 1;
        i += 1;
    }
    to_units.wrapping_sub(from_units) & mask
}

/// The mean T_m of the exponential timeout, in timeout units with 8 fractional bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TimeoutMean(pub U24F8);

impl TimeoutMean {
    /// Zero: every timeout is 0, which makes AN_t behave as AN.
    pub const ZERO: TimeoutMean = TimeoutMean(U24F8::ZERO);

    /// T_m given in whole seconds, converted at 31 ticks per second into units of `base`.
    /// `None` when it does not fit (more than 2^24 units).
    pub const fn from_seconds(seconds: u16, base: TimeBase) -> Option<TimeoutMean> {
        // ticks * 256 / 2^shift, exact in u64 (no division: a shift).
        let bits = ((seconds as u64) * (TICKS_PER_SECOND as u64) * 256) >> base.shift;
        if bits > u32::MAX as u64 {
            None
        } else {
            Some(TimeoutMean(U24F8::from_bits(bits as u32)))
        }
    }

    /// Whether this mean is zero.
    pub const fn is_zero(self) -> bool {
        self.0.to_bits() == 0
    }
}

/// ln 2 in Q16.16, as `fixed` rounds it (0xB172, below 2^16).
const LN_2_Q16: u32 = U16F16::LN_2.to_bits();
const _: () = assert!(LN_2_Q16 < 1 << 16);

/// -ln(U) for U = (m + 1/2) / 2^24, where m is the top 24 bits of a random word.
///
/// log2 by repeated squaring of the mantissa (16 fractional bits), then times ln 2.
/// Range: [~2^-25, 16.64]; error below 2^-14. On the robot this is
/// [`neg_ln_uniform_bytewise`]; elsewhere the same squarings done once per mantissa at compile
/// time, and looked up (the simulator draws one for every AN_t family of every reception, and
/// the byte version branches on the data at each of its 16 steps). Both give the same bits for
/// every input (a test compares all 2^24 of them with the reference formulation).
#[cfg(target_arch = "avr")]
pub fn neg_ln_uniform(word: u32) -> U16F16 {
    neg_ln_uniform_bytewise(word)
}

/// [`neg_ln_uniform`] off the AVR: the 16 fraction bits of log2 of the mantissa looked up in
/// a table (`LOG2_FRACTION`) instead of squared out one bit at a time. They depend on the
/// mantissa only, and the 16 squarings are a chain of dependent multiplies (about 80 cycles);
/// the simulator draws one for every AN_t family of every reception.
#[cfg(not(target_arch = "avr"))]
#[inline]
pub fn neg_ln_uniform(word: u32) -> U16F16 {
    let x: u32 = ((word >> 8) << 1) | 1;
    // log2(x) = n + log2(y), y = x / 2^n in [1, 2), in Q1.15: 2^15 <= y < 2^16.
    let n = 31 - x.leading_zeros(); // 0..=24
    let y = (x << (24 - n)) >> 9;
    let frac = u32::from(LOG2_FRACTION[(y & 0x7FFF) as usize]);
    // -log2(U) = 25 - log2(x), in Q16.16 (below 2^21); times ln 2, truncated as `fixed`
    // multiplies (below 2^21 again: no saturation).
    let neg_log2_u = (25u32 << 16) - ((n << 16) | frac);
    U16F16::from_bits(((u64::from(neg_log2_u) * u64::from(LN_2_Q16)) >> 16) as u32)
}

/// The 16 fraction bits of log2(y / 2^15) for each mantissa y = 2^15 + i in Q1.15, by repeated
/// squaring: one `u32` square a bit, its top bit both the bit and the shift that renormalises
/// the mantissa. Built at compile time (64 KB, host builds only).
#[cfg(not(target_arch = "avr"))]
static LOG2_FRACTION: [u16; 1 << 15] = {
    let mut table = [0u16; 1 << 15];
    let mut i = 0;
    while i < 1 << 15 {
        table[i] = log2_fraction((1 << 15) | i as u32);
        i += 1;
    }
    table
};

/// The 16 fraction bits of log2(y / 2^15), 2^15 <= y < 2^16: y^2 in Q2.30 is below 2^32; at or
/// above 2 (bit 31) it is halved, and that halving is the next bit of the logarithm.
#[cfg(not(target_arch = "avr"))]
const fn log2_fraction(mut y: u32) -> u16 {
    let mut frac = 0u32;
    let mut bit = 0;
    while bit < 16 {
        let square = y * y;
        let top = square >> 31;
        y = square >> (15 + top);
        frac = (frac << 1) | top;
        bit += 1;
    }
    frac as u16
}

/// [`neg_ln_uniform`] as the robot computes it. The mantissa stays in [2^15, 2^16), so each
/// squaring is three byte products (the ATmega328P's `mul`, `square_parts`) and the product
/// by ln 2 is 16-bit partial products: about 1,400 cycles on the robot instead of 4,950 with
/// 32- and 64-bit multiplies.
#[cfg_attr(target_arch = "avr", inline(always))]
pub fn neg_ln_uniform_bytewise(word: u32) -> U16F16 {
    // U in (0, 1): numerator x = 2m + 1 over 2^25, so U is never 0 or 1.
    let x: u32 = ((word >> 8) << 1) | 1;
    // log2(x) = n + log2(y), y = x / 2^n in [1, 2): x shifted up until its top bit is bit 24
    // (a loop of constant shifts: AVR has no barrel shifter, and this is short for most x).
    let mut n: u8 = 24;
    let mut normalised = x;
    while normalised < 1 << 24 {
        normalised <<= 1;
        n -= 1;
    }
    // y in Q1.15 (top bit 15): x >> (n - 15), or x << (15 - n) when n < 15; no bit is lost
    // either way.
    let mut y = (normalised >> 9) as u16;
    let mut frac: u16 = 0;
    // The fraction's next bit, set in place: shifting the fraction and moving the bit in from
    // the comparison cost ~10 cycles a pass on the robot.
    let mut bit: u16 = 1 << 15;
    let mut i: u8 = 0;
    while i < 16 {
        // y^2 in Q2.30, in [2^30, 2^32): at or above 2 (bit 31 set) it is halved, and that
        // halving is the next bit of the logarithm. Either way the new y is y^2's 16 bits
        // from bit 16 or from bit 15.
        let (h_squared, low) = square_parts(y);
        let high = h_squared + (low >> 8) as u16;
        if high >= 1 << 15 {
            y = high;
            frac |= bit;
        } else {
            // (2^8 h^2 + low) >> 7, below 2^16 here; the shift by 7 in `u32`, which the AVR
            // does as one left shift and byte moves (in `u16` it is a dozen instructions).
            y = (h_squared << 1) + (low >> 7) as u16;
        }
        bit >>= 1;
        i += 1;
    }
    // -log2(U) = 25 - log2(x), in Q16.16 (below 2^21).
    let neg_log2_u = (25u32 << 16) - (((n as u32) << 16) | frac as u32);
    // Times ln 2, truncated as `fixed` multiplies; below 2^21, so it never saturates. In two
    // 16-bit halves: (lo + hi 2^16) ln2 >> 16 = (lo ln2 >> 16) + hi ln2, exactly; hi is at
    // most 25, a byte.
    let (lo, hi) = (neg_log2_u as u16, (neg_log2_u >> 16) as u8);
    let ln_2 = LN_2_Q16 as u16;
    U16F16::from_bits((mul_u16(lo, ln_2) >> 16) + mul_u8_u16(hi, ln_2))
}

/// `y * y >> 8` as `(h^2, low)` with the sum `2^8 h^2 + low`, where y = 256 h + l:
/// y^2 >> 8 = 2^8 h^2 + 2hl + (l^2 >> 8), and `low` = 2hl + (l^2 >> 8) is below 2^17. Three
/// byte products (the AVR's `mul`); `low` in `u32` so that its shifts by 7 and 8 are byte
/// moves. A test checks every y against the 32-bit square.
#[inline]
fn square_parts(y: u16) -> (u16, u32) {
    let (h, l) = ((y >> 8) as u8, y as u8);
    let l_squared_high = (l as u16 * l as u16) >> 8;
    let low = ((h as u16 * l as u16) as u32) * 2 + l_squared_high as u32;
    (h as u16 * h as u16, low)
}

/// A timeout drawn from Exp(mean), rounded to whole units, saturated at `base.max_units()`.
pub fn sample_timeout<R: Rng + ?Sized>(mean: TimeoutMean, base: TimeBase, rng: &mut R) -> u16 {
    let units = sample_timeout_units(mean, rng);
    let max = base.max_units();
    if units > max {
        max
    } else {
        units
    }
}

/// [`sample_timeout`] saturated at `u16::MAX` instead, above every B_t's maximum: for a caller
/// that saturates at B_t itself (`MessageBuffer::insert` does), without computing the maximum
/// again.
pub fn sample_timeout_units<R: Rng + ?Sized>(mean: TimeoutMean, rng: &mut R) -> u16 {
    if mean.is_zero() {
        return 0;
    }
    let e = neg_ln_uniform(rng.next_u32()).to_bits(); // Q16.16, below 2^21
    let m = mean.0.to_bits(); // Q24.8
    if m < 1 << 16 {
        // A mean below 256 units (the default builds'): with e = e0 + 2^16 e1, the rounded
        // product (e0 m + 2^16 e1 m + 2^23) >> 24 is ((e0 m >> 16) + e1 m + 2^7) >> 8, since
        // the low 16 bits of e0 m cannot carry past bit 16. Two 16-bit products and `u32`
        // sums (e1 m < 2^21) instead of the 64-bit product; the same bits.
        // e1 is at most 16 (e below 2^21): a byte.
        // The sum is below 2^22, so the units are below 2^14: a `u16`.
        let (e0, e1, m) = (e as u16, (e >> 16) as u8, m as u16);
        (((mul_u16(e0, m) >> 16) + mul_u8_u16(e1, m) + (1 << 7)) >> 8) as u16
    } else {
        // The Q40.24 product, rounded to units: below 2^53, exact in u64.
        let units = (mul_u32(e, m) + (1 << 23)) >> 24;
        if units > u16::MAX as u64 {
            u16::MAX
        } else {
            units as u16
        }
    }
}

impl StateDigest for TimeBase {
    fn digest(&self, d: &mut Digest) {
        let TimeBase { bits, shift } = *self;
        d.put(&bits).put(&shift);
    }
}

/// The mean's Q24.8 bits, as a u32.
impl StateDigest for TimeoutMean {
    fn digest(&self, d: &mut Digest) {
        d.put(&self.0.to_bits());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;
    use rand_xorshift::XorShiftRng;
    extern crate std;
    use std::vec::Vec;

    /// The host's shifts give the robot's loop's units for every shift a base can hold (and
    /// the clamped ones beyond), across the wrap of the tick counter.
    #[test]
    fn units_between_equals_the_robots_shift_loop() {
        let mut rng = XorShiftRng::seed_from_u64(17);
        let edges = [
            0,
            1,
            2,
            30,
            31,
            u32::MAX - 1,
            u32::MAX,
            1 << 16,
            (1 << 16) - 1,
        ];
        for shift in 0..=40u8 {
            let base = TimeBase { bits: 10, shift };
            for _ in 0..2000 {
                let (a, b) = (rng.next_u32(), rng.next_u32());
                let near = a.wrapping_add(b % 4096);
                for (from, to) in [(a, b), (b, a), (a, near), (near, a)] {
                    assert_eq!(
                        base.units_between(from, to),
                        shift_loop(from, to, shift.min(31)),
                        "shift {shift}, from {from}, to {to}"
                    );
                }
            }
            for &from in &edges {
                for &to in &edges {
                    assert_eq!(
                        base.units_between(from, to),
                        shift_loop(from, to, shift.min(31))
                    );
                }
            }
        }
    }

    /// The formulation with 32-bit mantissa products and `fixed`'s multiply, as it was before
    /// the 16-bit one: the reference the robot's results are held to.
    /// -ln(U) for U = (m + 1/2) / 2^24, where m is the top 24 bits of a random word.
    ///
    /// log2 by repeated squaring of the mantissa (16 fractional bits), then times ln 2.
    /// Range: [~2^-25, 16.64]; error below 2^-14.
    fn neg_ln_reference(word: u32) -> U16F16 {
        // U in (0, 1): numerator x = 2m + 1 over 2^25, so U is never 0 or 1.
        let x: u32 = ((word >> 8) << 1) | 1;
        // log2(x) = n + log2(y), y = x / 2^n in [1, 2).
        let n = 31 - x.leading_zeros(); // 0..=24
                                        // y in Q1.15 (u32 to keep y*y in range).
        let mut y: u32 = if n >= 15 {
            x >> (n - 15)
        } else {
            x << (15 - n)
        };
        let mut frac: u32 = 0;
        let mut i = 0;
        while i < 16 {
            y = (y * y) >> 15;
            frac <<= 1;
            if y >= 1 << 16 {
                y >>= 1;
                frac |= 1;
            }
            i += 1;
        }
        // -log2(U) = 25 - log2(x), in Q16.16.
        let log2_x = (n << 16) | frac;
        let neg_log2_u = U16F16::from_bits((25u32 << 16) - log2_x);
        neg_log2_u.saturating_mul(U16F16::LN_2)
    }

    /// Every one of the 2^24 inputs (the low 8 bits of the word are ignored) gives the
    /// reference's bits, in the host's formulation and in the robot's.
    #[test]
    fn neg_ln_equals_the_reference_everywhere() {
        for m in 0..1u32 << 24 {
            let word = (m << 8) | (m & 0xFF);
            let reference = neg_ln_reference(word);
            assert_eq!(neg_ln_uniform(word), reference, "word {word:#x}");
            assert_eq!(
                neg_ln_uniform_bytewise(word),
                reference,
                "bytewise, word {word:#x}"
            );
        }
    }

    #[test]
    fn square_parts_equal_the_32_bit_square() {
        for y in 0..=u16::MAX {
            let (h_squared, low) = square_parts(y);
            let square = y as u32 * y as u32;
            assert_eq!(((h_squared as u32) << 8) + low, square >> 8, "y {y}");
            assert!(low < 1 << 17, "y {y}");
        }
    }

    /// sample_timeout's product against u64 arithmetic, over draws and means.
    #[test]
    fn timeout_product_equals_u64_arithmetic() {
        let mut rng = XorShiftRng::seed_from_u64(21);
        for seconds in [1u16, 2, 30, 60, 120, 600, 4_000, 65_535] {
            for (bits, shift) in [(15u8, 0u8), (15, 3), (15, 5), (8, 5), (7, 0), (1, 0)] {
                let base = TimeBase { bits, shift };
                let mean = TimeoutMean::from_seconds(seconds, base).unwrap();
                let extremes = [0u32, 0xFF, 0x100, 0x1FF, 0xFFFF, 1 << 31, u32::MAX];
                for i in 0..20_000 + extremes.len() {
                    let word = extremes.get(i).copied().unwrap_or_else(|| rng.next_u32());
                    let e = neg_ln_reference(word).to_bits() as u64;
                    let units = (e * mean.0.to_bits() as u64 + (1 << 23)) >> 24;
                    let expected = units.min(base.max_units() as u64) as u16;
                    let mut one = Fixed(word);
                    assert_eq!(sample_timeout(mean, base, &mut one), expected);
                }
            }
        }
    }

    /// A generator that returns one given word.
    struct Fixed(u32);

    impl rand_core::TryRng for Fixed {
        type Error = core::convert::Infallible;
        fn try_next_u32(&mut self) -> Result<u32, Self::Error> {
            Ok(self.0)
        }
        fn try_next_u64(&mut self) -> Result<u64, Self::Error> {
            Ok(self.0 as u64)
        }
        fn try_fill_bytes(&mut self, _: &mut [u8]) -> Result<(), Self::Error> {
            Ok(())
        }
    }

    #[test]
    fn neg_ln_is_accurate() {
        for word in (0..=u32::MAX).step_by(9_999_991) {
            let u = (((word >> 8) as f64) * 2.0 + 1.0) / (1u64 << 25) as f64;
            let exact = -u.ln();
            let got = neg_ln_uniform(word).to_num::<f64>();
            assert!(
                (got - exact).abs() < 1.0 / 16384.0,
                "word {word}: {got} vs {exact}"
            );
        }
    }

    #[test]
    fn zero_mean_gives_zero() {
        let mut rng = XorShiftRng::seed_from_u64(1);
        let base = TimeBase { bits: 15, shift: 0 };
        for _ in 0..100 {
            assert_eq!(sample_timeout(TimeoutMean::ZERO, base, &mut rng), 0);
        }
    }

    #[test]
    fn saturates_at_the_bt_maximum() {
        let base = TimeBase { bits: 7, shift: 0 };
        let mean = TimeoutMean::from_seconds(600, base).unwrap();
        let mut rng = XorShiftRng::seed_from_u64(3);
        let draws: Vec<u16> = (0..1000)
            .map(|_| sample_timeout(mean, base, &mut rng))
            .collect();
        assert!(draws.iter().all(|&d| d <= 127));
        // Exp(18600 ticks) exceeds 127 ticks with probability 0.993.
        assert!(draws.iter().filter(|&&d| d == 127).count() > 950);
    }

    /// Chi-square statistic and degrees of freedom of `draws` against the exact law of
    /// round(Exp(mu)) saturated at `max`, over ~40 equal-probability bins.
    fn chi_square(draws: &[u16], mu: f64, max: f64) -> (f64, f64) {
        let n = draws.len() as f64;
        // P(round(X) <= v) = 1 - exp(-(v + 0.5) / mu) below the saturation point.
        let cdf = |v: f64| {
            if v >= max {
                1.0
            } else {
                1.0 - (-(v + 0.5) / mu).exp()
            }
        };
        let mut edges: Vec<f64> = (1..40)
            .map(|i| (-mu * (1.0 - i as f64 / 40.0).ln() - 0.5).floor())
            .filter(|&e| e < max)
            .collect();
        edges.dedup();
        let mut counts = std::vec![0usize; edges.len() + 1];
        for &d in draws {
            let bin = edges
                .iter()
                .position(|&e| (d as f64) <= e)
                .unwrap_or(edges.len());
            counts[bin] += 1;
        }
        let mut chi2 = 0.0;
        let mut prev = 0.0;
        for (i, &c) in counts.iter().enumerate() {
            let hi = if i < edges.len() { cdf(edges[i]) } else { 1.0 };
            let expected = (hi - prev) * n;
            prev = hi;
            chi2 += (c as f64 - expected).powi(2) / expected;
        }
        (chi2, counts.len() as f64 - 1.0)
    }

    /// 99.9 % quantile bound of chi-square for these degrees of freedom.
    fn chi_square_limit(dof: f64) -> f64 {
        dof + 4.3 * (2.0 * dof).sqrt()
    }

    fn draws(mean: TimeoutMean, base: TimeBase, seed: u64) -> Vec<u16> {
        let mut rng = XorShiftRng::seed_from_u64(seed);
        (0..200_000)
            .map(|_| sample_timeout(mean, base, &mut rng))
            .collect()
    }

    /// Goodness of fit against the exact law, and the mean when saturation is negligible.
    fn check_law(seconds: u16, base: TimeBase, seed: u64) {
        let mean = TimeoutMean::from_seconds(seconds, base).unwrap();
        let mu = mean.0.to_num::<f64>();
        let max = base.max_units() as f64;
        let d = draws(mean, base, seed);
        let (chi2, dof) = chi_square(&d, mu, max);
        assert!(chi2 < chi_square_limit(dof), "chi2 {chi2} with {dof} dof");
        if max > 40.0 * mu {
            let m = d.iter().map(|&x| x as f64).sum::<f64>() / d.len() as f64;
            assert!((m - mu).abs() < 0.01 * mu, "mean {m} vs {mu}");
        }
    }

    #[test]
    fn law_t60_ticks() {
        check_law(60, TimeBase { bits: 15, shift: 0 }, 11);
    }

    #[test]
    fn law_t600_saturating() {
        check_law(600, TimeBase { bits: 15, shift: 0 }, 12);
    }

    #[test]
    fn law_coarse_units() {
        check_law(120, TimeBase { bits: 15, shift: 5 }, 13);
        check_law(60, TimeBase { bits: 7, shift: 5 }, 14);
    }

    #[test]
    fn chi_square_rejects_a_wrong_law() {
        // Draws with a mean 3 % off must fail the same test: it has power.
        let base = TimeBase { bits: 15, shift: 0 };
        let mean = TimeoutMean::from_seconds(60, base).unwrap();
        let wrong = TimeoutMean(mean.0 * U24F8::from_num(1.03));
        let d = draws(wrong, base, 5);
        let (chi2, dof) = chi_square(&d, mean.0.to_num::<f64>(), base.max_units() as f64);
        assert!(chi2 > chi_square_limit(dof), "chi2 {chi2} with {dof} dof");
    }
}
