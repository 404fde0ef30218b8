//! Timer0: the kilo-tick clock (~30.5 per second) and the transmit back-off.
//!
//! kilolib's settings: normal mode, clk/1024, compare A at 255, so a tick every 256 counts of
//! 128 us (32.77 ms). The interrupt only counts; a busy channel loads a shorter compare value
//! for the next tick (kilolib's back-off), which the interrupt restores to 255.

use avr_device::atmega328p::TC0;
use avr_device::interrupt;

const CS02: u8 = 1 << 2;
const CS00: u8 = 1 << 0;
const OCIE0A: u8 = 1 << 1;
/// Compare value of a normal tick.
const TICK_COMPARE: u8 = 255;

/// Kilo-ticks since boot; written only by the tick interrupt.
static mut TICKS: u32 = 0;

fn ticks_now() -> u32 {
    // SAFETY: called with interrupts off, so the tick interrupt cannot write TICKS meanwhile.
    unsafe { core::ptr::addr_of!(TICKS).read_volatile() }
}

pub struct Clock {
    regs: TC0,
}

impl Clock {
    pub fn new(regs: TC0) -> Clock {
        regs.tccr0a().write(|w| unsafe { w.bits(0) });
        regs.tccr0b().write(|w| unsafe { w.bits(CS02 | CS00) });
        regs.ocr0a().write(|w| unsafe { w.bits(TICK_COMPARE) });
        regs.timsk0().write(|w| unsafe { w.bits(OCIE0A) });
        Clock { regs }
    }

    /// Kilo-ticks since boot.
    pub fn ticks(&self) -> u32 {
        interrupt::free(|_| ticks_now())
    }

    /// Timer counts (128 us) since boot, for sub-tick timing such as the motor spin-up.
    pub fn counts(&self) -> u32 {
        interrupt::free(|_| {
            let ticks = ticks_now();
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
            self.regs.ocr0a().write(|w| unsafe { w.bits(compare) });
        });
    }

    /// Tick interrupt off / on around power-down sleep: Timer0 stops in power-down anyway, and
    /// with its interrupt off only the watchdog can wake the MCU (simavr does not stop the
    /// timers in power-down, so without this it would wake at the next tick).
    pub fn pause(&self, paused: bool) {
        self.regs.timsk0().write(|w| unsafe { w.bits(if paused { 0 } else { OCIE0A }) });
    }
}

#[avr_device::interrupt(atmega328p)]
fn TIMER0_COMPA() {
    // Only count, and briefly: this handler can delay a comparator edge (see ir_rx).
    // SAFETY: TC0's compare register belongs to the clock; interrupts do not nest, so this is
    // the only access to TICKS while it runs (the main loop reads it with interrupts off).
    unsafe {
        TC0::steal().ocr0a().write(|w| w.set(TICK_COMPARE));
        let t = core::ptr::addr_of_mut!(TICKS);
        t.write_volatile(t.read_volatile().wrapping_add(1));
    }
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
