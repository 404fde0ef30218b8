//! A scenario's per-second quorum counts summed over its runs, in the narrowest width that
//! holds every sum: `u16` when runs x N <= 65,535 (the paper's grid: 100 x 100 at most), which
//! halves the merge's largest table (25 MB instead of 50 MB for HD100, and the merge's peak
//! memory with it), else `u32`.
//!
//! While a merge adds run files into them they hold summed *level changes* (second-major, see
//! [`super::quorum_levels`]), mod 2^16 or 2^32, and the merge turns them into the counts' sums
//! once ([`super::quorum_levels::counts_of_level_changes`]): running sums along time and down
//! each cell's taus, which are exact mod the width, and so exact because the width holds every
//! true sum.

use std::borrow::Cow;

use serde::{Deserialize, Serialize};

/// A width the sums come in.
pub trait SumWord: Copy + Default + Send + Sync + 'static {
    /// `self + change` mod 2^bits: a change of a count, of either sign.
    fn add_change(self, change: i64) -> Self;
    /// `self + other` mod 2^bits.
    fn wrapping_plus(self, other: Self) -> Self;
}

impl SumWord for u16 {
    #[inline(always)]
    fn add_change(self, change: i64) -> Self {
        self.wrapping_add(change as u16)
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
    fn wrapping_plus(self, other: Self) -> Self {
        self.wrapping_add(other)
    }
}

/// Summed quorum counts, in the layout of [`super::QuorumLevels::counts`] (see the module).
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

    /// The same sums in `u32`.
    pub fn widen(&mut self) {
        if let QuorumSums::Narrow(s) = self {
            *self = QuorumSums::Wide(s.iter().map(|&x| u32::from(x)).collect());
        }
    }

    /// The sums `range` (a cell's seconds): their median, `None` if empty or out of range.
    pub fn median(&self, range: core::ops::Range<usize>) -> Option<f64> {
        match self {
            QuorumSums::Narrow(s) => super::stats::median_of(s.get(range)?),
            QuorumSums::Wide(s) => super::stats::median_of(s.get(range)?),
        }
    }
}

/// A scenario's error episodes per (configuration, pair, length in seconds), closed and
/// right-censored, summed over its runs, in one width for both: `u32` when runs x N x duration
/// fits it (a run's bin counts at most N x duration episodes: each robot's at most duration /
/// length, or one censored), else `u64`. 41 MB for the paper's HD100 in `u64`, 20 MB in `u32`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum EpisodeSums {
    /// Every sum below 2^32.
    Narrow {
        closed: Vec<u32>,
        censored: Vec<u32>,
    },
    /// Any sum below 2^64.
    Wide {
        closed: Vec<u64>,
        censored: Vec<u64>,
    },
}

impl EpisodeSums {
    /// `len` zero bins of each kind, narrow if `most` (the largest sum they will hold) fits in
    /// a `u32`.
    pub fn zeros(len: usize, most: u64) -> Self {
        if most <= u64::from(u32::MAX) {
            EpisodeSums::Narrow {
                closed: vec![0; len],
                censored: vec![0; len],
            }
        } else {
            EpisodeSums::Wide {
                closed: vec![0; len],
                censored: vec![0; len],
            }
        }
    }

    /// The largest sum the width holds.
    pub fn capacity(&self) -> u64 {
        match self {
            EpisodeSums::Narrow { .. } => u64::from(u32::MAX),
            EpisodeSums::Wide { .. } => u64::MAX,
        }
    }

    /// Bins of each kind.
    pub fn len(&self) -> usize {
        match self {
            EpisodeSums::Narrow { closed, .. } => closed.len(),
            EpisodeSums::Wide { closed, .. } => closed.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The same sums in `u64`.
    pub fn widen(&mut self) {
        if let EpisodeSums::Narrow { closed, censored } = self {
            let wide = |v: &[u32]| v.iter().map(|&x| u64::from(x)).collect();
            *self = EpisodeSums::Wide {
                closed: wide(closed),
                censored: wide(censored),
            };
        }
    }

    /// The bins `bins` (a pair's lengths), closed and censored, in `u64`: borrowed when wide,
    /// widened copies when narrow; empty if out of range.
    pub fn bins(&self, bins: core::ops::Range<usize>) -> (Cow<'_, [u64]>, Cow<'_, [u64]>) {
        match self {
            EpisodeSums::Narrow { closed, censored } => {
                let wide = |v: &[u32]| -> Cow<'_, [u64]> {
                    let part = v.get(bins.clone()).unwrap_or(&[]);
                    Cow::Owned(part.iter().map(|&x| u64::from(x)).collect())
                };
                (wide(closed), wide(censored))
            }
            EpisodeSums::Wide { closed, censored } => (
                Cow::Borrowed(closed.get(bins.clone()).unwrap_or(&[])),
                Cow::Borrowed(censored.get(bins).unwrap_or(&[])),
            ),
        }
    }

    /// Adds `closed` and `censored` episodes to bin `at`, which must exist; the caller keeps
    /// every sum within [`EpisodeSums::capacity`].
    #[inline]
    pub fn add(&mut self, at: usize, closed: u32, censored: u32) {
        match self {
            EpisodeSums::Narrow {
                closed: c,
                censored: z,
            } => {
                c[at] += closed;
                z[at] += censored;
            }
            EpisodeSums::Wide {
                closed: c,
                censored: z,
            } => {
                c[at] += u64::from(closed);
                z[at] += u64::from(censored);
            }
        }
    }
}
