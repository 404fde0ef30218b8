//! The three anonymous protocols, AN, AN_t and AN_t^k, as one quorum sensor.
//!
//! - AN: FIFO; a new message goes in, the oldest goes out when full.
//! - AN_t: each received message gets a timeout ~ Exp(T_m); the lowest remaining timeout goes
//!   out when full; expired entries stay (the timeout only orders eviction).
//! - AN_t^k: AN_t, and once full the k lowest-timeout entries are masked from the count.

use rand_core::Rng;

use crate::buffer::{Entry, Mask, MessageBuffer, Tally, TimeoutWord};
use crate::digest::{Digest, StateDigest};
use crate::quorum::QuorumEstimate;
use crate::timeout::{sample_timeout_units, TimeBase, TimeoutMean};

/// Which protocol, with its parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Protocol {
    /// FIFO buffer.
    An,
    /// Exponential timeouts of mean `mean`.
    AnT {
        /// T_m in timeout units.
        mean: TimeoutMean,
    },
    /// Exponential timeouts, k lowest masked.
    AnTk {
        /// T_m in timeout units.
        mean: TimeoutMean,
        /// Entries masked.
        k: u8,
        /// Mask whenever more than k are stored (the authors' code) instead of when full.
        mask_when_above_k: bool,
    },
}

/// A protocol and the width of its timeouts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ProtocolConfig {
    /// The protocol.
    pub protocol: Protocol,
    /// B_t and the timeout unit.
    pub time_base: TimeBase,
}

/// A configuration the protocol cannot run with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ConfigError {
    /// B_t is 0, above 15, or too wide for the chosen storage word.
    TimeoutBits {
        /// The B_t asked for.
        bits: u8,
        /// The largest the storage word holds.
        max: u8,
    },
    /// The timeout unit shift is above 15.
    TickShift(u8),
    /// k must be below B_M.
    MaskTooLarge {
        /// The k asked for.
        k: u8,
        /// The buffer capacity B_M.
        capacity: u8,
    },
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            ConfigError::TimeoutBits { bits, max } => {
                write!(f, "timeout bits B_t = {bits} must be in 1..={max}")
            }
            ConfigError::TickShift(s) => write!(f, "tick shift {s} must be at most 15"),
            ConfigError::MaskTooLarge { k, capacity } => {
                write!(
                    f,
                    "k = {k} must be below the buffer capacity B_M = {capacity}"
                )
            }
        }
    }
}

impl core::error::Error for ConfigError {}

impl ProtocolConfig {
    /// Checks the configuration against a buffer of capacity `cap` with words of `max_bits`.
    pub const fn validate(self, cap: u8, max_bits: u8) -> Result<ProtocolConfig, ConfigError> {
        let bits = self.time_base.bits;
        if bits == 0 || bits > max_bits {
            return Err(ConfigError::TimeoutBits {
                bits,
                max: max_bits,
            });
        }
        if self.time_base.shift > 15 {
            return Err(ConfigError::TickShift(self.time_base.shift));
        }
        if let Protocol::AnTk { k, .. } = self.protocol {
            if k >= cap {
                return Err(ConfigError::MaskTooLarge { k, capacity: cap });
            }
        }
        Ok(self)
    }

    /// The masking rule this configuration's quorum count uses.
    pub const fn mask(self) -> Mask {
        match self.protocol {
            Protocol::AnTk {
                k,
                mask_when_above_k: false,
                ..
            } => Mask::WhenFull(k),
            Protocol::AnTk {
                k,
                mask_when_above_k: true,
                ..
            } => Mask::WhenAbove(k),
            _ => Mask::None,
        }
    }
}

/// Keeps the committed count of the counted set up to date.
struct CommittedCount<'a, Y> {
    committed: &'a mut u8,
    outer: &'a mut Y,
}

impl<W: TimeoutWord, T, Y: Tally<W, T>> Tally<W, T> for CommittedCount<'_, Y> {
    #[inline]
    fn count(&mut self, e: &Entry<W, T>) {
        *self.committed += e.committed() as u8;
        self.outer.count(e);
    }
    #[inline]
    fn uncount(&mut self, e: &Entry<W, T>) {
        *self.committed -= e.committed() as u8;
        self.outer.uncount(e);
    }
}

/// One robot's quorum sensing: a protocol over a message buffer of capacity `CAP` = B_M.
///
/// Time is the robot's kilo-tick counter (`u32`, wrapping); call [`QuorumSensor::advance_to`]
/// as it moves, or let [`QuorumSensor::receive`] do it.
#[derive(Clone, Debug, Hash)]
pub struct QuorumSensor<W, T, const CAP: usize> {
    buffer: MessageBuffer<W, T, CAP>,
    protocol: Protocol,
    committed: u8,
    last_ticks: u32,
}

impl<W: TimeoutWord, T: Copy, const CAP: usize> QuorumSensor<W, T, CAP> {
    /// A sensor with an empty buffer, its clock at `now` kilo-ticks. `const`, so the firmware
    /// can build it at compile time.
    pub const fn new(config: ProtocolConfig, now: u32) -> Result<Self, ConfigError> {
        match config.validate(CAP as u8, W::MAX_BITS) {
            Ok(c) => Ok(Self::from_valid(c, now)),
            Err(e) => Err(e),
        }
    }

    /// [`QuorumSensor::new`] for a configuration already validated for this `W` and `CAP`.
    /// (Infallible, so a `const` caller never has to drop a half-built sensor.)
    pub(crate) const fn from_valid(config: ProtocolConfig, now: u32) -> Self {
        QuorumSensor {
            buffer: MessageBuffer::new(config.time_base, config.mask()),
            protocol: config.protocol,
            committed: 0,
            last_ticks: now,
        }
    }

    /// Starts over in place with `config` at `now`: the same as [`QuorumSensor::new`] without
    /// a second buffer on the stack. On error the sensor is left unchanged.
    pub fn restart(&mut self, config: ProtocolConfig, now: u32) -> Result<(), ConfigError> {
        let config = config.validate(CAP as u8, W::MAX_BITS)?;
        self.buffer.reset(config.time_base, config.mask());
        self.protocol = config.protocol;
        self.committed = 0;
        self.last_ticks = now;
        Ok(())
    }

    /// The protocol this sensor runs.
    pub fn protocol(&self) -> Protocol {
        self.protocol
    }

    /// The buffer, for inspection.
    pub fn buffer(&self) -> &MessageBuffer<W, T, CAP> {
        &self.buffer
    }

    /// Brings the timeouts to kilo-tick `now` (wrapping; a `now` behind the last one is a wrap).
    pub fn advance_to(&mut self, now: u32) {
        let units = self.buffer.time_base().units_between(self.last_ticks, now);
        self.last_ticks = now;
        self.buffer.advance(units);
    }

    /// Stores a received message at kilo-tick `now`. `rng` draws the timeout (AN_t, AN_t^k);
    /// `tally` hears how the counted set changed.
    pub fn receive<R: Rng + ?Sized, Y: Tally<W, T>>(
        &mut self,
        committed: bool,
        tag: T,
        now: u32,
        rng: &mut R,
        tally: &mut Y,
    ) {
        self.advance_to(now);
        let mut count = CommittedCount {
            committed: &mut self.committed,
            outer: tally,
        };
        match self.protocol {
            Protocol::An => {
                self.buffer.push_newest(committed, tag, &mut count);
            }
            Protocol::AnT { mean } | Protocol::AnTk { mean, .. } => {
                // `insert` saturates the draw at B_t's maximum.
                let timeout = sample_timeout_units(mean, rng);
                self.buffer.insert(committed, tag, timeout, &mut count);
            }
        }
    }

    /// The current estimate.
    #[inline]
    pub fn estimate(&self) -> QuorumEstimate {
        let stored = self.buffer.len();
        QuorumEstimate {
            stored,
            counted: stored - self.buffer.masked(),
            committed: self.committed,
        }
    }

    /// Forgets every message.
    pub fn clear(&mut self) {
        self.buffer.clear();
        self.committed = 0;
    }
}

/// Variant index (AN 0, AN_t 1, AN_t^k 2), then the fields.
impl StateDigest for Protocol {
    fn digest(&self, d: &mut Digest) {
        match *self {
            Protocol::An => {
                d.variant(0);
            }
            Protocol::AnT { mean } => {
                d.variant(1).put(&mean);
            }
            Protocol::AnTk {
                mean,
                k,
                mask_when_above_k,
            } => {
                d.variant(2).put(&mean).put(&k).put(&mask_when_above_k);
            }
        }
    }
}

impl StateDigest for ProtocolConfig {
    fn digest(&self, d: &mut Digest) {
        let ProtocolConfig {
            protocol,
            time_base,
        } = *self;
        d.put(&protocol).put(&time_base);
    }
}

impl<W: TimeoutWord, T: StateDigest, const CAP: usize> StateDigest for QuorumSensor<W, T, CAP> {
    fn digest(&self, d: &mut Digest) {
        let QuorumSensor {
            buffer,
            protocol,
            committed,
            last_ticks,
        } = self;
        d.put(buffer).put(protocol).put(committed).put(last_ticks);
    }
}
