//! The robots' random generator: Marsaglia's xorshift128, bit for bit the stream of
//! `rand_xorshift::XorShiftRng` (a test holds it to that), with `const` seeding.
//!
//! Why not `XorShiftRng` itself: its constructors are trait methods, which cannot run at
//! compile time. The firmware builds its whole behaviour in a `static` initialised at compile
//! time, so that 400 bytes of construction temporaries never sit on the ATmega328P's stack.

use core::convert::Infallible;

use crate::digest::{Digest, StateDigest};
use rand_core::{SeedableRng, TryRng};

/// xorshift128 with 32-bit words (16 bytes of state).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct RobotRng {
    x: u32,
    y: u32,
    z: u32,
    w: u32,
}

/// One step of PCG32 (rand_core's seed expansion).
#[inline(never)]
const fn pcg32(state: &mut u64) -> u32 {
    const MUL: u64 = 6_364_136_223_846_793_005;
    const INC: u64 = 11_634_580_027_462_260_723;
    *state = crate::wide::wrapping_mul_u64(*state, MUL).wrapping_add(INC);
    let s = *state;
    let xorshifted = (((s >> 18) ^ s) >> 27) as u32;
    let rot = (s >> 59) as u32;
    xorshifted.rotate_right(rot)
}

impl RobotRng {
    /// The generator for `seed`, as `SeedableRng::seed_from_u64` makes it (usable in `const`).
    ///
    /// A loop over one `pcg32` call rather than four inlined ones: on the ATmega328P each copy
    /// of the 64-bit step costs about 350 bytes of flash.
    pub const fn seed_from_u64(seed: u64) -> RobotRng {
        let mut state = seed;
        let mut words = [0u32; 4];
        let mut i = 0;
        while i < 4 {
            words[i] = pcg32(&mut state);
            i += 1;
        }
        RobotRng::from_words(words)
    }

    /// From four state words; all-zero (a fixed point of xorshift) takes a preset state.
    pub const fn from_words(s: [u32; 4]) -> RobotRng {
        if s[0] == 0 && s[1] == 0 && s[2] == 0 && s[3] == 0 {
            return RobotRng {
                x: 0x0BAD_5EED,
                y: 0x0BAD_5EED,
                z: 0x0BAD_5EED,
                w: 0x0BAD_5EED,
            };
        }
        RobotRng {
            x: s[0],
            y: s[1],
            z: s[2],
            w: s[3],
        }
    }

    /// The next 32 random bits (usable in `const`).
    #[inline]
    pub const fn next_word(&mut self) -> u32 {
        let t = self.x ^ (self.x << 11);
        self.x = self.y;
        self.y = self.z;
        self.z = self.w;
        self.w = self.w ^ (self.w >> 19) ^ (t ^ (t >> 8));
        self.w
    }
}

impl TryRng for RobotRng {
    type Error = Infallible;

    #[inline]
    fn try_next_u32(&mut self) -> Result<u32, Infallible> {
        Ok(self.next_word())
    }

    #[inline]
    fn try_next_u64(&mut self) -> Result<u64, Infallible> {
        let lo = self.next_word() as u64;
        let hi = self.next_word() as u64;
        Ok((hi << 32) | lo)
    }

    fn try_fill_bytes(&mut self, dst: &mut [u8]) -> Result<(), Infallible> {
        for chunk in dst.chunks_mut(4) {
            let w = self.next_word().to_le_bytes();
            let n = chunk.len();
            chunk.copy_from_slice(&w[..n]);
        }
        Ok(())
    }
}

impl SeedableRng for RobotRng {
    type Seed = [u8; 16];

    fn from_seed(seed: [u8; 16]) -> RobotRng {
        let w = |i: usize| u32::from_le_bytes([seed[i], seed[i + 1], seed[i + 2], seed[i + 3]]);
        RobotRng::from_words([w(0), w(4), w(8), w(12)])
    }

    fn seed_from_u64(seed: u64) -> RobotRng {
        RobotRng::seed_from_u64(seed)
    }
}

impl StateDigest for RobotRng {
    fn digest(&self, d: &mut Digest) {
        let RobotRng { x, y, z, w } = self;
        d.put(x).put(y).put(z).put(w);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::Rng;
    use rand_xorshift::XorShiftRng;

    #[test]
    fn same_stream_as_rand_xorshift() {
        for seed in [0u64, 1, 42, 0xDEAD_BEEF, u64::MAX] {
            let mut ours = RobotRng::seed_from_u64(seed);
            let mut theirs = <XorShiftRng as SeedableRng>::seed_from_u64(seed);
            for _ in 0..1000 {
                assert_eq!(ours.next_u32(), theirs.next_u32());
            }
            assert_eq!(ours.next_u64(), theirs.next_u64());
            let (mut a, mut b) = ([0u8; 7], [0u8; 7]);
            ours.fill_bytes(&mut a);
            theirs.fill_bytes(&mut b);
            assert_eq!(a, b);
        }
        let seed = [0u8; 16];
        assert_eq!(
            RobotRng::from_seed(seed).next_u32(),
            <XorShiftRng as SeedableRng>::from_seed(seed).next_u32()
        );
    }

    #[test]
    fn const_seeding() {
        const R: RobotRng = RobotRng::seed_from_u64(9);
        assert_eq!(R, <RobotRng as SeedableRng>::seed_from_u64(9));
    }
}
