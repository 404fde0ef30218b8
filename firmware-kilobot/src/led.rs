//! The RGB LED: 2 bits per channel, each bit a pin that sinks current when on (kilolib's
//! `set_color`): R = PD5 (bit 0) / PD4 (bit 1), G = PC3 / PC2, B = PC5 / PC4.
//!
//! PORT stays 0; a pin is "on" when it is an output (driving low), "off" when it is an input.
//! A colour is one write of each DDR's LED bits (kept as masks rather than six pin objects,
//! which cost 300 bytes of flash for the same two register writes).

use avr_device::atmega328p::{PORTC, PORTD};

/// DDRD's and DDRC's LED bits.
const DDRD_LED: u8 = (1 << 5) | (1 << 4);
const DDRC_LED: u8 = (1 << 3) | (1 << 2) | (1 << 5) | (1 << 4);

/// The LED, and the colour it shows (kilolib's 6-bit rgb, 0xFF before the first).
pub struct Led {
    shown: u8,
}

impl Led {
    pub fn new() -> Led {
        let mut led = Led { shown: 0xFF };
        led.set(0, 0, 0);
        led
    }

    /// Shows a colour, each channel 0..=3 (higher bits ignored).
    pub fn set(&mut self, r: u8, g: u8, b: u8) {
        let rgb = (r & 3) | ((g & 3) << 2) | ((b & 3) << 4);
        if rgb == self.shown {
            return;
        }
        self.shown = rgb;
        let bit = |n: u8, pin: u8| if rgb & (1 << n) != 0 { 1u8 << pin } else { 0 };
        let d = bit(0, 5) | bit(1, 4);
        let c = bit(2, 3) | bit(3, 2) | bit(4, 5) | bit(5, 4);
        // SAFETY: only the LED bits of DDRC / DDRD change; the read-modify-write runs with
        // interrupts off (the receive interrupt releases the motor pins of DDRD on BOOT).
        let (portc, portd) = unsafe { (PORTC::steal(), PORTD::steal()) };
        avr_device::interrupt::free(|_| {
            // SAFETY: any value is a valid DDRD; only the LED bits change.
            portd
                .ddrd()
                .modify(|r, w| unsafe { w.bits((r.bits() & !DDRD_LED) | d) });
            // SAFETY: any value is a valid DDRC; only the LED bits change.
            portc
                .ddrc()
                .modify(|r, w| unsafe { w.bits((r.bits() & !DDRC_LED) | c) });
        });
    }
}
