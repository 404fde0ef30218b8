//! The message buffer B_i: commitment bits with B_t-bit timeouts, ordered by remaining timeout.
//!
//! # Representation
//! Entries are kept in ascending order of remaining timeout (lowest, i.e. next to go, first).
//! Instead of a remaining time, an unexpired entry stores its *expiry stamp*: the unit clock at
//! which it reaches 0, modulo 2^B_t. All timeouts count down together, so their order never
//! changes with time; a tick only moves entries whose stamp is reached into the expired prefix
//! `entries[..expired]`, whose remaining time is 0. Advancing the clock therefore touches only
//! the entries that expire, never the whole buffer.
//!
//! # Semantics (what the property tests hold it to)
//! Equal to a plain model that stores remaining timeouts, decrements every one of them each
//! unit (stopping at 0) without reordering, inserts a new entry after every entry whose
//! remaining timeout is lower or equal, and evicts the first entry when full:
//! - ties are broken by age (the older entry goes first), so with all timeouts 0 the buffer is
//!   a FIFO;
//! - expired entries keep their relative order (the order in which they expired) and stay until
//!   evicted;
//! - when the buffer is full, the lowest stored entry is evicted *before* the new one is
//!   inserted, so a new message always enters.
//!
//! # Invariants
//! `len() <= CAP <= 255`; `expired <= len()`; stamps of `entries[expired..]` are
//! non-decreasing in remaining time.

use heapless::Vec;

use crate::digest::{Digest, StateDigest};
use crate::timeout::TimeBase;

/// Storage word of one entry: commitment in the top bit, the timeout stamp in the low B_t bits.
///
/// `u8` holds B_t up to 7, `u16` up to 15. Pick the smallest that holds your B_t: the buffer
/// costs `CAP * size_of::<W>()` bytes plus the tag.
pub trait TimeoutWord: Copy + core::fmt::Debug + PartialEq {
    /// Largest B_t this word holds.
    const MAX_BITS: u8;
    /// Packs a commitment bit and a stamp (already masked to B_t bits).
    fn pack(committed: bool, stamp: u16) -> Self;
    /// The commitment bit.
    fn committed(self) -> bool;
    /// The stamp bits.
    fn stamp(self) -> u16;
}

impl TimeoutWord for u8 {
    const MAX_BITS: u8 = 7;
    #[inline]
    fn pack(committed: bool, stamp: u16) -> u8 {
        ((committed as u8) << 7) | (stamp as u8 & 0x7F)
    }
    #[inline]
    fn committed(self) -> bool {
        self & 0x80 != 0
    }
    #[inline]
    fn stamp(self) -> u16 {
        (self & 0x7F) as u16
    }
}

impl TimeoutWord for u16 {
    const MAX_BITS: u8 = 15;
    #[inline]
    fn pack(committed: bool, stamp: u16) -> u16 {
        ((committed as u16) << 15) | (stamp & 0x7FFF)
    }
    #[inline]
    fn committed(self) -> bool {
        self & 0x8000 != 0
    }
    #[inline]
    fn stamp(self) -> u16 {
        self & 0x7FFF
    }
}

/// One stored message: the packed word and an instrumentation tag.
///
/// The tag is for the simulator (the sender's identity, say); the firmware uses `()`, which
/// takes no space. No protocol decision ever reads it.
#[derive(Clone, Copy, Debug, PartialEq, Hash)]
pub struct Entry<W, T> {
    word: W,
    /// Instrumentation carried alongside the message, never read by the protocol.
    pub tag: T,
}

impl<W: TimeoutWord, T> Entry<W, T> {
    /// The sender's commitment bit.
    #[inline]
    pub fn committed(&self) -> bool {
        self.word.committed()
    }
}

/// Receives the changes to the *counted* set (the unmasked entries), one entry at a time.
///
/// The protocol keeps its own committed count this way; the simulator can keep richer
/// statistics (per-sender counts, a histogram by commitment rank) in O(1) per change.
pub trait Tally<W, T> {
    /// `entry` joined the counted set.
    fn count(&mut self, entry: &Entry<W, T>);
    /// `entry` left the counted set (evicted or masked).
    fn uncount(&mut self, entry: &Entry<W, T>);
}

/// A tally that ignores everything.
impl<W, T> Tally<W, T> for () {
    #[inline]
    fn count(&mut self, _: &Entry<W, T>) {}
    #[inline]
    fn uncount(&mut self, _: &Entry<W, T>) {}
}

/// How many of the lowest entries are left out of the quorum count.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Mask {
    /// Count everything (AN, AN_t).
    None,
    /// AN_t^k as in the paper: the k lowest are masked once the buffer is full.
    WhenFull(u8),
    /// AN_t^k as in the authors' on-board code: masked whenever more than k entries are stored.
    WhenAbove(u8),
}

impl Mask {
    /// Masked entries for a buffer of `len` entries out of `cap`.
    #[inline]
    pub const fn masked(self, len: u8, cap: u8) -> u8 {
        match self {
            Mask::None => 0,
            Mask::WhenFull(k) => {
                if len >= cap {
                    k
                } else {
                    0
                }
            }
            Mask::WhenAbove(k) => {
                if len > k {
                    k
                } else {
                    0
                }
            }
        }
    }
}

/// The buffer of one robot, of capacity `CAP` (B_M, at most 255).
#[derive(Clone, Debug, Hash)]
pub struct MessageBuffer<W, T, const CAP: usize> {
    entries: Vec<Entry<W, T>, CAP, u8>,
    expired: u8,
    /// Unit clock modulo 2^B_t.
    clock: u16,
    base: TimeBase,
    /// `base.max_units()`, kept because computing it is a loop of B_t shifts on the robot
    /// (no barrel shifter), and a reception needs it several times.
    max: u16,
    mask: Mask,
}

impl<W: TimeoutWord, T: Copy, const CAP: usize> MessageBuffer<W, T, CAP> {
    const CAP_FITS_U8: () = assert!(CAP >= 1 && CAP <= 255, "buffer capacity must be 1..=255");

    /// An empty buffer. `base.bits` must not exceed `W::MAX_BITS` and a mask's k must be below
    /// `CAP`; [`crate::protocol::ProtocolConfig::validate`] checks both, and this constructor
    /// clamps them rather than panicking.
    pub const fn new(base: TimeBase, mask: Mask) -> Self {
        #[allow(clippy::let_unit_value)]
        let () = Self::CAP_FITS_U8;
        let bits = if base.bits > W::MAX_BITS {
            W::MAX_BITS
        } else {
            base.bits
        };
        let base = TimeBase {
            bits,
            shift: base.shift,
        };
        MessageBuffer {
            entries: Vec::new(),
            expired: 0,
            clock: 0,
            base,
            max: base.max_units(),
            mask: Self::clamp_mask(mask),
        }
    }

    /// A mask's k below `CAP`.
    const fn clamp_mask(mask: Mask) -> Mask {
        const fn clamp(k: u8, cap: usize) -> u8 {
            if k as usize >= cap {
                (cap - 1) as u8
            } else {
                k
            }
        }
        match mask {
            Mask::None => Mask::None,
            Mask::WhenFull(k) => Mask::WhenFull(clamp(k, CAP)),
            Mask::WhenAbove(k) => Mask::WhenAbove(clamp(k, CAP)),
        }
    }

    /// Empties the buffer in place and gives it a new time base and mask (clock at 0).
    pub fn reset(&mut self, base: TimeBase, mask: Mask) {
        self.entries.clear();
        self.expired = 0;
        self.clock = 0;
        self.base = TimeBase {
            bits: if base.bits > W::MAX_BITS {
                W::MAX_BITS
            } else {
                base.bits
            },
            shift: base.shift,
        };
        self.max = self.base.max_units();
        self.mask = Self::clamp_mask(mask);
    }

    /// Stored entries, |B_i|.
    #[inline]
    pub fn len(&self) -> u8 {
        self.entries.len() as u8
    }

    /// Whether nothing is stored.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Whether |B_i| = B_M.
    #[inline]
    pub fn is_full(&self) -> bool {
        self.entries.len() >= CAP
    }

    /// The time base the stamps use.
    pub fn time_base(&self) -> TimeBase {
        self.base
    }

    /// The masking rule.
    pub fn mask(&self) -> Mask {
        self.mask
    }

    /// Entries currently masked from the quorum count.
    #[inline]
    pub fn masked(&self) -> u8 {
        self.mask.masked(self.len(), CAP as u8)
    }

    /// All entries, lowest remaining timeout first.
    pub fn entries(&self) -> &[Entry<W, T>] {
        &self.entries
    }

    /// The entries that count towards the quorum (all but the masked lowest).
    pub fn counted(&self) -> &[Entry<W, T>] {
        let m = self.masked() as usize;
        self.entries.get(m..).unwrap_or(&[])
    }

    /// Entries whose timeout has run out (they stay until evicted).
    pub fn expired(&self) -> u8 {
        self.expired
    }

    /// Remaining timeout of entry `i` in units (0 for expired or out-of-range entries).
    pub fn remaining(&self, i: usize) -> u16 {
        if i < self.expired as usize {
            return 0;
        }
        match self.entries.get(i) {
            Some(e) => self.remaining_of(e),
            None => 0,
        }
    }

    #[inline]
    fn remaining_of(&self, e: &Entry<W, T>) -> u16 {
        e.word.stamp().wrapping_sub(self.clock) & self.max
    }

    /// Lets `units` timeout units pass. Touches only the entries that expire.
    pub fn advance(&mut self, units: u32) {
        if units == 0 {
            return;
        }
        let mut i = self.expired as usize;
        while let Some(e) = self.entries.get(i) {
            if self.remaining_of(e) as u32 > units {
                break;
            }
            i += 1;
        }
        self.expired = i as u8;
        self.clock = (self.clock.wrapping_add(units as u16)) & self.max;
    }

    /// Stores a message with remaining timeout `timeout` (units, saturated at the B_t maximum),
    /// evicting the lowest entry first when full. Reports counted-set changes to `tally`.
    /// Returns the evicted entry, if any.
    pub fn insert<Y: Tally<W, T>>(
        &mut self,
        committed: bool,
        tag: T,
        timeout: u16,
        tally: &mut Y,
    ) -> Option<Entry<W, T>> {
        let max = self.max;
        let timeout = if timeout > max { max } else { timeout };
        let stamp = self.clock.wrapping_add(timeout) & max;
        let entry = Entry {
            word: W::pack(committed, stamp),
            tag,
        };
        // Position among the stored entries (before any eviction): after every entry whose
        // remaining timeout is <= the new one.
        let pos = if timeout == 0 {
            self.expired as usize
        } else {
            let live = self.entries.get(self.expired as usize..).unwrap_or(&[]);
            self.expired as usize + live.partition_point(|e| self.remaining_of(e) <= timeout)
        };
        let expired_add = (timeout == 0) as u8;
        self.place(entry, pos, expired_add, tally)
    }

    /// AN's FIFO step: the new message goes last (newest), the first (oldest) goes when full.
    /// Entries stored this way carry no timeout: they are all in the expired prefix.
    pub fn push_newest<Y: Tally<W, T>>(
        &mut self,
        committed: bool,
        tag: T,
        tally: &mut Y,
    ) -> Option<Entry<W, T>> {
        let entry = Entry {
            word: W::pack(committed, 0),
            tag,
        };
        let pos = self.entries.len();
        // Only meaningful when every entry is expired, as AN keeps them.
        let expired_add = (self.expired as usize == self.entries.len()) as u8;
        self.place(entry, pos, expired_add, tally)
    }

    /// Evicts index 0 when full, inserts `entry` at `pos` (an index into the buffer *before*
    /// the eviction), and reports the net change of the counted set.
    fn place<Y: Tally<W, T>>(
        &mut self,
        entry: Entry<W, T>,
        pos: usize,
        expired_add: u8,
        tally: &mut Y,
    ) -> Option<Entry<W, T>> {
        let cap = CAP as u8;
        let n_old = self.len();
        let m_old = self.mask.masked(n_old, cap) as usize;
        let evict = self.is_full();
        let n_new = if evict { n_old } else { n_old + 1 };
        let m_new = self.mask.masked(n_new, cap) as usize;
        // New index of the inserted entry and of old index i.
        let p_new = if evict { pos.saturating_sub(1) } else { pos };
        let new_index = |i: usize| -> Option<usize> {
            if evict {
                if i == 0 {
                    None
                } else if i - 1 < p_new {
                    Some(i - 1)
                } else {
                    Some(i)
                }
            } else if i < p_new {
                Some(i)
            } else {
                Some(i + 1)
            }
        };
        if let Mask::None = self.mask {
            // Everything counts (AN, AN_t): the evicted entry leaves the count, the new one
            // joins it. What the loop below does with m_old = m_new = 0, in a third of the
            // cycles on the robot.
            if evict {
                if let Some(e) = self.entries.first() {
                    tally.uncount(e);
                }
            }
            tally.count(&entry);
        } else if evict && m_old == m_new && m_new > 0 {
            // A full buffer that stays full (AN_t^k's steady state): of the loop below only
            // two things remain. Old index m - 1 moves to m - 2 or stays masked at m - 1;
            // old index m (counted) becomes masked exactly when it moves down, i.e. when the
            // new entry goes above it. The same calls in the same order, in a third of the
            // cycles on the robot.
            let m = m_new;
            if m - 1 < p_new {
                if let Some(e) = self.entries.get(m) {
                    tally.uncount(e);
                }
            }
            if p_new >= m {
                tally.count(&entry);
            }
        } else {
            // Only old indices in [min(m) - 1, max(m) + 1) can change status: below it an entry
            // is masked before and after (its index moves by at most one), above it counted
            // before and after. The evicted entry (old index 0) falls inside whenever it was
            // counted (m_old == 0); when it was masked its eviction changes nothing.
            let lo = if m_old < m_new { m_old } else { m_new }.saturating_sub(1);
            let hi = (if m_old > m_new { m_old } else { m_new } + 1).min(n_old as usize);
            for i in lo..hi {
                let before = i >= m_old;
                let after = match new_index(i) {
                    Some(j) => j >= m_new,
                    None => false,
                };
                if before != after {
                    if let Some(e) = self.entries.get(i) {
                        if after {
                            tally.count(e);
                        } else {
                            tally.uncount(e);
                        }
                    }
                }
            }
            if p_new >= m_new {
                tally.count(&entry);
            }
        }
        // Mutate, with shifts written out so no bounds-check panic is linked (heapless's
        // `remove` and `insert` carry one each).
        let evicted = if evict {
            self.replace_front(p_new, entry)
        } else {
            self.insert_at(p_new, entry);
            None
        };
        if evicted.is_some() && self.expired > 0 {
            self.expired -= 1;
        }
        self.expired = (self.expired + expired_add).min(self.len());
        evicted
    }

    /// Evicts the first entry and puts `entry` at index `at` of the result: only the entries
    /// before `at` move (down one), not the whole buffer twice (a shift out and a shift back
    /// in), which on the robot was most of a reception's copying. Returns the evicted entry;
    /// does nothing when `at` is out of range.
    fn replace_front(&mut self, at: usize, entry: Entry<W, T>) -> Option<Entry<W, T>> {
        let moved = self.entries.get_mut(..=at)?;
        let evicted = moved.first().copied();
        // Each down one in one `memmove`: `rotate_left(1)` copies the first one aside and back
        // as well, about 150 cycles more on the robot.
        if moved.len() > 1 {
            moved.copy_within(1.., 0);
        }
        if let Some(last) = moved.last_mut() {
            *last = entry;
        }
        evicted
    }

    /// Inserts at index `at` (clamped to the length); does nothing when full.
    fn insert_at(&mut self, at: usize, entry: Entry<W, T>) {
        if self.entries.push(entry).is_err() {
            return;
        }
        // The new entry is last: rotate it down to `at` (already there when it is the tail,
        // as every AN message is).
        if let Some(tail) = self.entries.get_mut(at..) {
            if tail.len() > 1 {
                tail.rotate_right(1);
            }
        }
    }

    /// Empties the buffer (the clock keeps running).
    pub fn clear(&mut self) {
        self.entries.clear();
        self.expired = 0;
    }
}

/// The word as a u16, commitment in bit 15 and the stamp below (for either storage word),
/// then the tag.
impl<W: TimeoutWord, T: StateDigest> StateDigest for Entry<W, T> {
    fn digest(&self, d: &mut Digest) {
        let Entry { word, tag } = self;
        d.put(&((word.committed() as u16) << 15 | word.stamp()))
            .put(tag);
    }
}

/// Variant index (None 0, WhenFull 1, WhenAbove 2), then k.
impl StateDigest for Mask {
    fn digest(&self, d: &mut Digest) {
        match *self {
            Mask::None => d.variant(0),
            Mask::WhenFull(k) => d.variant(1).put(&k),
            Mask::WhenAbove(k) => d.variant(2).put(&k),
        };
    }
}

/// The number of entries (one byte), the entries lowest first, then the other fields.
impl<W: TimeoutWord, T: StateDigest, const CAP: usize> StateDigest for MessageBuffer<W, T, CAP> {
    fn digest(&self, d: &mut Digest) {
        let MessageBuffer {
            entries,
            expired,
            clock,
            base,
            max: _,
            mask,
        } = self;
        d.put(&(entries.len() as u8));
        for e in entries {
            d.put(e);
        }
        d.put(expired).put(clock).put(base).put(mask);
    }
}
