//! Random streams derived from (master seed, scenario, run, robot, purpose) alone.
//!
//! Every random number in a run comes from a stream named by these five values, so no stream
//! depends on which thread ran the run or in which order runs finished: the thread count
//! cannot change a single bit of any result.

use qs_core::RobotRng;

/// What a stream is used for; each purpose is an independent stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum Purpose {
    /// Initial positions and headings.
    Placement = 1,
    /// Commitment ranks (the order in which robots become committed as G grows).
    Ranks = 2,
    /// The robot's own behaviour (waypoints, escape choices, transmit phase).
    Behaviour = 3,
    /// Actuator noise of one robot.
    Actuators = 4,
    /// Channel randomness (contention, drops, distance noise) of one transmitter/receiver.
    Channel = 5,
    /// ARK fix phase.
    Ark = 6,
    /// Timeout draws of timeout family `f` (see `crate::bank`): `Purpose::Protocol as u64 + f`.
    Protocol = 1000,
}

/// SplitMix64's finaliser: a bijective 64-bit mixer.
#[inline]
pub const fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A stable 64-bit hash of a scenario name (FNV-1a), so streams do not depend on list order.
pub fn name_hash(name: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h
}

/// The seed of one stream.
pub fn stream_seed(master: u64, scenario: u64, run: u32, robot: u32, purpose: u64) -> u64 {
    let mut h = mix(master);
    h = mix(h ^ scenario);
    h = mix(h ^ run as u64);
    h = mix(h ^ robot as u64);
    mix(h ^ purpose)
}

/// Names the streams of one run.
#[derive(Clone, Copy, Debug)]
pub struct RunSeeds {
    /// Master seed of the experiment.
    pub master: u64,
    /// Hash of the scenario name.
    pub scenario: u64,
    /// Run index.
    pub run: u32,
}

impl RunSeeds {
    /// The generator for `robot` and `purpose` (use robot 0 for run-wide streams).
    pub fn rng(&self, robot: u32, purpose: u64) -> RobotRng {
        let seed = stream_seed(self.master, self.scenario, self.run, robot, purpose);
        // qs-core's RobotRng expands the seed through PCG (as rand_core does) and never
        // starts from xorshift's all-zero fixed point.
        RobotRng::seed_from_u64(seed)
    }
}

/// Uniform f64 in [0, 1) from 53 random bits.
#[inline]
pub fn unit_f64<R: rand_core::Rng + ?Sized>(rng: &mut R) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::Rng;

    #[test]
    fn streams_differ_by_every_component() {
        let base = stream_seed(1, 2, 3, 4, 5);
        assert_ne!(base, stream_seed(0, 2, 3, 4, 5));
        assert_ne!(base, stream_seed(1, 0, 3, 4, 5));
        assert_ne!(base, stream_seed(1, 2, 0, 4, 5));
        assert_ne!(base, stream_seed(1, 2, 3, 0, 5));
        assert_ne!(base, stream_seed(1, 2, 3, 4, 0));
        let s = RunSeeds {
            master: 1,
            scenario: 2,
            run: 3,
        };
        assert_eq!(s.rng(4, 5).next_u64(), s.rng(4, 5).next_u64());
    }
}
