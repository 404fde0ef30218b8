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
pub const fn crc16(bytes: &[u8]) -> u16 {
    let mut crc = CRC_INIT;
    let mut i = 0;
    while i < bytes.len() {
        crc = crc16_update(crc, bytes[i]);
        i += 1;
    }
    crc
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
