//! `memcpy`, `memmove` and `memset` as short loops in assembly (100 bytes together).
//!
//! Why: compiler-builtins' Rust versions, which `build-std` links otherwise, take 1.2 KB of
//! flash (word-at-a-time copies that buy nothing on an 8-bit core). Its symbols are weak, so
//! these strong definitions replace them. avr-gcc's calling convention: dest in r25:r24,
//! source / fill value in r23:r22, length in r21:r20; dest is returned in r25:r24 (left
//! untouched); r18-r27, r30-r31 and r0 may be clobbered, r1 stays zero.

// One section: memmove branches into memcpy, and a conditional branch reaches only 63 words.
// memmove and memcpy copy two bytes per loop pass (6 cycles a byte instead of 8: the main loop
// copies about 100 bytes per received frame, the buffer's shift and the frame's copies), after
// one single byte when the length is odd.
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
    "sbrs r20, 0",
    "rjmp 2f",
    "ld r0, Z+",
    "st X+, r0",
    "2:",
    "lsr r21",
    "ror r20",
    "rjmp 4f",
    "3:",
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
