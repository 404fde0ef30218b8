//! CRC-16/MCRF4XX, the checksum of every Kilobot frame.
//!
//! Bit-for-bit the avr-libc `_crc_ccitt_update` step that kilolib runs over the first 10 bytes
//! of a message (init 0xFFFF, reflected polynomial 0x8408, no final xor). Computed without a
//! table so it costs no RAM on the ATmega328P (a `static` table would be copied into SRAM).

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
///
/// [`crc16_update`] on the register's two bytes kept apart: its high byte is `d ^ (d >> 5)`
/// and its low byte `crc_high ^ (d >> 4) ^ (d << 3)` (the bits of `d << 3` above bit 7 land in
/// the high byte as `d >> 5`). On the ATmega328P this is all byte arithmetic, 22 cycles a byte
/// instead of 39 for the `u16` expression (LLVM joins bytes into a `u16` with four extra
/// moves). A test compares the two on every register value and byte.
pub const fn crc16(bytes: &[u8]) -> u16 {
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

    proptest::proptest! {
        #[test]
        fn matches_bitwise_reference(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..40)) {
            proptest::prop_assert_eq!(crc16(&bytes), reference(&bytes));
        }
    }
}
