//! Timer0: the kilo-tick clock (~30.5 per second) and the transmit back-off.
//!
//! kilolib's settings: normal mode, clk/1024, compare A at 255, so a tick every 256 counts of
//! 128 us (32.77 ms). The interrupt only counts; a busy channel loads a shorter compare value
//! for the next tick (kilolib's back-off), which the interrupt restores to 255.

use avr_device::atmega328p::TC0;
use avr_device::interrupt;

/// Compare value of a normal tick.
const TICK_COMPARE: u8 = 255;

/// Kilo-ticks since boot, little-endian; written only by the tick interrupt.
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
        regs.tccr0a().reset();
        regs.tccr0b().write(|w| w.cs0().prescale_1024());
        regs.ocr0a().write(|w| w.set(TICK_COMPARE));
        regs.timsk0().write(|w| w.ocie0a().set_bit());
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
            let compare = if counts > now {
                counts
            } else {
                now.saturating_add(1)
            };
            self.regs.ocr0a().write(|w| w.set(compare));
        });
    }

    /// Tick interrupt off / on around power-down sleep: Timer0 stops in power-down anyway, and
    /// with its interrupt off only the watchdog can wake the MCU (simavr does not stop the
    /// timers in power-down, so without this it would wake at the next tick).
    pub fn pause(&self, paused: bool) {
        self.regs.timsk0().write(|w| w.ocie0a().bit(!paused));
    }
}

// The tick interrupt (TIMER0_COMPA, `__vector_14`): restore the compare value (a back-off may
// have lowered it) and count. In assembly, one register saved and the count's carry rippling
// only as far as it goes: this handler can delay a comparator edge (see ir_rx), 30 cycles
// here against 52 as compiled Rust. OCR0A is I/O 0x27.
core::arch::global_asm!(
    ".section .text.tick_interrupt,\"ax\",@progbits",
    ".global __vector_14",
    ".type __vector_14, @function",
    "__vector_14:",
    "push r24",
    "in r24, 0x3F",
    "push r24",
    "ldi r24, {compare}",
    "out 0x27, r24",
    "lds r24, {t}+0",
    "subi r24, 0xFF", // + 1
    "sts {t}+0, r24",
    "brne 1f",
    "lds r24, {t}+1",
    "subi r24, 0xFF",
    "sts {t}+1, r24",
    "brne 1f",
    "lds r24, {t}+2",
    "subi r24, 0xFF",
    "sts {t}+2, r24",
    "brne 1f",
    "lds r24, {t}+3",
    "subi r24, 0xFF",
    "sts {t}+3, r24",
    "1:",
    "pop r24",
    "out 0x3F, r24",
    "pop r24",
    "reti",
    ".size __vector_14, . - __vector_14",
    t = sym TICKS,
    compare = const TICK_COMPARE,
);

/// Busy-wait delays, cycle-counted at 8 MHz (embedded-hal `DelayNs`).
pub struct Delay;

impl Delay {
    /// Four cycles per iteration: 0.5 us.
    #[inline(never)]
    fn spin(half_us: u16) {
        if half_us == 0 {
            return;
        }
        // SAFETY: a register-only countdown loop; touches no memory and no stack.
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
