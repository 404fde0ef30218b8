//! A scenario's per-second quorum counts summed over its runs, in the narrowest width that
//! holds every sum: `u16` when runs x N <= 65,535 (the paper's grid: 100 x 100 at most), which
//! halves the merge's largest table (25 MB instead of 50 MB for HD100, and the merge's peak
//! memory with it), else `u32`.
//!
//! While a merge adds run files into them they hold summed *changes* (each second's count minus
//! the one before), mod 2^16 or 2^32, and the merge integrates them once along time
//! ([`crate::runfile::integrate_changes`]): the running sums of changes are the sums of counts
//! mod the width, which are exact because the width holds every true sum.

use serde::{Deserialize, Serialize};

/// A width the sums come in.
pub trait SumWord: Copy + Default + Send + Sync + 'static {
    /// `self + change` mod 2^bits: a change of a count, of either sign.
    fn add_change(self, change: i64) -> Self;
    /// `self + count`: the width holds every sum, so this never wraps.
    fn add_count(self, count: u16) -> Self;
    /// `self + other` mod 2^bits.
    fn wrapping_plus(self, other: Self) -> Self;
}

impl SumWord for u16 {
    #[inline(always)]
    fn add_change(self, change: i64) -> Self {
        self.wrapping_add(change as u16)
    }
    #[inline(always)]
    fn add_count(self, count: u16) -> Self {
        self + count
    }
    #[inline(always)]
    fn wrapping_plus(self, other: Self) -> Self {
        self.wrapping_add(other)
    }
}

impl SumWord for u32 {
    #[inline(always)]
    fn add_change(self, change: i64) -> Self {
        self.wrapping_add(change as u32)
    }
    #[inline(always)]
    fn add_count(self, count: u16) -> Self {
        self + u32::from(count)
    }
    #[inline(always)]
    fn wrapping_plus(self, other: Self) -> Self {
        self.wrapping_add(other)
    }
}

/// Summed quorum counts, in the layout of [`super::QuorumChanges::counts`] (see the module).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum QuorumSums {
    /// Every sum below 2^16.
    Narrow(Vec<u16>),
    /// Any sum below 2^32.
    Wide(Vec<u32>),
}

impl Default for QuorumSums {
    fn default() -> Self {
        QuorumSums::Wide(Vec::new())
    }
}

impl QuorumSums {
    /// `len` zero sums, narrow if `most` (the largest sum they will hold) fits in a `u16`.
    pub fn zeros(len: usize, most: u64) -> Self {
        if most <= u64::from(u16::MAX) {
            QuorumSums::Narrow(vec![0; len])
        } else {
            QuorumSums::Wide(vec![0; len])
        }
    }

    /// The largest sum the width holds.
    pub fn capacity(&self) -> u64 {
        match self {
            QuorumSums::Narrow(_) => u64::from(u16::MAX),
            QuorumSums::Wide(_) => u64::from(u32::MAX),
        }
    }

    pub fn len(&self) -> usize {
        match self {
            QuorumSums::Narrow(s) => s.len(),
            QuorumSums::Wide(s) => s.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The sums `range` (a cell's seconds): their median, `None` if empty or out of range.
    pub fn median(&self, range: core::ops::Range<usize>) -> Option<f64> {
        match self {
            QuorumSums::Narrow(s) => super::stats::median_of(s.get(range)?),
            QuorumSums::Wide(s) => super::stats::median_of(s.get(range)?),
        }
    }
}
