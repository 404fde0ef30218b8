//! A run's per-second quorum counts as their changes, coded while the run goes, so that no run
//! holds its counts whole (12.5 M for the paper's grid, 25 MB as u16, against 2-4 MB coded).
//!
//! The coding, which a run file's body holds as it is: the counts row after row (one
//! (configuration, G, tau) over the run's seconds, from a count of 0 before the first), each row
//! as its changes in order. A change is the number `r` of seconds before it that repeat the
//! count in force, and the zigzag difference `z` of its count from that one:
//! - one byte `0rrr zzzz` when `r <= 7` and `z <= 15` (95 % of the paper grid's changes),
//! - else the byte `0x80` and `r`, `z` as LEB128 varints.
//!
//! A row ending in repeats ends with `0x80` and their number. The other bytes (0x81-0xff)
//! never start a change. The same counts always give the same bytes. Packing the short
//! changes nearly halves the coded bytes against two varints a change (3.7 MB instead of
//! 6.7 MB for an hd100 run), and zstd, whose time goes with its input as these bytes hardly
//! repeat, writes a run file in half the time and 5-13 % smaller.

use serde::{Deserialize, Serialize};

use super::sums::SumWord;
use super::transpose::{prefetch_rows, transpose_rows};
use crate::spare;
use crate::varint::{put_varint, read_varint, unzigzag, zigzag};

/// Every (configuration, G, tau) row of a run's per-second counts, coded as their changes (see
/// the module). Invariant: `coded` is a complete coding of `len` counts in rows of `row_len`
/// (the last row may be shorter); deserialising checks it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "UncheckedChanges")]
pub struct QuorumChanges {
    len: u64,
    row_len: u32,
    coded: Vec<u8>,
}

/// [`QuorumChanges`] as serialised, before its coding is checked.
#[derive(Deserialize)]
struct UncheckedChanges {
    len: u64,
    row_len: u32,
    coded: Vec<u8>,
}

impl TryFrom<UncheckedChanges> for QuorumChanges {
    type Error = &'static str;
    fn try_from(u: UncheckedChanges) -> Result<Self, Self::Error> {
        let len = usize::try_from(u.len).map_err(|_| "too many quorum counts")?;
        if u.row_len == 0 {
            return Err("quorum count rows of no second");
        }
        runs_of(&u.coded, len, u.row_len as usize, |_, _, _| {})?;
        Ok(QuorumChanges {
            len: u.len,
            row_len: u.row_len,
            coded: u.coded,
        })
    }
}

impl QuorumChanges {
    /// `counts` in rows of `row_len` seconds (at least 1; the last row may be shorter).
    pub fn from_counts(counts: &[u16], row_len: usize) -> Self {
        let row_len = row_len.max(1);
        let mut coded = Vec::with_capacity(counts.len() / 4);
        for row in counts.chunks(row_len) {
            let mut coder = RowCoder::default();
            for_each_change(0, row, |i, c| coder.change(&mut coded, i as u32, c));
            coder.end(&mut coded, row.len() as u32);
        }
        QuorumChanges {
            len: counts.len() as u64,
            row_len: row_len as u32,
            coded,
        }
    }

    /// A coding read by [`read_coding`] with a [`Recoder`], hence complete (the invariant).
    pub(crate) fn from_coded(len: usize, row_len: usize, coded: Vec<u8>) -> Self {
        QuorumChanges {
            len: len as u64,
            row_len: row_len.max(1) as u32,
            coded,
        }
    }

    /// How many counts (rows x seconds).
    pub fn len(&self) -> usize {
        self.len as usize
    }

    /// No counts at all.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Counts per row (the run's seconds, at least 1).
    pub fn row_len(&self) -> usize {
        self.row_len as usize
    }

    /// The coded rows (see the module).
    pub fn coded(&self) -> &[u8] {
        &self.coded
    }

    /// The counts: [row * row_len + second].
    pub fn counts(&self) -> Vec<u16> {
        let mut counts = vec![0; self.len()];
        self.for_each_run(|at, end, count| counts[at..end].fill(count));
        counts
    }

    /// Adds every count into `sums` (the layout of [`QuorumChanges::counts`]; extra sums are
    /// left alone, missing ones ignored).
    pub fn add_into<W: SumWord>(&self, sums: &mut [W]) {
        self.for_each_run(|at, end, count| {
            if let Some(s) = sums.get_mut(at..end) {
                s.iter_mut().for_each(|s| *s = s.add_count(count));
            }
        });
    }

    /// The coded bytes, for a later run to code into ([`super::recycle`]).
    pub(crate) fn into_coded(self) -> Vec<u8> {
        self.coded
    }

    /// `each(at, end, count)` for every stretch of equal counts, in order.
    fn for_each_run(&self, each: impl FnMut(usize, usize, u16)) {
        // The invariant holds, so the coding is complete.
        let _ = runs_of(&self.coded, self.len(), self.row_len(), each);
    }
}

/// Starts a change, or a row's last repeats, coded as varints (see the module).
pub(crate) const ESCAPE: u8 = 0x80;

/// Where [`read_coding`] reads a coding's bytes from.
pub(crate) trait CodedBytes {
    /// The next byte.
    fn byte(&mut self) -> Result<u8, &'static str>;
    /// The next LEB128 varint.
    fn varint(&mut self) -> Result<u64, &'static str>;
}

impl CodedBytes for &[u8] {
    #[inline]
    fn byte(&mut self) -> Result<u8, &'static str> {
        let (&byte, rest) = self.split_first().ok_or("quorum changes truncated")?;
        *self = rest;
        Ok(byte)
    }

    #[inline]
    fn varint(&mut self) -> Result<u64, &'static str> {
        read_varint(|| self.byte(), "varint longer than 64 bits")
    }
}

/// What [`read_coding`] finds in a coding, in order; seconds count from their row's start.
pub(crate) trait CodingVisitor {
    /// A row of `len` seconds begins, at count `start` of the whole (row-major) counts; an
    /// error stops the reading.
    fn row(&mut self, _start: usize, _len: usize) -> Result<(), &'static str> {
        Ok(())
    }
    /// Seconds `at..end` (never empty) repeat `count`, the count in force.
    fn repeats(&mut self, _at: usize, _end: usize, _count: u16) {}
    /// At second `at` the count becomes `count`, `change` from the second before's.
    fn change(&mut self, at: usize, count: u16, change: i64);
    /// The row's `len` seconds are all read.
    fn row_end(&mut self, _len: usize) {}
}

/// Reads `len` counts coded in rows of `row_len` (see the module) from `bytes`, telling
/// `visitor` what it finds; an error if they are not such a coding, or if a count exceeds
/// `max_count` (a run's robots: sums sized for runs x N rely on it). Bytes after the coding are
/// the caller's to check. The one reader of the coding: a run's own ([`QuorumChanges`]) and a
/// run file's body, streamed ([`crate::runfile`]).
#[inline]
pub(crate) fn read_coding(
    bytes: &mut impl CodedBytes,
    len: usize,
    row_len: usize,
    max_count: u16,
    visitor: &mut impl CodingVisitor,
) -> Result<(), &'static str> {
    for start in (0..len).step_by(row_len.max(1)) {
        let row = row_len.min(len - start);
        visitor.row(start, row)?;
        let (mut at, mut count) = (0usize, 0u16);
        while at < row {
            // The repeats, and the change's zigzag difference if it came packed with them.
            let first = bytes.byte()?;
            let (repeats, packed) = match first {
                0..ESCAPE => (u64::from(first >> 4), Some(u64::from(first & 0x0f))),
                ESCAPE => (bytes.varint()?, None),
                _ => return Err("not a quorum change"),
            };
            let end = usize::try_from(repeats)
                .ok()
                .and_then(|k| at.checked_add(k))
                .filter(|&e| e < row || (e == row && packed.is_none()))
                .ok_or("quorum counts run past their row")?;
            if end > at {
                visitor.repeats(at, end, count);
            }
            at = end;
            if at == row {
                break;
            }
            let change = unzigzag(match packed {
                Some(z) => z,
                None => bytes.varint()?,
            });
            count = i64::from(count)
                .checked_add(change)
                .and_then(|c| u16::try_from(c).ok())
                .ok_or("quorum count out of range")?;
            if count > max_count {
                return Err("quorum count above the run's robots");
            }
            visitor.change(at, count, change);
            at += 1;
        }
        visitor.row_end(row);
    }
    Ok(())
}

/// Re-codes what [`read_coding`] reads into `coded`: the same bytes for any coding this
/// module wrote (each change packed when it fits, every varint as short as it goes).
#[derive(Default)]
pub(crate) struct Recoder {
    pub(crate) coded: Vec<u8>,
    row: RowCoder,
}

impl CodingVisitor for Recoder {
    fn row(&mut self, _start: usize, _len: usize) -> Result<(), &'static str> {
        self.row = RowCoder::default();
        Ok(())
    }
    fn change(&mut self, at: usize, count: u16, _change: i64) {
        self.row.change(&mut self.coded, at as u32, count);
    }
    fn row_end(&mut self, len: usize) {
        self.row.end(&mut self.coded, len as u32);
    }
}

/// Reads `len` counts coded in rows of `row_len`, calling `each(at, end, count)` for every
/// stretch `at..end` of equal counts; an error if the bytes are not exactly such a coding.
fn runs_of(
    coded: &[u8],
    len: usize,
    row_len: usize,
    each: impl FnMut(usize, usize, u16),
) -> Result<(), &'static str> {
    /// `each` over whole-count positions.
    struct Runs<F> {
        start: usize,
        each: F,
    }
    impl<F: FnMut(usize, usize, u16)> CodingVisitor for Runs<F> {
        fn row(&mut self, start: usize, _len: usize) -> Result<(), &'static str> {
            self.start = start;
            Ok(())
        }
        fn repeats(&mut self, at: usize, end: usize, count: u16) {
            (self.each)(self.start + at, self.start + end, count);
        }
        fn change(&mut self, at: usize, count: u16, _change: i64) {
            (self.each)(self.start + at, self.start + at + 1, count);
        }
    }
    let mut rest = coded;
    let mut runs = Runs { start: 0, each };
    read_coding(&mut rest, len, row_len, u16::MAX, &mut runs)?;
    if rest.is_empty() {
        Ok(())
    } else {
        Err("bytes after the quorum changes")
    }
}

/// One row's coding state: the count in force and the first second that repeats it uncoded.
#[derive(Clone, Copy, Default)]
struct RowCoder {
    count: u16,
    unchanged_from: u32,
}

impl RowCoder {
    /// The row's count becomes `c` at second `s` (0-based, after those already coded).
    #[inline]
    fn change(&mut self, coded: &mut Vec<u8>, s: u32, c: u16) {
        let repeats = s - self.unchanged_from;
        let z = zigzag(i64::from(c) - i64::from(self.count));
        if repeats <= 7 && z <= 15 {
            coded.push(((repeats as u8) << 4) | z as u8);
        } else {
            coded.push(ESCAPE);
            put_varint(coded, u64::from(repeats));
            put_varint(coded, z);
        }
        (self.count, self.unchanged_from) = (c, s + 1);
    }

    /// Ends a row of `row_len` seconds: the repeats since the last change, if any.
    fn end(&self, coded: &mut Vec<u8>, row_len: u32) {
        if row_len > self.unchanged_from {
            coded.push(ESCAPE);
            put_varint(coded, u64::from(row_len - self.unchanged_from));
        }
    }
}

/// Rows turned row-major at a time by [`ChangeCoder::add_block`]: 64 rows of 64 seconds are
/// 8 KB, which stay in the L1 cache between the transpose and the scan.
const TILE_ROWS: usize = 64;

/// Codes a run's counts a block of seconds at a time, in the order the run makes them
/// (second-major): each block's changes are coded row by row at once, and [`ChangeCoder::finish`]
/// puts each row's parts together.
pub(crate) struct ChangeCoder {
    rows: usize,
    duration: usize,
    /// Seconds added so far.
    seconds: usize,
    /// Per row.
    row_coders: Vec<RowCoder>,
    /// Each block's coded changes, its rows in order, the blocks in order.
    coded: Vec<u8>,
    /// [block * rows + row]: where that row's part of `coded` ends.
    ends: Vec<usize>,
    /// Rows of the block being coded, row-major.
    tile: Vec<u16>,
}

impl ChangeCoder {
    /// For `rows` rows of `duration` seconds, to be added in blocks of `block_s` seconds (the
    /// last may be shorter). It reserves what a run's changes take unless more than about half
    /// the counts change every second (2 bytes a count, the size of the counts themselves), so
    /// that a run allocates as much whatever its length; pages never written take no memory.
    pub(crate) fn new(rows: usize, duration: usize, block_s: usize) -> Self {
        let mut coded = spare::BLOCK_CHANGES.take(0, true);
        coded.reserve(2 * rows * duration);
        let mut ends = spare::BLOCK_ENDS.take(0, true);
        ends.reserve(rows * duration.div_ceil(block_s.max(1)));
        ChangeCoder {
            rows,
            duration,
            seconds: 0,
            row_coders: vec![RowCoder::default(); rows],
            coded,
            ends,
            tile: Vec::with_capacity(TILE_ROWS * block_s.min(duration)),
        }
    }

    /// The next `block.len() / rows` seconds, second-major ([s * rows + row]). Seconds past the
    /// duration are dropped.
    pub(crate) fn add_block(&mut self, block: &[u16]) {
        if self.rows == 0 {
            return;
        }
        let seconds = (block.len() / self.rows).min(self.duration - self.seconds);
        if seconds == 0 {
            return;
        }
        let block = &block[..seconds * self.rows];
        let ChangeCoder {
            rows,
            seconds: base,
            row_coders,
            coded,
            ends,
            tile,
            ..
        } = self;
        tile.resize(TILE_ROWS * seconds, 0);
        for first in (0..*rows).step_by(TILE_ROWS) {
            let group = first..(*rows).min(first + TILE_ROWS);
            // The next group's counts are on their way while this one is coded.
            let next = group.end..(*rows).min(group.end + TILE_ROWS);
            prefetch_rows(block, *rows, next);
            transpose_rows(block, *rows, group.clone(), tile);
            for (row, coder) in tile.chunks_exact(seconds).zip(&mut row_coders[group]) {
                let before = coder.count;
                for_each_change(before, row, |k, c| {
                    coder.change(coded, (*base + k) as u32, c);
                });
                ends.push(coded.len());
            }
        }
        self.seconds += seconds;
    }

    /// The coded counts; seconds never added count 0 (a run that stopped early).
    pub(crate) fn finish(self) -> QuorumChanges {
        let (rows, duration) = (self.rows, self.duration);
        let blocks = self.ends.len().checked_div(rows).unwrap_or(0);
        let mut out = spare::RUN_CHANGES.take(0, true);
        // Each row's end: an early stop's change to 0 (at most 1 + 5 + 3 bytes) and its
        // repeats (1 + 5); and an eighth more, so that a recycled buffer seldom has to grow for
        // the next run, which may code a few more changes.
        let need = self.coded.len() + 15 * rows;
        if out.capacity() < need {
            out.reserve_exact(need + need / 8);
        }
        if duration > 0 {
            for (row, coder) in self.row_coders.iter().enumerate() {
                for b in 0..blocks {
                    let at = b * rows + row;
                    let start = at.checked_sub(1).map_or(0, |p| self.ends[p]);
                    out.extend_from_slice(&self.coded[start..self.ends[at]]);
                }
                let mut coder = *coder;
                if self.seconds < duration && coder.count != 0 {
                    coder.change(&mut out, self.seconds as u32, 0);
                }
                coder.end(&mut out, duration as u32);
            }
        }
        spare::BLOCK_CHANGES.give(self.coded);
        spare::BLOCK_ENDS.give(self.ends);
        QuorumChanges {
            len: (rows * duration) as u64,
            row_len: duration.max(1) as u32,
            coded: out,
        }
    }
}

/// Calls `each(i, row[i])` for every `i` whose count differs from the one before it (the
/// first from `before`), in order. Most counts repeat the last second's (73-88 % in the
/// paper's grid), so on x86-64 eight are compared with their predecessors at a time and only
/// the changes are visited.
#[inline]
fn for_each_change(before: u16, row: &[u16], mut each: impl FnMut(usize, u16)) {
    let Some(&first) = row.first() else {
        return;
    };
    if first != before {
        each(0, first);
    }
    #[cfg(target_arch = "x86_64")]
    let scanned = changes_eight_at_a_time(row, &mut each);
    #[cfg(not(target_arch = "x86_64"))]
    let scanned = 1;
    for k in scanned..row.len() {
        if row[k] != row[k - 1] {
            each(k, row[k]);
        }
    }
}

/// [`for_each_change`] over counts `1..` in steps of eight with SSE2; returns where the steps
/// stopped (the last partial step's counts are left to the caller).
#[cfg(target_arch = "x86_64")]
#[inline]
fn changes_eight_at_a_time(row: &[u16], each: &mut impl FnMut(usize, u16)) -> usize {
    use core::arch::x86_64::*;
    let mut i = 1;
    while i + 8 <= row.len() {
        let (now, before) = (&row[i..i + 8], &row[i - 1..i + 7]);
        // SAFETY: `now` and `before` hold the 8 u16 (16 bytes) each load reads, and the
        // compare and mask are register-only SSE2, which every x86-64 processor has.
        let same = unsafe {
            let now = _mm_loadu_si128(now.as_ptr().cast());
            let before = _mm_loadu_si128(before.as_ptr().cast());
            _mm_movemask_epi8(_mm_cmpeq_epi16(now, before)) as u32
        };
        // Two mask bits a count: the low one of each that differs.
        let mut changed = !same & 0x5555;
        while changed != 0 {
            let k = i + (changed.trailing_zeros() / 2) as usize;
            each(k, row[k]);
            changed &= changed - 1;
        }
        i += 8;
    }
    i
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One row coded count by count, as the module says: the repeats, then the difference of
    /// the next count that differs, in one byte when both are small.
    fn row_count_by_count(counts: &[u16], b: &mut Vec<u8>) {
        let (mut prev, mut repeats) = (0u16, 0u64);
        for &c in counts {
            if c == prev {
                repeats += 1;
                continue;
            }
            let z = zigzag(i64::from(c) - i64::from(prev));
            if repeats < 8 && z < 16 {
                b.push((repeats * 16 + z) as u8);
            } else {
                b.push(0x80);
                put_varint(b, repeats);
                put_varint(b, z);
            }
            (prev, repeats) = (c, 0);
        }
        if repeats > 0 {
            b.push(0x80);
            put_varint(b, repeats);
        }
    }

    /// `rows x seconds` counts, each row starting at 0 or not, changing with probability
    /// `change_per_256` / 256 a second to 0, 65,535 (the widest differences) or anything.
    fn draw_counts(next: &mut impl FnMut() -> u64, len: usize, change_per_256: u64) -> Vec<u16> {
        let mut c = if next() & 1 == 0 { 0 } else { next() as u16 };
        (0..len)
            .map(|_| {
                if next() % 256 < change_per_256 {
                    c = match next() % 4 {
                        0 => 0,
                        1 => u16::MAX,
                        _ => next() as u16,
                    };
                }
                c
            })
            .collect()
    }

    /// The change scan codes every row as the count-by-count loop did: rows of every length
    /// around the 8-count steps, changes dense and sparse, at the ends and not; and the coding
    /// reads back as the counts.
    #[test]
    fn rows_code_as_count_by_count() {
        let mut next = crate::test_draws::xorshift64(0x9e37_79b9_7f4a_7c15);
        for len in 0..=70usize {
            for change_per_256 in [0u64, 8, 64, 160, 256] {
                for _ in 0..40 {
                    let row = draw_counts(&mut next, len, change_per_256);
                    let mut want = Vec::new();
                    row_count_by_count(&row, &mut want);
                    let q = QuorumChanges::from_counts(&row, len);
                    assert_eq!(q.coded(), want, "{row:?}");
                    assert_eq!(q.counts(), row);
                }
            }
        }
    }

    /// Coded a block of seconds at a time while a run goes, the counts come out as coded whole:
    /// rows on and off the 64-row groups and the 8 x 8 tiles, blocks of one second, of a few and
    /// of 64, a last block cut short, and runs that stop early (their later seconds count 0).
    #[test]
    fn blocks_code_as_the_whole_run() {
        let mut next = crate::test_draws::xorshift64(0x51f1_5eed);
        for rows in [0usize, 1, 7, 63, 64, 65, 130] {
            for duration in [0usize, 1, 5, 64, 65, 200] {
                for block_s in [1usize, 7, 64] {
                    for reached in [duration, duration / 2, 0] {
                        let change_per_256 = [0, 16, 200][(next() % 3) as usize];
                        // [row * duration + s], zero from `reached` on.
                        let mut counts = Vec::with_capacity(rows * duration);
                        for _ in 0..rows {
                            let mut row = draw_counts(&mut next, duration, change_per_256);
                            row[reached..].fill(0);
                            counts.extend(row);
                        }
                        let mut coder = ChangeCoder::new(rows, duration, block_s);
                        let mut s = 0;
                        while s < reached {
                            let n = block_s.min(reached - s);
                            let block: Vec<u16> = (s..s + n)
                                .flat_map(|k| (0..rows).map(move |r| (r, k)))
                                .map(|(r, k)| counts[r * duration + k])
                                .collect();
                            coder.add_block(&block);
                            s += n;
                        }
                        let got = coder.finish();
                        let want = QuorumChanges::from_counts(&counts, duration);
                        let shape = format!("{rows} rows, {duration} s by {block_s}, {reached}");
                        assert_eq!(got, want, "{shape}");
                        assert_eq!(got.counts(), counts, "{shape}");
                    }
                }
            }
        }
    }

    /// `add_into` adds what `counts` reads.
    #[test]
    fn adding_adds_the_counts() {
        let mut next = crate::test_draws::xorshift64(77);
        let counts = draw_counts(&mut next, 3 * 50, 40);
        let q = QuorumChanges::from_counts(&counts, 50);
        let mut sums: Vec<u32> = (0..150).collect();
        q.add_into(&mut sums);
        let want: Vec<u32> = (0..150)
            .map(|i| i + u32::from(counts[i as usize]))
            .collect();
        assert_eq!(sums, want);
    }

    /// A coding that is not exactly `len` counts in rows of `row_len` is refused when it is
    /// deserialised: truncated, running past its row (packed or not), a count out of range,
    /// bytes left over, a byte that starts no change, rows of no second.
    #[test]
    fn bad_codings_do_not_deserialise() {
        let good = QuorumChanges::from_counts(&[0, 3, 3, 9, 9, 9, 1, 0], 4);
        let json = serde_json::to_string(&good).unwrap();
        let back: QuorumChanges = serde_json::from_str(&json).unwrap();
        assert_eq!(back, good);
        let with = |len: u64, row_len: u32, coded: &[u8]| {
            serde_json::from_value::<QuorumChanges>(serde_json::json!({
                "len": len, "row_len": row_len, "coded": coded,
            }))
        };
        assert!(with(8, 4, good.coded()).is_ok());
        assert!(with(8, 4, &good.coded()[..good.coded().len() - 1]).is_err());
        assert!(with(9, 4, good.coded()).is_err());
        assert!(with(7, 4, good.coded()).is_err());
        assert!(with(8, 0, good.coded()).is_err());
        // Six repeats in a row of four; a fall below 0; one byte too many; an endless varint.
        assert!(with(4, 4, &[0x80, 6]).is_err());
        assert!(with(4, 4, &[0x01, 0x80, 3]).is_err());
        assert!(with(4, 4, &[0x80, 4, 0]).is_err());
        assert!(with(
            4,
            4,
            &[0x80, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x01]
        )
        .is_err());
        assert!(with(4, 4, &[0x80, 4]).is_ok());
        // Packed: three repeats and a rise of 1 end a row of four; four repeats and a change
        // run past it; an escaped change is read as one.
        assert!(with(4, 4, &[0x32]).is_ok());
        assert!(with(4, 4, &[0x42]).is_err());
        assert!(with(4, 4, &[0x80, 3, 2]).is_ok());
        // Bytes that start no change.
        assert!(with(4, 4, &[0x81]).is_err());
        assert!(with(4, 4, &[0xff, 4]).is_err());
    }
}
