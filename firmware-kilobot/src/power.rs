//! Power: the ports around sleep, power-down with the watchdog wake-up, the battery reading.

use crate::adc;
use crate::clock::Delay;
use crate::led::Led;
use crate::runtime::Runtime;
use avr_device::atmega328p::{PORTB, PORTC, PORTD};
use embedded_hal::delay::DelayNs;

/// kilolib `ports_off`.
pub(crate) fn ports_off() {
    // SAFETY: at boot and before sleep, with interrupts off: every pin becomes an input.
    let (b, c, d) = unsafe { (PORTB::steal(), PORTC::steal(), PORTD::steal()) };
    b.ddrb().reset();
    c.ddrc().reset();
    d.ddrd().reset();
    b.portb().reset();
    c.portc().reset();
    d.portd().reset();
}

/// kilolib `ports_on`: PD2 high (the regulators).
pub(crate) fn ports_on() {
    // SAFETY: at boot and after sleep, with interrupts off; only PD2 changes.
    let d = unsafe { PORTD::steal() };
    d.ddrd().modify(|_, w| w.pd2().set_bit());
    d.portd().modify(|_, w| w.pd2().set_bit());
}

impl Runtime {
    /// kilolib's BATTERY state: colour by the battery reading (ADC6).
    #[inline(never)]
    pub(crate) fn show_battery(&mut self) {
        if self.rx.busy() {
            return;
        }
        let v = avr_device::interrupt::free(|_| adc::read_once(adc::channel::BATTERY));
        let (r, g, b) = if v > 682 {
            (0, 3, 0)
        } else if v > 648 {
            (0, 0, 3)
        } else if v > 614 {
            (3, 3, 0)
        } else {
            (3, 0, 0)
        };
        self.led.set(r, g, b);
    }

    /// kilolib's SLEEPING state: power down, woken by the watchdog every 8 s; stay asleep
    /// unless a message is on the air on waking (a WAKEUP then moves the state on).
    #[inline(never)]
    pub(crate) fn sleep(&mut self) {
        // SAFETY: with interrupts off the watchdog and the sleep control are this function's.
        let (wdt, cpu) = unsafe {
            (
                avr_device::atmega328p::WDT::steal(),
                avr_device::atmega328p::CPU::steal(),
            )
        };
        avr_device::interrupt::disable();
        self.rx.enable(false);
        adc::off();
        ports_off();
        self.motors.off();
        self.clock.pause(true);
        // Watchdog interrupt after 8 s (WDP3 | WDP0), timed change sequence.
        wdt.wdtcsr().write(|w| w.wdce().set_bit().wde().set_bit());
        wdt.wdtcsr()
            .write(|w| w.wdie().set_bit().wdph().set_bit().wdpl().cycles_4k_1024k());
        cpu.smcr().write(|w| w.sm().pdown().se().set_bit());
        // SAFETY: `sei` then `sleep` (the instruction after `sei` runs before any interrupt,
        // so a wake-up cannot slip in between). Not `nomem`: interrupts that run here write
        // memory the compiler must reload afterwards.
        unsafe {
            core::arch::asm!("sei", "sleep", options(nostack));
        }
        cpu.smcr().reset();
        self.clock.pause(false);
        self.rx.clear_busy();
        ports_on();
        adc::on();
        let mut delay = Delay;
        delay.delay_us(300);
        self.rx.enable(true);
        self.led = Led::new();
        self.led.set(3, 3, 3);
        delay.delay_ms(10);
        if self.rx.busy() {
            self.led.set(3, 0, 0);
            delay.delay_ms(100);
        }
        self.led.set(0, 0, 0);
    }
}

#[avr_device::interrupt(atmega328p)]
fn WDT() {
    // Wake-up only: turn the watchdog off again.
    // SAFETY: the main loop is asleep (this interrupt only wakes it), so nothing else
    // touches the watchdog.
    let wdt = unsafe { avr_device::atmega328p::WDT::steal() };
    wdt.wdtcsr().write(|w| w.wdce().set_bit().wde().set_bit());
    wdt.wdtcsr().reset();
}
