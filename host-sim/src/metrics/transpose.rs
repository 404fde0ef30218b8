//! A group of rows of the accumulator's block of seconds (second-major: every count of second
//! `t`, then of `t + 1`) turned row-major (every second of one count's row, then the next
//! row's), for the run's change coding ([`super::quorum_changes`]), in 8 x 8 tiles of u16: eight
//! 16-byte loads, three rounds of unpacks and eight 16-byte stores where SSE2 is (every
//! x86-64), instead of a load and a store per count. The counts are only moved, never changed,
//! so every platform gets the same result.

use core::ops::Range;

/// Counts per tile side: one 16-byte register of u16.
const TILE: usize = 8;

/// `out[(r - rs.start) * seconds + k] = src[k * rows + r]` for every row `r` in `rs` and second
/// `k < seconds = src.len() / rows`. Panics if `rs` goes past `rows` or `out` is too short for
/// that, as indexing does.
pub(crate) fn transpose_rows(src: &[u16], rows: usize, rs: Range<usize>, out: &mut [u16]) {
    if rows == 0 {
        return;
    }
    let seconds = src.len() / rows;
    let seconds_tiled = seconds / TILE * TILE;
    let mut r = rs.start;
    while r + TILE <= rs.end {
        let at = (r - rs.start) * seconds;
        for k in (0..seconds_tiled).step_by(TILE) {
            tile(src, rows, r, k, &mut out[at..], seconds);
        }
        plain(
            src,
            rows,
            r..r + TILE,
            seconds_tiled..seconds,
            &mut out[at..],
        );
        r += TILE;
    }
    let at = (r - rs.start) * seconds;
    plain(src, rows, r..rs.end, 0..seconds, &mut out[at..]);
}

/// Asks the cache for the counts [`transpose_rows`]`(src, rows, rs, ..)` reads: for every
/// second, rows `rs` of it, one second's counts apart (27.8 KB in the paper's grid). No
/// hardware prefetcher follows 64 streams that far apart, and the block has left the L2 cache
/// since those seconds were written, so the transposes waited on each line (perf: about half
/// of `add_block`'s samples in hd25's bank). Reads and changes nothing.
pub(crate) fn prefetch_rows(src: &[u16], rows: usize, rs: Range<usize>) {
    #[cfg(target_arch = "x86_64")]
    {
        if rows == 0 || rs.is_empty() || rs.end > rows {
            return;
        }
        let ask = |c: &u16| {
            // SAFETY: a prefetch is a hint: it reads no value, writes nothing and cannot fault;
            // `c` is a count of `src` besides. SSE is part of x86-64.
            unsafe {
                use core::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
                _mm_prefetch::<_MM_HINT_T0>((c as *const u16).cast());
            }
        };
        for second in src.chunks_exact(rows) {
            let counts = &second[rs.clone()];
            // One every 64 bytes, and the last: every line the counts touch.
            counts.iter().step_by(32).for_each(ask);
            if let Some(last) = counts.last() {
                ask(last);
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (src, rows, rs);
}

/// [`transpose_rows`] count by count over rows `rs` (written from `out`'s start) and seconds
/// `ks`: the edges the tiles leave, and the tiles themselves without SSE2.
fn plain(src: &[u16], rows: usize, rs: Range<usize>, ks: Range<usize>, out: &mut [u16]) {
    let seconds = src.len() / rows;
    for (i, r) in rs.enumerate() {
        for k in ks.clone() {
            out[i * seconds + k] = src[k * rows + r];
        }
    }
}

/// Rows `r..r + 8` of seconds `k..k + 8`, written from `out`'s start in rows of `stride`.
#[inline]
fn tile(src: &[u16], rows: usize, r: usize, k: usize, out: &mut [u16], stride: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use core::arch::x86_64::*;
        // Second k + j's counts of rows r..r + 8.
        let a: [__m128i; TILE] = core::array::from_fn(|j| {
            let s = &src[(k + j) * rows + r..][..TILE];
            // SAFETY: `s` holds the 8 u16 (16 bytes) read; SSE2 is part of x86-64.
            unsafe { _mm_loadu_si128(s.as_ptr().cast()) }
        });
        // SAFETY: register-only SSE2 operations, which every x86-64 processor has.
        let rows_out = unsafe {
            // Pairs of seconds interleaved: rows 0-3 (lo) and 4-7 (hi) of seconds (0, 1), ...
            let t: [__m128i; TILE] = [
                _mm_unpacklo_epi16(a[0], a[1]),
                _mm_unpackhi_epi16(a[0], a[1]),
                _mm_unpacklo_epi16(a[2], a[3]),
                _mm_unpackhi_epi16(a[2], a[3]),
                _mm_unpacklo_epi16(a[4], a[5]),
                _mm_unpackhi_epi16(a[4], a[5]),
                _mm_unpacklo_epi16(a[6], a[7]),
                _mm_unpackhi_epi16(a[6], a[7]),
            ];
            // Four seconds of two rows each: rows (0, 1), (2, 3), (4, 5), (6, 7) of seconds
            // 0-3, then of seconds 4-7.
            let u: [__m128i; TILE] = [
                _mm_unpacklo_epi32(t[0], t[2]),
                _mm_unpackhi_epi32(t[0], t[2]),
                _mm_unpacklo_epi32(t[1], t[3]),
                _mm_unpackhi_epi32(t[1], t[3]),
                _mm_unpacklo_epi32(t[4], t[6]),
                _mm_unpackhi_epi32(t[4], t[6]),
                _mm_unpacklo_epi32(t[5], t[7]),
                _mm_unpackhi_epi32(t[5], t[7]),
            ];
            // Eight seconds of one row each.
            [
                _mm_unpacklo_epi64(u[0], u[4]),
                _mm_unpackhi_epi64(u[0], u[4]),
                _mm_unpacklo_epi64(u[1], u[5]),
                _mm_unpackhi_epi64(u[1], u[5]),
                _mm_unpacklo_epi64(u[2], u[6]),
                _mm_unpackhi_epi64(u[2], u[6]),
                _mm_unpacklo_epi64(u[3], u[7]),
                _mm_unpackhi_epi64(u[3], u[7]),
            ]
        };
        for (i, row) in rows_out.iter().enumerate() {
            let d = &mut out[i * stride + k..][..TILE];
            // SAFETY: `d` holds the 8 u16 (16 bytes) written.
            unsafe { _mm_storeu_si128(d.as_mut_ptr().cast(), *row) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        // `plain` writes rows of the block's seconds, as `transpose_rows` passes.
        debug_assert_eq!(stride, src.len() / rows);
        plain(src, rows, r..r + TILE, k..k + TILE, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tiles and the edges around them put every count where one loop over rows and
    /// seconds puts it, and write nothing else: row and second counts on and off multiples of
    /// 8, groups of rows from the first and from others.
    #[test]
    fn tiles_match_the_plain_loop() {
        let mut r: u32 = 0x1234_5678;
        let mut next = || {
            r ^= r << 13;
            r ^= r >> 17;
            r ^= r << 5;
            r as u16
        };
        for rows in [1, 7, 8, 9, 16, 23, 64, 65, 130] {
            for seconds in [1, 5, 8, 13, 16, 64] {
                let src: Vec<u16> = (0..rows * seconds).map(|_| next()).collect();
                for rs in [
                    0..rows,
                    0..rows / 2,
                    rows / 3..rows,
                    1..rows,
                    rows / 2..rows / 2 + 9,
                ] {
                    let rs = rs.start..rs.end.min(rows);
                    let mut want = vec![0xABCD; rs.len() * seconds + 5];
                    for (i, r) in rs.clone().enumerate() {
                        for k in 0..seconds {
                            want[i * seconds + k] = src[k * rows + r];
                        }
                    }
                    let mut got = vec![0xABCD; rs.len() * seconds + 5];
                    transpose_rows(&src, rows, rs.clone(), &mut got);
                    assert_eq!(got, want, "rows {rows} seconds {seconds} {rs:?}");
                }
            }
        }
    }
}
