//! CRC-16/MCRF4XX, the checksum of every Kilobot frame.
//!
//! Bit-for-bit the avr-libc `_crc_ccitt_update` step that kilolib runs over the first 10 bytes
//! of a message (init 0xFFFF, reflected polynomial 0x8408, no final xor). On the ATmega328P it
//! is computed without a table, so it costs no RAM (a `static` table would be copied into
//! SRAM). Elsewhere (the simulator checks a CRC for every frame it delivers) [`crc16`] takes
//! four bytes a step through four 256-entry tables built at compile time from
//! [`crc16_update`]; the tests check it equals the byte-wise CRC.

/// The CRC register before the first byte.
pub const CRC_INIT: u16 = 0xFFFF;

/// One byte of CRC-16/MCRF4XX.
#[inline]
pub const fn crc16_update(crc: u16, byte: u8) -> u16 {
    let mut d = byte ^ (crc as u8);
    d ^= d << 4;
    (((d as u16) << 8) | (crc >> 8)) ^ ((d >> 4) as u16) ^ ((d as u16) << 3)
}

/// CRC-16/MCRF4XX of a byte slice.
#[cfg(target_arch = "avr")]
pub const fn crc16(bytes: &[u8]) -> u16 {
    crc16_bytewise(bytes)
}

/// CRC-16/MCRF4XX of a byte slice (four bytes a step, see the module docs).
#[cfg(not(target_arch = "avr"))]
#[inline]
pub const fn crc16(bytes: &[u8]) -> u16 {
    let t = &SLICE_TABLES;
    let mut crc = CRC_INIT;
    let mut i = 0;
    while i + 4 <= bytes.len() {
        // The register absorbs the first two bytes; the other two enter as plain data.
        let a = bytes[i] ^ (crc as u8);
        let b = bytes[i + 1] ^ (crc >> 8) as u8;
        crc = t[3][a as usize]
            ^ t[2][b as usize]
            ^ t[1][bytes[i + 2] as usize]
            ^ t[0][bytes[i + 3] as usize];
        i += 4;
    }
    while i < bytes.len() {
        crc = (crc >> 8) ^ t[0][(bytes[i] ^ crc as u8) as usize];
        i += 1;
    }
    crc
}

/// CRC-16/MCRF4XX of a byte slice, byte by byte: [`crc16_update`] on the register's two
/// bytes kept apart: its high byte is `d ^ (d >> 5)` and its low byte
/// `crc_high ^ (d >> 4) ^ (d << 3)` (the bits of `d << 3` above bit 7 land in the high byte as
/// `d >> 5`). On the ATmega328P this is all byte arithmetic, 22 cycles a byte instead of 39
/// for the `u16` expression (LLVM joins bytes into a `u16` with four extra moves). A test
/// compares the two on every register value and byte.
pub const fn crc16_bytewise(bytes: &[u8]) -> u16 {
    let mut crc = (CRC_INIT as u8, (CRC_INIT >> 8) as u8);
    let mut i = 0;
    while i < bytes.len() {
        crc = byte_step(crc, bytes[i]);
        i += 1;
    }
    ((crc.1 as u16) << 8) | crc.0 as u16
}

/// [`crc16_update`] on the register as (low, high) bytes.
#[inline(always)]
const fn byte_step((low, high): (u8, u8), byte: u8) -> (u8, u8) {
    let mut d = byte ^ low;
    d ^= d << 4;
    (high ^ (d >> 4) ^ (d << 3), d ^ (d >> 5))
}

/// `SLICE_TABLES[k][v]`: the register after byte `v` enters a zero register and `k` zero bytes
/// follow. The update is linear, so a register plus four bytes is the xor of four entries.
#[cfg(not(target_arch = "avr"))]
const SLICE_TABLES: [[u16; 256]; 4] = slice_tables();

#[cfg(not(target_arch = "avr"))]
const fn slice_tables() -> [[u16; 256]; 4] {
    let mut t = [[0u16; 256]; 4];
    let mut v = 0;
    while v < 256 {
        t[0][v] = crc16_update(0, v as u8);
        let mut k = 1;
        while k < 4 {
            t[k][v] = crc16_update(t[k - 1][v], 0);
            k += 1;
        }
        v += 1;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Plain bitwise reference: reflected CRC-16 with polynomial 0x8408.
    fn reference(bytes: &[u8]) -> u16 {
        let mut crc = 0xFFFFu16;
        for &b in bytes {
            crc ^= b as u16;
            for _ in 0..8 {
                crc = if crc & 1 != 0 {
                    (crc >> 1) ^ 0x8408
                } else {
                    crc >> 1
                };
            }
        }
        crc
    }

    /// `crc16`'s byte-wise step equals `crc16_update` for every register and byte.
    #[test]
    fn byte_wise_step_equals_the_update_everywhere() {
        for crc in 0..=u16::MAX {
            for byte in 0..=u8::MAX {
                let (low, high) = byte_step((crc as u8, (crc >> 8) as u8), byte);
                let step = (high as u16) << 8 | low as u16;
                assert_eq!(step, crc16_update(crc, byte), "crc {crc:#x} byte {byte:#x}");
            }
        }
    }

    #[test]
    fn check_value() {
        assert_eq!(crc16(b"123456789"), 0x6F91);
    }

    #[test]
    fn kilolib_examples() {
        let mut m = [1u8, 2, 3, 4, 5, 6, 7, 8, 9, 0x00];
        assert_eq!(crc16(&m), 0xA718);
        m = [0; 10];
        m[9] = 0x01;
        assert_eq!(crc16(&m), 0x8D0E);
        m = [0xFF; 10];
        m[9] = 0x7F;
        assert_eq!(crc16(&m), 0x036D);
        m = [0; 10];
        m[9] = 0x80;
        assert_eq!(crc16(&m), 0x188F);
    }

    #[test]
    fn four_byte_steps_equal_the_bytewise_crc() {
        // The update is linear: every byte position's table entry (one byte set, the others
        // zero), and every pair of adjacent bytes (the two the register absorbs), covers it.
        for len in 0..=12usize {
            for p in 0..len {
                for v in 0..=255u8 {
                    let mut m = [0u8; 12];
                    m[p] = v;
                    assert_eq!(
                        crc16(&m[..len]),
                        crc16_bytewise(&m[..len]),
                        "len {len} m[{p}] = {v}"
                    );
                }
            }
        }
        for p in [0usize, 4, 8] {
            for v in 0..=u16::MAX {
                let mut m = [0x5Au8; 10];
                m[p] = v as u8;
                m[p + 1] = (v >> 8) as u8;
                assert_eq!(crc16(&m), crc16_bytewise(&m), "m[{p}..] = {v:#06x}");
            }
        }
    }

    proptest::proptest! {
        #[test]
        fn matches_bitwise_reference(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..40)) {
            proptest::prop_assert_eq!(crc16(&bytes), reference(&bytes));
            proptest::prop_assert_eq!(crc16_bytewise(&bytes), reference(&bytes));
        }
    }
}
