//! The state digest: a CRC-16 over an explicit byte encoding of a robot's whole state, so the
//! firmware (AVR, nightly) and the host (x86-64, stable) fold exactly the same bytes.
//!
//! A derived `Hash` would not do: the bytes it feeds a hasher (discriminant widths, length
//! prefixes, `usize` writes) are not promised across compiler versions, and the two sides are
//! built by different compilers. This encoding is ours and fixed:
//! - `bool` is one byte, 0 or 1; `u8` one byte; `u16`, `u32`, `u64` little-endian;
//! - `Option<V>`: 0 for `None`, or 1 followed by `V`; `()` writes nothing;
//! - an enum: its variant index as one byte (declaration order, from 0), then its fields;
//! - a struct: its fields in declaration order, each as above (each type's
//!   [`StateDigest`] impl, next to its definition, says where it differs, e.g. a buffer writes
//!   its length byte, then its entries);
//! - the CRC is CRC-16/MCRF4XX ([`crate::crc`]) from [`CRC_INIT`] over those bytes.
//!
//! The impls destructure every struct completely, so a field added later does not compile
//! until it is placed in the encoding.

use crate::crc::{crc16_update, CRC_INIT};

/// The running CRC of an encoded state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Digest {
    crc: u16,
}

impl Default for Digest {
    fn default() -> Self {
        Digest::new()
    }
}

impl Digest {
    /// No bytes yet.
    pub const fn new() -> Digest {
        Digest { crc: CRC_INIT }
    }

    /// Folds in raw bytes. Out of line: every field comes through here, and inlined CRC
    /// loops would not fit the ATmega328P's flash.
    #[inline(never)]
    pub fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.crc = crc16_update(self.crc, b);
        }
    }

    /// Folds in one value by its encoding.
    pub fn put<V: StateDigest + ?Sized>(&mut self, value: &V) -> &mut Digest {
        value.digest(self);
        self
    }

    /// An enum's variant index.
    pub fn variant(&mut self, index: u8) -> &mut Digest {
        self.bytes(&[index]);
        self
    }

    /// The CRC so far.
    pub const fn finish(&self) -> u16 {
        self.crc
    }
}

/// A value with a fixed byte encoding for the state digest (see the module documentation).
pub trait StateDigest {
    /// Feeds this value's encoding to `d`.
    fn digest(&self, d: &mut Digest);
}

/// The CRC-16 of `value`'s encoding.
pub fn state_digest<V: StateDigest + ?Sized>(value: &V) -> u16 {
    let mut d = Digest::new();
    value.digest(&mut d);
    d.finish()
}

impl StateDigest for () {
    fn digest(&self, _: &mut Digest) {}
}

impl StateDigest for bool {
    fn digest(&self, d: &mut Digest) {
        d.bytes(&[*self as u8]);
    }
}

impl StateDigest for u8 {
    fn digest(&self, d: &mut Digest) {
        d.bytes(&[*self]);
    }
}

impl StateDigest for u16 {
    fn digest(&self, d: &mut Digest) {
        d.bytes(&self.to_le_bytes());
    }
}

impl StateDigest for u32 {
    fn digest(&self, d: &mut Digest) {
        d.bytes(&self.to_le_bytes());
    }
}

impl StateDigest for u64 {
    fn digest(&self, d: &mut Digest) {
        d.bytes(&self.to_le_bytes());
    }
}

impl<V: StateDigest> StateDigest for Option<V> {
    fn digest(&self, d: &mut Digest) {
        match self {
            None => {
                d.variant(0);
            }
            Some(v) => {
                d.variant(1).put(v);
            }
        }
    }
}

impl<A: StateDigest, B: StateDigest> StateDigest for (A, B) {
    fn digest(&self, d: &mut Digest) {
        d.put(&self.0).put(&self.1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::crc::crc16;

    #[test]
    fn the_encoding_is_the_documented_bytes() {
        let mut d = Digest::new();
        d.put(&true)
            .put(&0x12u8)
            .put(&0x3456u16)
            .put(&0x789a_bcdeu32)
            .put(&0x0102_0304_0506_0708u64);
        d.put(&None::<u16>)
            .put(&Some(0xabcdu16))
            .put(&())
            .put(&(7u8, false));
        let expected = [
            1, 0x12, 0x56, 0x34, 0xde, 0xbc, 0x9a, 0x78, 8, 7, 6, 5, 4, 3, 2, 1, 0, 1, 0xcd, 0xab,
            7, 0,
        ];
        assert_eq!(d.finish(), crc16(&expected));
    }
}
