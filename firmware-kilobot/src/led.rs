//! The RGB LED: 2 bits per channel, each bit a pin that sinks current when on (kilolib's
//! `set_color`): R = PD5 (bit 0) / PD4 (bit 1), G = PC3 / PC2, B = PC5 / PC4.
//!
//! PORT stays 0; a pin is "on" when it is an output (driving low), "off" when it is an input.

use core::convert::Infallible;
use embedded_hal::digital::{ErrorType, OutputPin};

/// The port a pin is on.
#[derive(Clone, Copy)]
enum Port {
    C,
    D,
}

/// One LED pin, open-drain style: `set_low` sinks current (LED segment on), `set_high` releases.
pub struct LedPin {
    port: Port,
    bit: u8,
}

impl LedPin {
    fn ddr_modify(&self, on: bool) {
        // SAFETY: port registers shared with other pins are changed only read-modify-write inside `interrupt::free`; `steal` only names them.
        let dp = unsafe { avr_device::atmega328p::Peripherals::steal() };
        let m = 1u8 << self.bit;
        avr_device::interrupt::free(|_| match self.port {
            // SAFETY: a raw DDRC value made of its datasheet bit fields; the register accepts every such value.
            Port::C => dp.PORTC.ddrc().modify(|r, w| unsafe { w.bits(if on { r.bits() | m } else { r.bits() & !m }) }),
            // SAFETY: a raw DDRD value made of its datasheet bit fields; the register accepts every such value.
            Port::D => dp.PORTD.ddrd().modify(|r, w| unsafe { w.bits(if on { r.bits() | m } else { r.bits() & !m }) }),
        });
    }
}

impl ErrorType for LedPin {
    type Error = Infallible;
}

impl OutputPin for LedPin {
    fn set_low(&mut self) -> Result<(), Infallible> {
        self.ddr_modify(true);
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Infallible> {
        self.ddr_modify(false);
        Ok(())
    }
}

/// The six LED pins, in kilolib's bit order (r0, r1, g0, g1, b0, b1).
pub struct Led {
    pins: [LedPin; 6],
    shown: u8,
}

impl Led {
    pub fn new() -> Led {
        let p = |port, bit| LedPin { port, bit };
        let mut led = Led {
            pins: [p(Port::D, 5), p(Port::D, 4), p(Port::C, 3), p(Port::C, 2), p(Port::C, 5), p(Port::C, 4)],
            shown: 0xFF,
        };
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
        for (bit, pin) in self.pins.iter_mut().enumerate() {
            let _ = if rgb & (1 << bit) != 0 { pin.set_low() } else { pin.set_high() };
        }
    }
}
