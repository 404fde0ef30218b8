//! The two vibration motors: Timer2 phase-correct PWM, left on OC2A (PB3), right on OC2B (PD3),
//! clk/8 (~1.96 kHz), kilolib's settings. Duties 0..=255 (`SetDutyCycle`).
//!
//! [`Motors::apply`] follows the behaviour's [`MotorOutput`]: a command with `spin_up` first
//! drives 255 on the motors it runs for 15 ms (117 timer counts of 128 us), then its duties.
//! The wait does not block the main loop.

use avr_device::atmega328p::{PORTB, PORTD, TC2};
use core::convert::Infallible;
use embedded_hal::pwm::{ErrorType, SetDutyCycle};
use qs_core::behaviour::{MotorOutput, SPIN_UP_MS};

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
        // SAFETY: each channel writes only its own compare register of Timer2.
        let tc2 = unsafe { TC2::steal() };
        match self.side {
            Side::Left => tc2.ocr2a().write(|w| w.set(duty)),
            Side::Right => tc2.ocr2b().write(|w| w.set(duty)),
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
        // Phase-correct PWM, non-inverting on both outputs, clk/8.
        regs.tccr2a().write(|w| {
            w.com2a()
                .match_clear()
                .com2b()
                .match_clear()
                .wgm2()
                .pwm_phase()
        });
        regs.tccr2b().write(|w| w.cs2().prescale_8());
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
        // SAFETY: only the motor bits (PB3, PD3) change, read-modify-write with interrupts off.
        let (portb, portd) = unsafe { (PORTB::steal(), PORTD::steal()) };
        avr_device::interrupt::free(|_| {
            portb.ddrb().modify(|_, w| w.pb3().bit(on));
            portd.ddrd().modify(|_, w| w.pd3().bit(on));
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
