//! A run's per-second quorum counts as the changes of its robots' quorum levels, coded while
//! the run goes, second by second (12.5 M counts for the paper's grid, 25 MB as u16, against
//! 0.7-4.4 MB coded).
//!
//! A robot's *level* in a (configuration, G) cell is the index of the highest tau whose b_q it
//! meets; a robot that meets none (or has too few messages) is at no level. Row
//! `cell * n_tau + k` counts the cell's robots at level k, so the count of robots with b_q = 1
//! at tau index j is the sum of the cell's rows `k >= j`. A robot whose estimate moves changes
//! two rows, where the counts it moves change every tau between them: a 900 s run of the
//! paper's grid has 0.48 M (ld25), 0.65 M (hd25) or 3.5 M (hd100) level changes, and the run
//! codes each second's as they happen, without the per-second counts, their transposes or a
//! scan for their changes.
//!
//! The coding, which a run file's body holds as it is: the seconds in order, each its net
//! level changes, rows ascending, then the byte [`END`]. A change is the number `g` of rows
//! skipped since the one before in the second (since row 0 for the first) and the zigzag
//! difference `z` (never 0) of the row's new count from its last:
//! - one byte `0zzg gggg` holding `z - 1` and `g` when `z <= 4` and `g <= 31` (most of them),
//! - else the byte [`ESCAPE`] and `g`, `z` as LEB128 varints.
//!
//! Other bytes never start a change. The same counts always give the same bytes. A level is
//! never below 0 or above the run's robots, nor is a cell's sum of levels, so every count is a
//! number of robots (the merge's narrow sums rely on it), which reading checks.

use serde::{Deserialize, Serialize};

use super::sums::SumWord;
use crate::varint::{put_varint, read_varint, unzigzag, zigzag};

/// Ends a second's changes.
pub const END: u8 = 0x81;
/// Starts a change coded as varints.
pub const ESCAPE: u8 = 0x80;

/// The rows and seconds of a run's counts: `cells * n_tau` rows of `seconds`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LevelShape {
    /// (configuration, G) cells times taus.
    pub rows: u32,
    /// Taus per cell (its levels), at least 1 when there are rows.
    pub n_tau: u32,
    /// The run's seconds.
    pub seconds: u32,
}

impl LevelShape {
    /// Counts in all: rows x seconds.
    pub fn len(&self) -> usize {
        self.rows as usize * self.seconds as usize
    }

    /// No counts at all.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn check(&self) -> Result<(), &'static str> {
        if self.rows > 0 && (self.n_tau == 0 || !self.rows.is_multiple_of(self.n_tau)) {
            return Err("quorum rows are not whole cells");
        }
        Ok(())
    }
}

/// A run's per-second counts of robots with b_q = 1, coded as its level changes (see the
/// module). Invariant: `coded` is a complete coding of `shape` whose levels and cell sums stay
/// in 0..=65,535; deserialising checks it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "UncheckedLevels")]
pub struct QuorumLevels {
    shape: LevelShape,
    coded: Vec<u8>,
}

/// [`QuorumLevels`] as serialised, before its coding is checked.
#[derive(Deserialize)]
struct UncheckedLevels {
    shape: LevelShape,
    coded: Vec<u8>,
}

impl TryFrom<UncheckedLevels> for QuorumLevels {
    type Error = &'static str;
    fn try_from(u: UncheckedLevels) -> Result<Self, Self::Error> {
        let mut rest = u.coded.as_slice();
        read_levels(&mut rest, u.shape, u16::MAX, &mut NoVisitor)?;
        if !rest.is_empty() {
            return Err("bytes after the quorum levels");
        }
        Ok(QuorumLevels {
            shape: u.shape,
            coded: u.coded,
        })
    }
}

/// Visits nothing: a check of the coding.
struct NoVisitor;

impl LevelVisitor for NoVisitor {
    fn change(&mut self, _second: usize, _row: usize, _change: i32) {}
}

impl QuorumLevels {
    /// The coding of `counts` ([row * seconds + second], row `cell * n_tau + tau`). Its
    /// levels are the differences of a cell's counts from one tau to the next, so counts that
    /// rise with tau, or whose cell holds more than 65,535 robots, give a coding that reading
    /// refuses.
    pub fn from_counts(counts: &[u16], shape: LevelShape) -> Self {
        let (rows, n_tau, seconds) = (
            shape.rows as usize,
            (shape.n_tau as usize).max(1),
            shape.seconds as usize,
        );
        let mut coder = LevelCoder::new(Vec::new());
        let mut last = vec![0i32; rows];
        for s in 0..seconds {
            let at = |r: usize| counts.get(r * seconds + s).map_or(0, |&c| i32::from(c));
            for (row, last) in last.iter_mut().enumerate() {
                let above = if (row + 1) % n_tau == 0 {
                    0
                } else {
                    at(row + 1)
                };
                let level = at(row) - above;
                if level != *last {
                    coder.change(row as u32, level - *last);
                    *last = level;
                }
            }
            coder.end_second();
        }
        QuorumLevels {
            shape,
            coded: coder.coded,
        }
    }

    /// A coding read by [`read_levels`] or made by a [`LevelCoder`] for `shape`, hence
    /// complete (the invariant).
    pub(crate) fn from_coded(shape: LevelShape, coded: Vec<u8>) -> Self {
        QuorumLevels { shape, coded }
    }

    /// Its rows and seconds.
    pub fn shape(&self) -> LevelShape {
        self.shape
    }

    /// How many counts (rows x seconds).
    pub fn len(&self) -> usize {
        self.shape.len()
    }

    /// No counts at all.
    pub fn is_empty(&self) -> bool {
        self.shape.is_empty()
    }

    /// The coded seconds (see the module).
    pub fn coded(&self) -> &[u8] {
        &self.coded
    }

    /// The counts: [row * seconds + second].
    pub fn counts(&self) -> Vec<u16> {
        let mut counts = vec![0u16; self.len()];
        self.add_counts_into(&mut counts);
        counts
    }

    /// Adds every count into `sums` (the layout of [`QuorumLevels::counts`]; extra sums are
    /// left alone, missing ones ignored).
    pub fn add_counts_into<W: SumWord>(&self, sums: &mut [W]) {
        let mut changes = vec![W::default(); self.len()];
        let mut adding = AddingChanges {
            sums: &mut changes,
            rows: self.shape.rows as usize,
        };
        // The invariant holds, so the coding is complete.
        let _ = read_levels(&mut self.coded(), self.shape, u16::MAX, &mut adding);
        let counts = counts_of_level_changes(&changes, self.shape);
        for (sum, count) in sums.iter_mut().zip(&counts).take(self.len()) {
            *sum = sum.wrapping_plus(*count);
        }
    }

    /// The coded bytes, for a later run to code into ([`super::recycle`]).
    pub(crate) fn into_coded(self) -> Vec<u8> {
        self.coded
    }
}

/// Codes a run's level changes as they come, second by second (see the module).
pub(crate) struct LevelCoder {
    coded: Vec<u8>,
    /// The row after the last change of this second.
    next_row: u32,
}

impl LevelCoder {
    /// Coding into `coded` (emptied).
    pub(crate) fn new(mut coded: Vec<u8>) -> Self {
        coded.clear();
        LevelCoder { coded, next_row: 0 }
    }

    /// Row `row` (above the last's of this second) changes by `change` (not 0) this second.
    /// Always inlined: the run's flush calls it for every change, and a call costs as much as
    /// the coding.
    #[inline(always)]
    pub(crate) fn change(&mut self, row: u32, change: i32) {
        let gap = row - self.next_row;
        let z = zigzag(i64::from(change));
        if gap <= 31 && (1..=4).contains(&z) {
            self.coded.push((((z - 1) as u8) << 5) | gap as u8);
        } else {
            self.coded.push(ESCAPE);
            put_varint(&mut self.coded, u64::from(gap));
            put_varint(&mut self.coded, z);
        }
        self.next_row = row + 1;
    }

    /// The second's changes are all coded.
    #[inline]
    pub(crate) fn end_second(&mut self) {
        self.coded.push(END);
        self.next_row = 0;
    }

    /// The coding of `shape`; complete when every one of its seconds was ended.
    pub(crate) fn finish(self, shape: LevelShape) -> QuorumLevels {
        QuorumLevels::from_coded(shape, self.coded)
    }
}

/// Where [`read_levels`] reads a coding's bytes from.
pub(crate) trait CodedBytes {
    /// The next byte.
    fn byte(&mut self) -> Result<u8, &'static str>;
    /// The next LEB128 varint.
    fn varint(&mut self) -> Result<u64, &'static str>;
    /// The bytes already at hand, next first (empty when the next needs a refill): a reader
    /// that walks them itself skips the refill test of every [`CodedBytes::byte`].
    fn at_hand(&self) -> &[u8];
    /// The first `n` bytes at hand are read (at most all of them).
    fn consume(&mut self, n: usize);
}

impl CodedBytes for &[u8] {
    #[inline]
    fn byte(&mut self) -> Result<u8, &'static str> {
        let (&byte, rest) = self.split_first().ok_or("quorum levels truncated")?;
        *self = rest;
        Ok(byte)
    }

    #[inline]
    fn varint(&mut self) -> Result<u64, &'static str> {
        read_varint(|| self.byte(), "varint longer than 64 bits")
    }

    #[inline]
    fn at_hand(&self) -> &[u8] {
        self
    }

    #[inline]
    fn consume(&mut self, n: usize) {
        *self = self.get(n..).unwrap_or_default();
    }
}

/// What [`read_levels`] finds in a coding, in order; seconds count from 0.
pub(crate) trait LevelVisitor {
    /// Second `second` begins; an error stops the reading.
    fn second(&mut self, _second: usize) -> Result<(), &'static str> {
        Ok(())
    }
    /// At second `second` row `row`'s count changes by `change`.
    fn change(&mut self, second: usize, row: usize, change: i32);
    /// Second `second`'s changes are all read.
    fn second_end(&mut self, _second: usize) {}
}

/// Reads a coding of `shape` (see the module) from `bytes`, telling `visitor` what it finds; an
/// error if it is not such a coding, or if a level or a cell's sum of levels goes below 0 or
/// above `max` (a run's robots: sums sized for runs x N rely on it). Bytes after the coding are
/// the caller's to check; after an error `bytes` may stand anywhere. The one reader of the
/// coding: a run's own ([`QuorumLevels`]) and a run file's body, streamed ([`crate::runfile`]).
#[inline]
pub(crate) fn read_levels(
    bytes: &mut impl CodedBytes,
    shape: LevelShape,
    max: u16,
    visitor: &mut impl LevelVisitor,
) -> Result<(), &'static str> {
    shape.check()?;
    let (rows, n_tau) = (shape.rows as usize, (shape.n_tau as usize).max(1));
    let mut levels = vec![0u16; rows];
    let mut cell_sums = vec![0i64; rows / n_tau];
    let max = i32::from(max);
    for second in 0..shape.seconds as usize {
        visitor.second(second)?;
        // The next row a change may name, and the cell whose sum the changes move.
        let mut at = SecondAt {
            next: 0,
            cell: 0,
            cell_end: n_tau,
        };
        loop {
            // The changes at hand, read without a refill test per byte: packed ones, and
            // escaped ones whose two varints are a byte each. The first byte that is neither
            // (an END, a longer varint, a change cut by the end of what is at hand) goes the
            // general way, with the same tests in the same order.
            let hand = bytes.at_hand();
            let mut used = 0;
            while let Some(&first) = hand.get(used) {
                let (row, change) = if first < ESCAPE {
                    used += 1;
                    let row = at.row(usize::from(first & 0x1f), rows)?;
                    (row, PACKED_CHANGE[usize::from(first >> 5)])
                } else {
                    let (Some(&gap), Some(&z)) = (hand.get(used + 1), hand.get(used + 2)) else {
                        break;
                    };
                    if first != ESCAPE || gap >= 0x80 || z >= 0x80 {
                        break;
                    }
                    used += 3;
                    let row = at.row(usize::from(gap), rows)?;
                    // Below 128, so within -64..=63.
                    let change = unzigzag(u64::from(z)) as i32;
                    if change == 0 {
                        return Err(ZERO_CHANGE);
                    }
                    (row, change)
                };
                at.apply(row, change, &mut levels, &mut cell_sums, max, n_tau)?;
                visitor.change(second, row, change);
            }
            bytes.consume(used);
            let first = bytes.byte()?;
            let (gap, z) = match first {
                0..ESCAPE => (usize::from(first & 0x1f), u64::from(first >> 5) + 1),
                ESCAPE => {
                    let gap = usize::try_from(bytes.varint()?).unwrap_or(usize::MAX);
                    (gap, bytes.varint()?)
                }
                END => break,
                _ => return Err("not a quorum level change"),
            };
            let row = at.row(gap, rows)?;
            let change = i32::try_from(unzigzag(z)).map_err(|_| OVER)?;
            if change == 0 {
                return Err(ZERO_CHANGE);
            }
            at.apply(row, change, &mut levels, &mut cell_sums, max, n_tau)?;
            visitor.change(second, row, change);
        }
        at.check_cell(&cell_sums, max)?;
        visitor.second_end(second);
    }
    Ok(())
}

/// The change of a packed byte `0zzg gggg` by its `zz` (z - 1): `unzigzag(z)` for z = 1..=4,
/// never 0 and always an `i32`, so the packed path skips those tests.
static PACKED_CHANGE: [i32; 4] = [-1, 1, -2, 2];

/// A change that changes nothing (the coder never writes one).
const ZERO_CHANGE: &str = "a quorum level change of 0";
/// A cell with more robots than the run has, by its sum of levels.
const CROWDED: &str = "more robots in a cell than the run has";
/// A level below 0 or above the run's robots, or a change no level can take.
const OVER: &str = "quorum level out of range";

/// Where [`read_levels`] is within a second: the next row a change may name, and the cell
/// whose sum the changes move.
struct SecondAt {
    next: usize,
    cell: usize,
    cell_end: usize,
}

impl SecondAt {
    /// The row `gap` rows after the next, if the coding has it.
    #[inline(always)]
    fn row(&self, gap: usize, rows: usize) -> Result<usize, &'static str> {
        self.next
            .checked_add(gap)
            .filter(|&r| r < rows)
            .ok_or("quorum level change past the last row")
    }

    /// The cell whose changes end here holds at most `max` robots. Checked as each cell's
    /// changes of a second end, not at each change: a robot that moves down may come after
    /// one that moves up.
    #[inline(always)]
    fn check_cell(&self, cell_sums: &[i64], max: i32) -> Result<(), &'static str> {
        match cell_sums.get(self.cell) {
            Some(s) if !(0..=i64::from(max)).contains(s) => Err(CROWDED),
            _ => Ok(()),
        }
    }

    /// Row `row` (from [`SecondAt::row`]) changes by `change`: checks the cell left behind
    /// and the row's new level, then moves both.
    #[inline(always)]
    fn apply(
        &mut self,
        row: usize,
        change: i32,
        levels: &mut [u16],
        cell_sums: &mut [i64],
        max: i32,
        n_tau: usize,
    ) -> Result<(), &'static str> {
        if row >= self.cell_end {
            self.check_cell(cell_sums, max)?;
            self.cell = row / n_tau;
            self.cell_end = (self.cell + 1) * n_tau;
        }
        let Some(level) = levels.get_mut(row) else {
            return Err(OVER);
        };
        let new = i32::from(*level) + change;
        if !(0..=max).contains(&new) {
            return Err(OVER);
        }
        *level = new as u16;
        // At most 65,535 before the second, and a cell's changes (fewer than 2^32) of at
        // most 65,535 each: no overflow.
        if let Some(sum) = cell_sums.get_mut(self.cell) {
            *sum += i64::from(change);
        }
        self.next = row + 1;
        Ok(())
    }
}

/// Codes what [`read_levels`] reads again: the same bytes for any coding a [`LevelCoder`]
/// wrote (each change packed when it fits, every varint as short as it goes).
pub(crate) struct Recoder(pub(crate) LevelCoder);

impl LevelVisitor for Recoder {
    #[inline]
    fn change(&mut self, _second: usize, row: usize, change: i32) {
        self.0.change(row as u32, change);
    }
    fn second_end(&mut self, _second: usize) {
        self.0.end_second();
    }
}

/// Adds level changes into sums second-major (`[second * rows + row]`, the merge's layout
/// while it adds runs: a second's changes land in one stretch).
pub(crate) struct AddingChanges<'s, W: SumWord> {
    pub(crate) sums: &'s mut [W],
    pub(crate) rows: usize,
}

impl<W: SumWord> LevelVisitor for AddingChanges<'_, W> {
    #[inline]
    fn change(&mut self, second: usize, row: usize, change: i32) {
        if let Some(s) = self.sums.get_mut(second * self.rows + row) {
            *s = s.add_change(i64::from(change));
        }
    }
}

/// Seconds turned row-major at a time by [`counts_of_level_changes`]: 64 x 13,923 counts
/// (1.8 MB as u16) for the paper's grid.
const BLOCK_S: usize = 64;

/// The counts' sums ([row * seconds + second]) from summed level changes (second-major, as
/// [`crate::runfile::decode_adding_changes`] adds them): along time the running sums of the
/// changes are the levels' sums, and down each cell from its highest tau their running sums are
/// the counts' sums. All in the width's arithmetic (mod 2^16 or 2^32), hence exact whenever the
/// true sums fit the width. Works a block of seconds at a time, so the second-major sums are
/// read once.
pub fn counts_of_level_changes<W: SumWord>(changes: &[W], shape: LevelShape) -> Vec<W> {
    let (rows, n_tau, seconds) = (
        shape.rows as usize,
        (shape.n_tau as usize).max(1),
        shape.seconds as usize,
    );
    let mut out = vec![W::default(); rows * seconds];
    if rows == 0 || seconds == 0 || changes.len() < rows * seconds {
        return out;
    }
    let mut levels = vec![W::default(); rows];
    let mut block = vec![W::default(); rows * BLOCK_S.min(seconds)];
    for from in (0..seconds).step_by(BLOCK_S) {
        let n = BLOCK_S.min(seconds - from);
        for (k, counts) in block.chunks_exact_mut(rows).take(n).enumerate() {
            let second = &changes[(from + k) * rows..][..rows];
            for (level, &c) in levels.iter_mut().zip(second) {
                *level = level.wrapping_plus(c);
            }
            for (counts, levels) in counts
                .chunks_exact_mut(n_tau)
                .zip(levels.chunks_exact(n_tau))
            {
                let mut running = W::default();
                for (count, &level) in counts.iter_mut().zip(levels).rev() {
                    running = running.wrapping_plus(level);
                    *count = running;
                }
            }
        }
        // Row-major: each row's seconds of the block written in one stretch.
        for (row, out) in out.chunks_exact_mut(seconds).enumerate() {
            for (k, o) in out[from..from + n].iter_mut().enumerate() {
                *o = block[k * rows + row];
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A paper-like shape's counts: every (cell, second) a cell's robots spread over its
    /// levels, moving now and then, so the counts fall with tau.
    fn draw_counts(next: &mut impl FnMut() -> u64, shape: LevelShape, robots: u16) -> Vec<u16> {
        let (rows, n_tau, seconds) = (
            shape.rows as usize,
            shape.n_tau as usize,
            shape.seconds as usize,
        );
        let mut counts = vec![0u16; rows * seconds];
        for cell in 0..rows / n_tau.max(1) {
            // Each robot's level, or none (n_tau).
            let mut at: Vec<usize> = (0..robots)
                .map(|_| (next() as usize) % (n_tau + 1))
                .collect();
            for s in 0..seconds {
                for a in at.iter_mut() {
                    if next().is_multiple_of(8) {
                        *a = (next() as usize) % (n_tau + 1);
                    }
                }
                for j in 0..n_tau {
                    let c = at.iter().filter(|&&a| a < n_tau && a >= j).count();
                    counts[(cell * n_tau + j) * seconds + s] = c as u16;
                }
            }
        }
        counts
    }

    /// Counts coded as levels read back as the counts, also added into sums; the changes added
    /// second-major turn into the counts' sums.
    #[test]
    fn levels_read_back_as_the_counts() {
        let mut next = crate::test_draws::xorshift64(0x001e_7e15);
        for (cells, n_tau, seconds, robots) in [
            (0u32, 1u32, 5u32, 3u16),
            (1, 1, 1, 1),
            (1, 3, 7, 4),
            (5, 4, 70, 40),
            (3, 51, 130, 100),
        ] {
            let shape = LevelShape {
                rows: cells * n_tau,
                n_tau,
                seconds,
            };
            let counts = draw_counts(&mut next, shape, robots);
            let q = QuorumLevels::from_counts(&counts, shape);
            let json = serde_json::to_string(&q).unwrap();
            let back: QuorumLevels = serde_json::from_str(&json).unwrap();
            assert_eq!(back, q);
            assert_eq!(q.counts(), counts, "{shape:?}");
            let mut sums: Vec<u32> = (0..counts.len() as u32).collect();
            q.add_counts_into(&mut sums);
            for (i, (&s, &c)) in sums.iter().zip(&counts).enumerate() {
                assert_eq!(s, i as u32 + u32::from(c));
            }
            // Two runs' changes summed second-major: their counts' sums.
            let other = draw_counts(&mut next, shape, robots);
            let mut changes = vec![0u16; counts.len()];
            for q in [&q, &QuorumLevels::from_counts(&other, shape)] {
                let mut adding = AddingChanges {
                    sums: &mut changes,
                    rows: shape.rows as usize,
                };
                read_levels(&mut q.coded(), shape, robots, &mut adding).unwrap();
            }
            let want: Vec<u16> = counts.iter().zip(&other).map(|(a, b)| a + b).collect();
            assert_eq!(counts_of_level_changes(&changes, shape), want, "{shape:?}");
        }
    }

    /// Any bytes read as a coding of any shape give a coding or an error, never a panic:
    /// random bytes with the end of a second sprinkled in, and good codings with a byte
    /// changed. What reads without error also deserialises and gives counts.
    #[test]
    fn any_bytes_read_without_panic() {
        let mut next = crate::test_draws::xorshift64(0xbad_b17e5);
        for _ in 0..3000 {
            let n_tau = 1 + (next() % 4) as u32;
            let shape = LevelShape {
                rows: n_tau * (next() % 4) as u32,
                n_tau,
                seconds: (next() % 6) as u32,
            };
            let mut bytes: Vec<u8> = if next().is_multiple_of(2) {
                let counts = draw_counts(&mut next, shape, 3);
                QuorumLevels::from_counts(&counts, shape).coded().to_vec()
            } else {
                (0..next() % 24)
                    .map(|_| {
                        if next().is_multiple_of(3) {
                            END
                        } else {
                            next() as u8
                        }
                    })
                    .collect()
            };
            if let Some(b) = bytes.first_mut() {
                *b ^= (next() % 256) as u8;
            }
            let mut rest = bytes.as_slice();
            if read_levels(&mut rest, shape, 3, &mut NoVisitor).is_ok() && rest.is_empty() {
                let q = QuorumLevels::from_coded(shape, bytes.clone());
                assert_eq!(q.counts().len(), shape.len());
            }
        }
    }

    /// A coding that is not exactly its shape's, or whose levels leave 0..=max, is refused:
    /// truncated, a second too many, a row past the last, a change of 0, a level below 0, a
    /// level or a cell above the robots, a byte that starts no change.
    #[test]
    fn bad_codings_are_refused() {
        let shape = LevelShape {
            rows: 4,
            n_tau: 2,
            seconds: 2,
        };
        let read = |coded: &[u8], max: u16| {
            let mut rest = coded;
            read_levels(&mut rest, shape, max, &mut NoVisitor)?;
            if rest.is_empty() {
                Ok(())
            } else {
                Err("bytes after")
            }
        };
        // Row 1 +1 (z 2: 0b001_00001), row 3 +2 (gap 1, z 4: 0b011_00001); then row 1 -1.
        let good = [0x21, 0x61, END, 0x01, END];
        assert_eq!(read(&good, 3), Ok(()));
        assert!(read(&good[..4], 3).is_err());
        assert!(read(&[0x21, 0x61, END, 0x01, END, END], 3).is_err());
        // Past the last row; a change of 0 (escaped); row 0 below 0.
        assert!(read(&[0x24, END, END], 3).is_err());
        assert!(read(&[ESCAPE, 0, 0, END, END], 3).is_err());
        assert!(read(&[0x00, END, END], 3).is_err());
        // A level above the robots; a cell above them though each level fits.
        assert!(read(&[0x61, END, END], 1).is_err());
        assert!(read(&[0x20, 0x20, END, END], 1).is_err());
        assert_eq!(read(&[0x20, 0x20, END, END], 2), Ok(()));
        assert!(read(&[0x82, END, END], 3).is_err());
        assert!(read(&[0xff, END, END], 3).is_err());
        // Escaped changes read as packed ones; rows that are not whole cells are refused.
        assert_eq!(
            read(&[ESCAPE, 1, 2, ESCAPE, 1, 4, END, 0x01, END], 3),
            Ok(())
        );
        let not_whole = LevelShape {
            rows: 3,
            n_tau: 2,
            seconds: 1,
        };
        assert!(read_levels(&mut &[END][..], not_whole, 3, &mut NoVisitor).is_err());
    }

    /// A coding's bytes handed over at most `limits[call % len]` at a time by `at_hand`
    /// (0: none, so every byte goes through `byte`).
    struct Trickle<'a> {
        rest: &'a [u8],
        limits: Vec<usize>,
        calls: usize,
    }

    impl CodedBytes for Trickle<'_> {
        fn byte(&mut self) -> Result<u8, &'static str> {
            self.rest.byte()
        }
        fn varint(&mut self) -> Result<u64, &'static str> {
            self.rest.varint()
        }
        fn at_hand(&self) -> &[u8] {
            let limit = self.limits[self.calls % self.limits.len()];
            &self.rest[..limit.min(self.rest.len())]
        }
        fn consume(&mut self, n: usize) {
            self.calls += 1;
            self.rest.consume(n);
        }
    }

    /// Every change read, in order.
    #[derive(Default, PartialEq, Debug)]
    struct Record(Vec<(usize, usize, i32)>);

    impl LevelVisitor for Record {
        fn change(&mut self, second: usize, row: usize, change: i32) {
            self.0.push((second, row, change));
        }
    }

    /// The changes read from the bytes at hand are those read a byte at a time, with the same
    /// error, or the same bytes left after the coding, however the bytes come in: good codings
    /// (with escapes, some of several bytes), the same with bytes changed, and random bytes
    /// rich in escapes. Every outcome, success and each error, comes up.
    #[test]
    fn the_bytes_at_hand_read_as_one_at_a_time() {
        let mut next = crate::test_draws::xorshift64(0x0a7_4a2d);
        let mut errors = std::collections::BTreeSet::new();
        for _ in 0..4000 {
            let n_tau = 1 + (next() % 5) as u32;
            let shape = LevelShape {
                rows: n_tau * (next() % 12) as u32,
                n_tau,
                seconds: 1 + (next() % 6) as u32,
            };
            let robots = 1 + (next() % 90) as u16;
            let mut bytes: Vec<u8> = if next().is_multiple_of(4) {
                (0..next() % 40)
                    .map(|_| match next() % 6 {
                        0 => END,
                        1 => ESCAPE,
                        2 => (next() % 8) as u8,
                        3 => 0x80 | (next() % 4) as u8,
                        _ => next() as u8,
                    })
                    .collect()
            } else {
                let counts = draw_counts(&mut next, shape, robots);
                QuorumLevels::from_counts(&counts, shape).coded().to_vec()
            };
            for _ in 0..next() % 3 {
                if !bytes.is_empty() {
                    let at = (next() as usize) % bytes.len();
                    bytes[at] = match next() % 3 {
                        0 => ESCAPE,
                        1 => (next() % 130) as u8,
                        _ => next() as u8,
                    };
                }
            }
            let max = if next().is_multiple_of(3) { 2 } else { robots };
            let mut plain = Record::default();
            let mut one_by_one = Trickle {
                rest: &bytes,
                limits: vec![0],
                calls: 0,
            };
            let want = read_levels(&mut one_by_one, shape, max, &mut plain);
            let limits = (0..1 + next() % 4).map(|_| (next() % 9) as usize).collect();
            let mut at_hand = Record::default();
            let mut trickle = Trickle {
                rest: &bytes,
                limits,
                calls: 0,
            };
            let got = read_levels(&mut trickle, shape, max, &mut at_hand);
            assert_eq!(got, want, "{bytes:?} {shape:?}");
            assert_eq!(at_hand, plain, "{bytes:?} {shape:?}");
            if want.is_ok() {
                assert_eq!(trickle.rest.len(), one_by_one.rest.len(), "{bytes:?}");
            }
            let mut whole = bytes.as_slice();
            assert_eq!(read_levels(&mut whole, shape, max, &mut NoVisitor), want);
            errors.insert(want.err());
        }
        let every = [
            None,
            Some(ZERO_CHANGE),
            Some(CROWDED),
            Some("not a quorum level change"),
            Some("quorum level change past the last row"),
            Some(OVER),
            Some("quorum levels truncated"),
            Some("varint longer than 64 bits"),
        ];
        assert_eq!(errors, every.into_iter().collect(), "{errors:?}");
    }
}
