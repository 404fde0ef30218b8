//! Exact products for code that runs on the robot: 32 x 32 -> 64-bit products from four
//! 16 x 16 -> 32-bit ones, and those from byte products.
//!
//! Why: a `u64` product compiles to `__muldi3` (64 x 64 bits) on the ATmega328P, about 600
//! cycles and 270 bytes of flash, while the 16-bit partial products are byte products (the
//! hardware's `mul`; [`parts::mul_u16`] takes about 60 cycles with its call). Every result
//! equals the `u64` product's bits (tests below check the partial products against `u64`
//! arithmetic), so AVR and host still agree. Off the AVR each function is the plain product:
//! LLVM does not fold the partial products back into one multiply, and the simulator calls
//! these for every timeout and random word it draws.

/// `a * b`, exact: [`parts::mul_u32`] on the robot.
#[cfg_attr(target_arch = "avr", inline(always))]
#[cfg_attr(not(target_arch = "avr"), inline)]
pub const fn mul_u32(a: u32, b: u32) -> u64 {
    #[cfg(target_arch = "avr")]
    {
        parts::mul_u32(a, b)
    }
    #[cfg(not(target_arch = "avr"))]
    {
        a as u64 * b as u64
    }
}

/// `a * b`, exact: [`parts::mul_u16`] on the robot.
#[cfg_attr(target_arch = "avr", inline(always))]
#[cfg_attr(not(target_arch = "avr"), inline)]
pub const fn mul_u16(a: u16, b: u16) -> u32 {
    #[cfg(target_arch = "avr")]
    {
        parts::mul_u16(a, b)
    }
    #[cfg(not(target_arch = "avr"))]
    {
        a as u32 * b as u32
    }
}

/// `a * b` for a factor known to fit a byte: [`parts::mul_u8_u16`] on the robot.
#[inline]
pub const fn mul_u8_u16(a: u8, b: u16) -> u32 {
    #[cfg(target_arch = "avr")]
    {
        parts::mul_u8_u16(a, b)
    }
    #[cfg(not(target_arch = "avr"))]
    {
        a as u32 * b as u32
    }
}

/// `(a * b) >> 32`: a draw `a` (uniform u32) scaled into `0..b` by multiply-shift.
#[inline]
pub const fn mul_hi_u32(a: u32, b: u32) -> u32 {
    (mul_u32(a, b) >> 32) as u32
}

/// `a.wrapping_mul(b)` on `u64`: the low 64 bits of the product ([`parts::wrapping_mul_u64`]
/// on the robot).
#[inline]
pub const fn wrapping_mul_u64(a: u64, b: u64) -> u64 {
    #[cfg(target_arch = "avr")]
    {
        parts::wrapping_mul_u64(a, b)
    }
    #[cfg(not(target_arch = "avr"))]
    {
        a.wrapping_mul(b)
    }
}

/// The products as the robot computes them, from partial products. Compiled everywhere, so
/// that the host's tests check them against `u64` arithmetic.
#[cfg_attr(not(any(target_arch = "avr", test)), allow(dead_code))]
pub mod parts {
    /// `a * b`, exact. One copy on the robot (not inlined): each inlined copy costs about 100
    /// bytes of flash.
    #[cfg_attr(target_arch = "avr", inline(never))]
    #[cfg_attr(not(target_arch = "avr"), inline)]
    pub const fn mul_u32(a: u32, b: u32) -> u64 {
        let (a0, a1) = ((a & 0xFFFF) as u16, (a >> 16) as u16);
        let (b0, b1) = ((b & 0xFFFF) as u16, (b >> 16) as u16);
        // Each partial product is below 2^32; the two middle ones sum below 2^33. A zero high
        // half skips its products (a timeout's mean is below 2^16 in most builds: half the work).
        let lo = mul_u16(a0, b0);
        let mid = if b1 == 0 { 0 } else { mul_u16(a0, b1) as u64 }
            + if a1 == 0 { 0 } else { mul_u16(a1, b0) as u64 };
        let hi = if a1 == 0 || b1 == 0 {
            0
        } else {
            mul_u16(a1, b1)
        };
        ((hi as u64) << 32) + (mid << 16) + lo as u64
    }

    /// `a * b` from four byte products: the AVR's `mul` instruction, where a `u32` product of
    /// the same values would call `__mulsi3` (32 x 32 bits). One copy on the robot, for flash.
    #[cfg_attr(target_arch = "avr", inline(never))]
    #[cfg_attr(not(target_arch = "avr"), inline)]
    pub const fn mul_u16(a: u16, b: u16) -> u32 {
        let (a0, a1) = (a & 0xFF, a >> 8);
        let (b0, b1) = (b & 0xFF, b >> 8);
        let mid = (a0 * b1) as u32 + (a1 * b0) as u32;
        (((a1 * b1) as u32) << 16) + (mid << 8) + (a0 * b0) as u32
    }

    /// `a * b` from two byte products, for a factor known to fit a byte (half of [`mul_u16`]'s
    /// products and its 32-bit sums).
    #[inline]
    pub const fn mul_u8_u16(a: u8, b: u16) -> u32 {
        let (b0, b1) = ((b & 0xFF) as u8, (b >> 8) as u8);
        (((a as u16 * b1 as u16) as u32) << 8) + (a as u16 * b0 as u16) as u32
    }

    /// `a.wrapping_mul(b)` on `u64`: the low 64 bits of the product.
    #[inline]
    pub const fn wrapping_mul_u64(a: u64, b: u64) -> u64 {
        let (a0, a1) = (a as u32, (a >> 32) as u32);
        let (b0, b1) = (b as u32, (b >> 32) as u32);
        let cross = a0.wrapping_mul(b1).wrapping_add(a1.wrapping_mul(b0));
        mul_u32(a0, b0).wrapping_add((cross as u64) << 32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Corner values and a spread of others, against the `u64` product.
    #[test]
    fn equals_u64_arithmetic() {
        let mut values = [
            0u32,
            1,
            2,
            3,
            0xFFFF,
            0x1_0000,
            0x1_0001,
            0x7FFF_FFFF,
            0x8000_0000,
            u32::MAX,
        ]
        .to_vec();
        let mut x: u32 = 0x1234_5678;
        for _ in 0..2000 {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            values.push(x);
            values.push(x >> (x % 32));
        }
        for &a in &values {
            for &b in values.iter().step_by(7) {
                assert_eq!(parts::mul_u32(a, b), a as u64 * b as u64, "{a} * {b}");
                assert_eq!(mul_u32(a, b), a as u64 * b as u64, "{a} * {b}");
                let (ha, hb) = (a as u16, (b >> 7) as u16);
                assert_eq!(parts::mul_u16(ha, hb), ha as u32 * hb as u32, "{ha} * {hb}");
                assert_eq!(mul_u16(ha, hb), ha as u32 * hb as u32, "{ha} * {hb}");
                let byte = (a >> 11) as u8;
                assert_eq!(
                    parts::mul_u8_u16(byte, hb),
                    byte as u32 * hb as u32,
                    "{byte} * {hb}"
                );
                assert_eq!(
                    mul_u8_u16(byte, hb),
                    byte as u32 * hb as u32,
                    "{byte} * {hb}"
                );
                assert_eq!(mul_hi_u32(a, b), ((a as u64 * b as u64) >> 32) as u32);
                let (wa, wb) = (((a as u64) << 32) | b as u64, ((b as u64) << 29) ^ a as u64);
                assert_eq!(
                    parts::wrapping_mul_u64(wa, wb),
                    wa.wrapping_mul(wb),
                    "{wa} * {wb}"
                );
                assert_eq!(wrapping_mul_u64(wa, wb), wa.wrapping_mul(wb), "{wa} * {wb}");
            }
        }
    }
}
