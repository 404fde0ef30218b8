//! Timer0: the kilo-tick clock (~30.5 per second) and the transmit back-off.
//!
//! kilolib's settings: normal mode, clk/1024, compare A at 255, so a tick every 256 counts of
//! 128 us (32.77 ms). The interrupt only counts; a busy channel loads a shorter compare value
//! for the next tick (kilolib's back-off), which the interrupt restores to 255.

use avr_device::atmega328p::TC0;
use avr_device::interrupt::{self, Mutex};
use core::cell::Cell;

const CS02: u8 = 1 << 2;
const CS00: u8 = 1 << 0;
const OCIE0A: u8 = 1 << 1;
/// Compare value of a normal tick.
const TICK_COMPARE: u8 = 255;

static TICKS: Mutex<Cell<u32>> = Mutex::new(Cell::new(0));

pub struct Clock {
    regs: TC0,
}

impl Clock {
    pub fn new(regs: TC0) -> Clock {
        // SAFETY: a raw TCCR0A value made of its datasheet bit fields; the register accepts every such value.
        regs.tccr0a().write(|w| unsafe { w.bits(0) });
        // SAFETY: a raw TCCR0B value made of its datasheet bit fields; the register accepts every such value.
        regs.tccr0b().write(|w| unsafe { w.bits(CS02 | CS00) });
        // SAFETY: a raw OCR0A value made of its datasheet bit fields; the register accepts every such value.
        regs.ocr0a().write(|w| unsafe { w.bits(TICK_COMPARE) });
        // SAFETY: a raw TIMSK0 value made of its datasheet bit fields; the register accepts every such value.
        regs.timsk0().write(|w| unsafe { w.bits(OCIE0A) });
        Clock { regs }
    }

    /// Kilo-ticks since boot.
    pub fn ticks(&self) -> u32 {
        interrupt::free(|cs| TICKS.borrow(cs).get())
    }

    /// Timer counts (128 us) since boot, for sub-tick timing such as the motor spin-up.
    pub fn counts(&self) -> u32 {
        interrupt::free(|cs| {
            let ticks = TICKS.borrow(cs).get();
            (ticks << 8) | u32::from(self.regs.tcnt0().read().bits())
        })
    }

    /// The next tick comes `counts` timer counts into the current period instead of at its end
    /// (kilolib's random back-off after a busy channel). A value already passed is moved to the
    /// next count, so the back-off never grows into a whole extra period.
    pub fn back_off(&self, counts: u8) {
        interrupt::free(|_| {
            let now = self.regs.tcnt0().read().bits();
            let compare = if counts > now { counts } else { now.saturating_add(1) };
            // SAFETY: a raw OCR0A value made of its datasheet bit fields; the register accepts every such value.
            self.regs.ocr0a().write(|w| unsafe { w.bits(compare) });
        });
    }

    /// Tick interrupt off / on around power-down sleep: Timer0 stops in power-down anyway, and
    /// with its interrupt off only the watchdog can wake the MCU (simavr does not stop the
    /// timers in power-down, so without this it would wake at the next tick).
    pub fn pause(&self, paused: bool) {
        // SAFETY: a raw TIMSK0 value made of its datasheet bit fields; the register accepts every such value.
        self.regs.timsk0().write(|w| unsafe { w.bits(if paused { 0 } else { OCIE0A }) });
    }

    /// Stops the tick interrupt (before jumping to the bootloader, as kilolib does).
    pub fn stop(&self) {
        // SAFETY: a raw TIMSK0 value made of its datasheet bit fields; the register accepts every such value.
        self.regs.timsk0().write(|w| unsafe { w.bits(0) });
        // SAFETY: a raw TCNT0 value made of its datasheet bit fields; the register accepts every such value.
        self.regs.tcnt0().write(|w| unsafe { w.bits(0) });
    }
}

#[avr_device::interrupt(atmega328p)]
fn TIMER0_COMPA() {
    // Only count: the protocol and the transmit attempt run in the main loop.
    // SAFETY: in the tick interrupt, where nothing else can touch Timer0; `steal` only names its registers.
    let regs = unsafe { avr_device::atmega328p::Peripherals::steal() }.TC0;
    // SAFETY: a raw OCR0A value made of its datasheet bit fields; the register accepts every such value.
    regs.ocr0a().write(|w| unsafe { w.bits(TICK_COMPARE) });
    interrupt::free(|cs| {
        let t = TICKS.borrow(cs);
        t.set(t.get().wrapping_add(1));
    });
}

/// Busy-wait delays, cycle-counted at 8 MHz (embedded-hal `DelayNs`).
pub struct Delay;

impl Delay {
    /// Four cycles per iteration: 0.5 us.
    #[inline(never)]
    fn spin(half_us: u16) {
        if half_us == 0 {
            return;
        }
        // SAFETY: a register-only countdown loop (`nomem, nostack`): it touches nothing but its own counter register.
        unsafe {
            core::arch::asm!(
                "1:",
                "sbiw {n}, 1",
                "brne 1b",
                n = inout(reg_iw) half_us => _,
                options(nomem, nostack),
            );
        }
    }
}

impl embedded_hal::delay::DelayNs for Delay {
    fn delay_ns(&mut self, ns: u32) {
        // ceil(ns / 1000) us, without a u32 division: 1/1024 + 1/32768 + 1/65536 > 1/1000.
        let us = (ns >> 10) + (ns >> 15) + (ns >> 16) + 1;
        self.delay_us(us);
    }

    fn delay_us(&mut self, mut us: u32) {
        while us > 0 {
            let chunk = if us > 16_000 { 16_000 } else { us };
            Delay::spin((chunk as u16) * 2);
            us -= chunk;
        }
    }

    fn delay_ms(&mut self, ms: u32) {
        let mut left = ms;
        while left > 0 {
            self.delay_us(1000);
            left -= 1;
        }
    }
}
