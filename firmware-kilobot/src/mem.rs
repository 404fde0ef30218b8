//! `memcpy`, `memmove` and `memset` as short loops in assembly (about 60 instructions, 120 bytes,
//! together).
//!
//! Why: compiler-builtins' Rust versions, which `build-std` links otherwise, take 1.2 KB of
//! flash (word-at-a-time copies that buy nothing on an 8-bit core). Its symbols are weak, so
//! these strong definitions replace them. avr-gcc's calling convention: dest in r25:r24,
//! source / fill value in r23:r22, length in r21:r20; dest is returned in r25:r24 (left
//! untouched); r18-r27, r30-r31 and r0 may be clobbered, r1 stays zero.

// One section: memmove branches into memcpy, and a conditional branch reaches only 63 words.
// memcpy (and memmove forwards, through it) copies the odd byte, then an odd pair, then four
// bytes per loop pass; memmove backwards copies the odd byte, then two bytes per pass. The main
// loop copies about 100 bytes per received frame (the buffer's shift and the frame's copies).
core::arch::global_asm!(
    ".section .text.mem_routines,\"ax\",@progbits",
    ".global memmove",
    "memmove:",
    // Source at or above the destination: copying forwards is safe.
    "cp r22, r24",
    "cpc r23, r25",
    "brsh memcpy",
    // Else backwards, from the ends.
    "movw r26, r24",
    "add r26, r20",
    "adc r27, r21",
    "movw r30, r22",
    "add r30, r20",
    "adc r31, r21",
    "sbrs r20, 0",
    "rjmp 2f",
    "ld r0, -Z",
    "st -X, r0",
    "2:",
    "lsr r21",
    "ror r20",
    "rjmp 4f",
    "3:",
    "ld r0, -Z",
    "st -X, r0",
    "ld r0, -Z",
    "st -X, r0",
    "4:",
    "subi r20, 1",
    "sbci r21, 0",
    "brcc 3b",
    "ret",
    ".global memcpy",
    "memcpy:",
    "movw r26, r24",
    "movw r30, r22",
    // The odd byte, then an odd pair, then four bytes a pass.
    "sbrs r20, 0",
    "rjmp 2f",
    "ld r0, Z+",
    "st X+, r0",
    "2:",
    "sbrs r20, 1",
    "rjmp 5f",
    "ld r0, Z+",
    "st X+, r0",
    "ld r0, Z+",
    "st X+, r0",
    "5:",
    "lsr r21",
    "ror r20",
    "lsr r21",
    "ror r20",
    "rjmp 4f",
    "3:",
    "ld r0, Z+",
    "st X+, r0",
    "ld r0, Z+",
    "st X+, r0",
    "ld r0, Z+",
    "st X+, r0",
    "ld r0, Z+",
    "st X+, r0",
    "4:",
    "subi r20, 1",
    "sbci r21, 0",
    "brcc 3b",
    "ret",
    ".global memset",
    "memset:",
    "movw r26, r24",
    "rjmp 2f",
    "1:",
    "st X+, r22",
    "2:",
    "subi r20, 1",
    "sbci r21, 0",
    "brcc 1b",
    "ret",
);

/// Test-only (feature `mem-selftest`): `memcpy` and `memmove` (both directions, overlapping by
/// 1, 2 and 5 bytes) at every length 0..=40 and four alignments, each checked byte for byte
/// (inside and around the destination) against the pattern it must leave; the result goes to
/// `MEM_SELFTEST` for `tests/tests/firmware_mem.rs`.
#[cfg(feature = "mem-selftest")]
pub(crate) mod selftest {
    /// `[done (1), failed cases, length of the first failure, case of the first failure]`.
    #[no_mangle]
    pub static mut MEM_SELFTEST: [u8; 4] = [0; 4];

    const LEN: usize = 96;
    static mut BUF: [u8; LEN] = [0; LEN];

    fn pattern(i: usize) -> u8 {
        (i as u8).wrapping_mul(37).wrapping_add(11)
    }

    /// Case 0: `memcpy`; 1-3: `memmove` downwards by 1, 2, 5; 4-6: upwards by 1, 2, 5.
    fn places(case: u8, offset: usize) -> (usize, usize) {
        let shift = [1, 2, 5][(case as usize + 2) % 3];
        match case {
            0 => (offset, 48 + (3 - offset)),
            1..=3 => (offset + shift, offset),
            _ => (offset, offset + shift),
        }
    }

    pub(crate) fn run() {
        let buf = core::ptr::addr_of_mut!(BUF) as *mut u8;
        let (mut failed, mut first_len, mut first_case) = (0u8, 0u8, 0u8);
        for case in 0..7u8 {
            for len in 0..=40usize {
                for offset in 0..4usize {
                    let (src, dst) = places(case, offset);
                    for i in 0..LEN {
                        // SAFETY: i < LEN, inside BUF, which only this test touches.
                        unsafe { buf.add(i).write_volatile(pattern(i)) };
                    }
                    // Hidden from the optimiser, so that every copy is a call.
                    let n = core::hint::black_box(len);
                    // SAFETY: src + n and dst + n stay below LEN (at most 51 + 40); case 0's
                    // ranges are disjoint, the others may overlap, as `copy` allows.
                    unsafe {
                        if case == 0 {
                            core::ptr::copy_nonoverlapping(buf.add(src), buf.add(dst), n);
                        } else {
                            core::ptr::copy(buf.add(src), buf.add(dst), n);
                        }
                    }
                    let ok = (0..LEN).all(|i| {
                        let want = if i >= dst && i < dst + len {
                            pattern(src + i - dst)
                        } else {
                            pattern(i)
                        };
                        // SAFETY: i < LEN, inside BUF.
                        unsafe { buf.add(i).read_volatile() == want }
                    });
                    if !ok {
                        if failed == 0 {
                            (first_len, first_case) = (len as u8, case);
                        }
                        failed = failed.saturating_add(1);
                    }
                }
            }
        }
        let result = core::ptr::addr_of_mut!(MEM_SELFTEST) as *mut u8;
        // SAFETY: four bytes of MEM_SELFTEST, read only by the simulator; the done flag last.
        unsafe {
            result.add(1).write_volatile(failed);
            result.add(2).write_volatile(first_len);
            result.add(3).write_volatile(first_case);
            result.write_volatile(1);
        }
    }
}
