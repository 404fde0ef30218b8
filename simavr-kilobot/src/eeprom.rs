//! EEPROM images in kilolib's layout, as the Kilobot calibration tools write them.

/// 1 KiB of EEPROM, erased (0xFF) unless set.
#[derive(Clone)]
pub struct EepromImage {
    bytes: [u8; 1024],
}

/// A plausible high-gain table (amplitude at 0, 0.5, ..., 6.5 cm), decreasing.
pub const TYPICAL_HIGH_GAIN: [u16; 14] = [
    1000, 900, 800, 700, 620, 550, 480, 420, 370, 320, 280, 240, 210, 180,
];
/// A plausible low-gain table.
pub const TYPICAL_LOW_GAIN: [u16; 14] = [
    700, 600, 520, 450, 390, 340, 300, 260, 230, 200, 175, 150, 130, 110,
];

impl Default for EepromImage {
    fn default() -> Self {
        EepromImage {
            bytes: [0xFF; 1024],
        }
    }
}

impl EepromImage {
    /// A calibrated robot: `uid`, motors at 70, typical distance tables, IR LED on PB0.
    pub fn calibrated(uid: u16) -> EepromImage {
        EepromImage::default()
            .uid(uid)
            .motors(70, 70, 70, 70)
            .tx_mask(0x01)
            .tables(&TYPICAL_LOW_GAIN, &TYPICAL_HIGH_GAIN)
    }

    pub fn bytes(&self) -> &[u8; 1024] {
        &self.bytes
    }

    pub fn set(mut self, address: usize, value: u8) -> Self {
        self.bytes[address] = value;
        self
    }

    pub fn uid(self, uid: u16) -> Self {
        self.set(0xB0, uid as u8).set(0xB1, (uid >> 8) as u8)
    }

    pub fn osccal(self, value: u8) -> Self {
        self.set(0x01, value)
    }

    /// kilolib order: turn_left 0x05, turn_right 0x09, straight_left 0x0C, straight_right 0x14.
    pub fn motors(
        self,
        turn_left: u8,
        turn_right: u8,
        straight_left: u8,
        straight_right: u8,
    ) -> Self {
        self.set(0x05, turn_left)
            .set(0x09, turn_right)
            .set(0x0C, straight_left)
            .set(0x14, straight_right)
    }

    pub fn tx_mask(self, mask: u8) -> Self {
        self.set(0x90, mask)
    }

    /// Distance tables, big-endian u16: low gain at 0x20, high gain at 0x50.
    pub fn tables(mut self, low: &[u16; 14], high: &[u16; 14]) -> Self {
        for i in 0..14 {
            self.bytes[0x20 + 2 * i] = (low[i] >> 8) as u8;
            self.bytes[0x21 + 2 * i] = low[i] as u8;
            self.bytes[0x50 + 2 * i] = (high[i] >> 8) as u8;
            self.bytes[0x51 + 2 * i] = high[i] as u8;
        }
        self
    }
}
