//! EEPROM: the per-robot data the Kilobot calibration tools store (kilolib's map).

use avr_device::atmega328p::EEPROM;
use qs_core::params::MotorCalibration;

/// Addresses of kilolib's EEPROM map.
pub mod addr {
    pub const OSCCAL: u16 = 0x01;
    pub const TURN_LEFT: u16 = 0x05;
    pub const TURN_RIGHT: u16 = 0x09;
    pub const STRAIGHT_LEFT: u16 = 0x0C;
    pub const STRAIGHT_RIGHT: u16 = 0x14;
    #[cfg_attr(not(feature = "probe-frames"), allow(dead_code))] // the distance tables
    pub const IR_LOW_GAIN: u16 = 0x20;
    #[cfg_attr(not(feature = "probe-frames"), allow(dead_code))]
    pub const IR_HIGH_GAIN: u16 = 0x50;
    pub const TX_MASK: u16 = 0x90;
    pub const UID: u16 = 0xB0;
}

/// PORTB pins that may carry the IR LED (PB0, PB1, PB2, PB6, PB7).
pub const TX_MASK_ALLOWED: u8 = 0b1100_0111;
/// The fallback when the stored mask is blank or names another pin.
pub const TX_MASK_DEFAULT: u8 = 0b0000_0001;

const EEPE: u8 = 1 << 1;

/// Byte access to the EEPROM through its registers.
pub struct Eeprom {
    regs: EEPROM,
}

impl Eeprom {
    pub fn new(regs: EEPROM) -> Eeprom {
        Eeprom { regs }
    }

    fn wait_ready(&self) {
        while self.regs.eecr().read().bits() & EEPE != 0 {}
    }

    pub fn read(&self, address: u16) -> u8 {
        self.wait_ready();
        self.regs.eear().write(|w| w.set(address));
        self.regs.eecr().write(|w| w.eere().set_bit());
        self.regs.eedr().read().bits()
    }

    /// Big-endian u16, as the distance tables are stored.
    #[cfg_attr(not(feature = "probe-frames"), allow(dead_code))]
    pub fn read_u16_be(&self, address: u16) -> u16 {
        (u16::from(self.read(address)) << 8) | u16::from(self.read(address + 1))
    }

    /// Writes one byte (about 3.4 ms); skips the write when the byte already holds the value.
    pub fn write(&mut self, address: u16, value: u8) {
        if self.read(address) == value {
            return;
        }
        self.wait_ready();
        self.regs.eear().write(|w| w.set(address));
        self.regs.eedr().write(|w| w.set(value));
        // EEPE must follow EEMPE within four cycles: no interrupt in between.
        avr_device::interrupt::free(|_| {
            self.regs.eecr().write(|w| w.eempe().set_bit());
            self.regs
                .eecr()
                .write(|w| w.eempe().set_bit().eepe().set_bit());
        });
    }
}

/// What the runtime reads from EEPROM at boot (the distance tables are read per frame).
pub struct RobotData {
    pub osccal: u8,
    pub uid: u16,
    pub motors: MotorCalibration,
    pub tx_mask: u8,
}

impl RobotData {
    pub fn load(eeprom: &Eeprom) -> RobotData {
        RobotData {
            osccal: eeprom.read(addr::OSCCAL),
            uid: u16::from(eeprom.read(addr::UID)) | (u16::from(eeprom.read(addr::UID + 1)) << 8),
            motors: MotorCalibration {
                turn_left: eeprom.read(addr::TURN_LEFT),
                turn_right: eeprom.read(addr::TURN_RIGHT),
                straight_left: eeprom.read(addr::STRAIGHT_LEFT),
                straight_right: eeprom.read(addr::STRAIGHT_RIGHT),
            },
            tx_mask: valid_tx_mask(eeprom.read(addr::TX_MASK)),
        }
    }

    /// Stores uid and motor calibration (the CALIB save command), kilolib's order.
    pub fn store_calibration(&self, eeprom: &mut Eeprom) {
        eeprom.write(addr::UID, self.uid as u8);
        eeprom.write(addr::UID + 1, (self.uid >> 8) as u8);
        eeprom.write(addr::TURN_LEFT, self.motors.turn_left);
        eeprom.write(addr::TURN_RIGHT, self.motors.turn_right);
        eeprom.write(addr::STRAIGHT_LEFT, self.motors.straight_left);
        eeprom.write(addr::STRAIGHT_RIGHT, self.motors.straight_right);
    }
}

/// kilolib's rule: a mask naming any pin outside the allowed set (0xFF when blank) means PB0.
/// A zero mask would send nothing, so it falls back too.
pub const fn valid_tx_mask(stored: u8) -> u8 {
    if stored & !TX_MASK_ALLOWED != 0 || stored == 0 {
        TX_MASK_DEFAULT
    } else {
        stored
    }
}
