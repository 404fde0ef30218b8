//! The two vibration motors: Timer2 phase-correct PWM, left on OC2A (PB3), right on OC2B (PD3),
//! clk/8 (~1.96 kHz), kilolib's settings. Duties 0..=255 (`SetDutyCycle`).
//!
//! [`Motors::apply`] follows the behaviour's [`MotorOutput`]: a command with `spin_up` first
//! drives 255 on the motors it runs for 15 ms (117 timer counts of 128 us), then its duties.
//! The wait does not block the main loop.

use avr_device::atmega328p::TC2;
use core::convert::Infallible;
use embedded_hal::pwm::{ErrorType, SetDutyCycle};
use qs_core::behaviour::{MotorOutput, SPIN_UP_MS};

const COM2A1: u8 = 1 << 7;
const COM2B1: u8 = 1 << 5;
const WGM20: u8 = 1 << 0;
const CS21: u8 = 1 << 1;
/// SPIN_UP_MS in Timer0 counts (128 us), rounded up.
const SPIN_UP_COUNTS: u32 = (SPIN_UP_MS as u32 * 1000).div_ceil(128);

/// Which compare output.
#[derive(Clone, Copy)]
pub enum Side {
    /// OC2A, PB3.
    Left,
    /// OC2B, PD3.
    Right,
}

/// One motor's PWM channel.
pub struct MotorChannel {
    side: Side,
}

impl ErrorType for MotorChannel {
    type Error = Infallible;
}

impl SetDutyCycle for MotorChannel {
    fn max_duty_cycle(&self) -> u16 {
        255
    }
    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Infallible> {
        let duty = if duty > 255 { 255 } else { duty as u8 };
        // SAFETY: Timer2 is driven only by this module, from the main loop; `steal` only names its registers.
        let tc2 = unsafe { avr_device::atmega328p::Peripherals::steal() }.TC2;
        match self.side {
            // SAFETY: a raw OCR2A value made of its datasheet bit fields; the register accepts every such value.
            Side::Left => tc2.ocr2a().write(|w| unsafe { w.bits(duty) }),
            // SAFETY: a raw OCR2B value made of its datasheet bit fields; the register accepts every such value.
            Side::Right => tc2.ocr2b().write(|w| unsafe { w.bits(duty) }),
        };
        Ok(())
    }
}

/// Both motors and the spin-up in progress.
pub struct Motors {
    left: MotorChannel,
    right: MotorChannel,
    /// The command being applied, and the count at which its spin-up ends.
    applied: MotorOutput,
    spin_up_until: Option<u32>,
    _regs: TC2,
}

impl Motors {
    pub fn new(regs: TC2) -> Motors {
        // SAFETY: a raw TCCR2A value made of its datasheet bit fields; the register accepts every such value.
        regs.tccr2a().write(|w| unsafe { w.bits(COM2A1 | COM2B1 | WGM20) });
        // SAFETY: a raw TCCR2B value made of its datasheet bit fields; the register accepts every such value.
        regs.tccr2b().write(|w| unsafe { w.bits(CS21) });
        let mut m = Motors {
            left: MotorChannel { side: Side::Left },
            right: MotorChannel { side: Side::Right },
            applied: MotorOutput::default(),
            spin_up_until: None,
            _regs: regs,
        };
        m.off();
        m
    }

    fn set(&mut self, left: u8, right: u8) {
        let _ = self.left.set_duty_cycle(u16::from(left));
        let _ = self.right.set_duty_cycle(u16::from(right));
    }

    fn pins_output(on: bool) {
        // SAFETY: port registers shared with other pins are changed only read-modify-write inside `interrupt::free`; `steal` only names them.
        let dp = unsafe { avr_device::atmega328p::Peripherals::steal() };
        avr_device::interrupt::free(|_| {
            // SAFETY: a raw DDRB value made of its datasheet bit fields; the register accepts every such value.
            dp.PORTB.ddrb().modify(|r, w| unsafe { w.bits(if on { r.bits() | (1 << 3) } else { r.bits() & !(1 << 3) }) });
            // SAFETY: a raw DDRD value made of its datasheet bit fields; the register accepts every such value.
            dp.PORTD.ddrd().modify(|r, w| unsafe { w.bits(if on { r.bits() | (1 << 3) } else { r.bits() & !(1 << 3) }) });
        });
    }

    /// kilolib `motors_on`: pins driven, duties 0.
    pub fn on(&mut self) {
        Motors::pins_output(true);
        self.stop();
    }

    /// kilolib `motors_off`: duties 0, pins released.
    pub fn off(&mut self) {
        self.stop();
        Motors::pins_output(false);
    }

    fn stop(&mut self) {
        self.set(0, 0);
        self.applied = MotorOutput::default();
        self.spin_up_until = None;
    }

    /// Direct duties (calibration mode), no spin-up bookkeeping.
    pub fn set_raw(&mut self, left: u8, right: u8) {
        self.spin_up_until = None;
        self.set(left, right);
    }

    /// Follows the behaviour's command at timer count `now_counts`.
    pub fn apply(&mut self, command: MotorOutput, now_counts: u32) {
        if command != self.applied {
            self.applied = command;
            if command.spin_up {
                let (l, r) = command.spin_up_duties();
                self.set(l, r);
                self.spin_up_until = Some(now_counts.wrapping_add(SPIN_UP_COUNTS));
                return;
            }
            self.spin_up_until = None;
            self.set(command.left, command.right);
            return;
        }
        if let Some(until) = self.spin_up_until {
            // Wrapping comparison: done once `now` is at or past `until`.
            if now_counts.wrapping_sub(until) < 0x8000_0000 {
                self.spin_up_until = None;
                self.set(command.left, command.right);
            }
        }
    }
}
