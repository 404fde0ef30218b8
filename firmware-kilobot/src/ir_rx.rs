//! IR receive: analog-comparator interrupt on rising edges, bit positions from Timer1 (clk/1),
//! amplitudes from the comparator-triggered ADC, as kilolib decodes.
//!
//! The interrupt only assembles bytes: after 12 bytes the raw frame and its amplitudes go to a
//! single-slot mailbox; the CRC check, system messages and the behaviour run in the main loop.
//! A frame arriving while the mailbox is still full is dropped and counted.
//!
//! Decoding (receiver's bit period 269 cycles, kilolib's `rx_bitcycles`): the first edge starts
//! Timer1; an edge at t cycles later is data bit floor((t - 134) / 269) (0..=7) or, from 8 on,
//! the stop bit. An edge earlier than 134 or later than 9.5 bit periods resets the receiver; so
//! does Timer1 reaching 11 bit periods (no stop bit). The leading byte must decode as 0x00,
//! else it is a collision. The ADC reads the high gain on the leading start pulse and the low
//! gain on its stop pulse.

use crate::adc;
use crate::distance::Amplitudes;
use avr_device::interrupt::{self, Mutex};
use core::cell::Cell;
use core::sync::atomic::{AtomicBool, Ordering};
use qs_core::frame::FRAME_LEN;

const RX_BIT_CYCLES: u16 = 269;
const HALF_BIT: u16 = RX_BIT_CYCLES / 2;
const ACIE: u8 = 1 << 3;
const ACI: u8 = 1 << 4;
const ACIS1: u8 = 1 << 1;
const ACIS0: u8 = 1 << 0;
const OCIE1A: u8 = 1 << 1;

/// A received frame, before its CRC check.
#[derive(Clone, Copy)]
pub struct RawFrame {
    pub bytes: [u8; FRAME_LEN],
    pub amplitudes: Amplitudes,
}

/// Decoder state, touched only by the two receive interrupts (which cannot nest).
#[repr(C)]
struct Decoder {
    leading_bit: bool,
    leading_byte: bool,
    index: u8,
    value: u8,
    /// A software-started amplitude conversion to collect at the next interrupt.
    pending: Pending,
    frame: RawFrame,
}

#[derive(Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
enum Pending {
    Nothing,
    HighGain,
    LowGain,
}

static mut DECODER: Decoder = Decoder {
    leading_bit: true,
    leading_byte: true,
    index: 0,
    value: 0,
    pending: Pending::Nothing,
    frame: RawFrame { bytes: [0; FRAME_LEN], amplitudes: Amplitudes { high_gain: 0, low_gain: 0 } },
};

/// The single-slot mailbox: the interrupt fills `SLOT` only while `FULL` is false, the main
/// loop copies it out only while `FULL` is true, so neither side needs a critical section
/// (a long one in the main loop would delay the comparator interrupt and skew the bit timing).
static mut SLOT: RawFrame = RawFrame { bytes: [0; FRAME_LEN], amplitudes: Amplitudes { high_gain: 0, low_gain: 0 } };
static FULL: AtomicBool = AtomicBool::new(false);
static OVERRUNS: Mutex<Cell<u16>> = Mutex::new(Cell::new(0));
/// A frame is being received (carrier present): the main loop does not transmit then.
static BUSY: AtomicBool = AtomicBool::new(false);

fn peripherals() -> avr_device::atmega328p::Peripherals {
    // SAFETY: Timer1 and the comparator belong to the receiver, set up before interrupts are on and then used only by its two interrupts, which do not nest; `steal` only names them.
    unsafe { avr_device::atmega328p::Peripherals::steal() }
}

fn timer_on() {
    let tc1 = peripherals().TC1;
    // SAFETY: a raw TCNT1 value made of its datasheet bit fields; the register accepts every such value.
    tc1.tcnt1().write(|w| unsafe { w.bits(0) });
    // SAFETY: a raw TCCR1B value made of its datasheet bit fields; the register accepts every such value.
    tc1.tccr1b().write(|w| unsafe { w.bits(1) });
}

fn timer_off() {
    let tc1 = peripherals().TC1;
    // SAFETY: a raw TCCR1B value made of its datasheet bit fields; the register accepts every such value.
    tc1.tccr1b().write(|w| unsafe { w.bits(0) });
    // SAFETY: a raw TCNT1 value made of its datasheet bit fields; the register accepts every such value.
    tc1.tcnt1().write(|w| unsafe { w.bits(0) });
}

/// Sets up comparator, Timer1 and ADC trigger (kilolib's `rx_timer_setup`, `acomp_setup`).
pub fn init() {
    let dp = peripherals();
    // SAFETY: a raw TCCR1A value made of its datasheet bit fields; the register accepts every such value.
    dp.TC1.tccr1a().write(|w| unsafe { w.bits(0) });
    // SAFETY: a raw TCCR1B value made of its datasheet bit fields; the register accepts every such value.
    dp.TC1.tccr1b().write(|w| unsafe { w.bits(0) });
    // SAFETY: a raw OCR1A value made of its datasheet bit fields; the register accepts every such value.
    dp.TC1.ocr1a().write(|w| unsafe { w.bits(11 * RX_BIT_CYCLES) });
    // SAFETY: a raw TIMSK1 value made of its datasheet bit fields; the register accepts every such value.
    dp.TC1.timsk1().write(|w| unsafe { w.bits(OCIE1A) });
    // SAFETY: a raw ACSR value made of its datasheet bit fields; the register accepts every such value.
    dp.AC.acsr().write(|w| unsafe { w.bits(ACIE | ACIS1 | ACIS0) });
    // SAFETY: a raw DIDR1 value made of its datasheet bit fields; the register accepts every such value.
    dp.AC.didr1().write(|w| unsafe { w.bits(3) });
    adc::trigger_on_comparator(adc::channel::HIGH_GAIN);
    reset();
}

/// Comparator interrupt off (sleep) / back on with its flag cleared.
pub fn enable(on: bool) {
    let ac = peripherals().AC;
    // SAFETY: a raw ACSR value made of its datasheet bit fields; the register accepts every such value.
    ac.acsr().modify(|r, w| unsafe { w.bits(if on { r.bits() | ACIE | ACI } else { r.bits() & !ACIE }) });
}

/// Whether a frame is on the air (kilolib's `rx_busy`).
pub fn busy() -> bool {
    BUSY.load(Ordering::Relaxed)
}

pub fn clear_busy() {
    BUSY.store(false, Ordering::Relaxed);
}

/// The frame the interrupt captured, if any.
pub fn take() -> Option<RawFrame> {
    if !FULL.load(Ordering::Acquire) {
        return None;
    }
    // SAFETY: while FULL is set the interrupt does not write SLOT.
    let frame = unsafe { core::ptr::addr_of!(SLOT).read_volatile() };
    FULL.store(false, Ordering::Release);
    Some(frame)
}

/// Frames dropped because the mailbox was full.
pub fn overruns() -> u16 {
    interrupt::free(|cs| OVERRUNS.borrow(cs).get())
}

fn reset() {
    timer_off();
    // SAFETY: called from the receive interrupts or before interrupts are enabled.
    let d = unsafe { &mut *core::ptr::addr_of_mut!(DECODER) };
    d.leading_bit = true;
    d.leading_byte = true;
    d.pending = Pending::Nothing;
    BUSY.store(false, Ordering::Relaxed);
    adc::trigger_on_comparator(adc::channel::HIGH_GAIN);
}

/// Bit index of an edge `t` cycles after the start bit: 0..=7 data, 8 stop.
fn bit_index(t: u16) -> u8 {
    let mut limit = HALF_BIT + RX_BIT_CYCLES;
    let mut index = 0u8;
    while index < 8 && t >= limit {
        index += 1;
        limit += RX_BIT_CYCLES;
    }
    index
}

#[avr_device::interrupt(atmega328p)]
fn ANALOG_COMP() {
    let t = peripherals().TC1.tcnt1().read().bits();
    BUSY.store(true, Ordering::Relaxed);
    // SAFETY: the receive interrupts are the decoder's only users and do not nest.
    let d = unsafe { &mut *core::ptr::addr_of_mut!(DECODER) };
    match d.pending {
        Pending::Nothing => {}
        Pending::HighGain => d.frame.amplitudes.high_gain = adc::finish(),
        Pending::LowGain => d.frame.amplitudes.low_gain = adc::finish(),
    }
    d.pending = Pending::Nothing;
    if d.leading_bit {
        timer_on();
        d.value = 0;
        d.leading_bit = false;
        if d.leading_byte {
            match adc::read_triggered() {
                Some(v) => d.frame.amplitudes.high_gain = v,
                None => d.pending = Pending::HighGain,
            }
            adc::trigger_on_comparator(adc::channel::LOW_GAIN);
        }
        return;
    }
    if t <= HALF_BIT || t >= RX_BIT_CYCLES * 9 + HALF_BIT {
        reset();
        return;
    }
    let bit = bit_index(t);
    if bit <= 7 {
        d.value |= 1 << bit;
        return;
    }
    // Stop bit.
    d.leading_bit = true;
    if d.leading_byte {
        match adc::read_triggered() {
            Some(v) => d.frame.amplitudes.low_gain = v,
            None => d.pending = Pending::LowGain,
        }
        adc::trigger_on_comparator(adc::channel::HIGH_GAIN);
        if d.value != 0 {
            // A pulse between the two leading pulses: collision.
            timer_off();
            BUSY.store(false, Ordering::Relaxed);
        } else {
            d.leading_byte = false;
            d.index = 0;
        }
        return;
    }
    let i = d.index as usize;
    if i < FRAME_LEN {
        d.frame.bytes[i] = d.value;
    }
    d.index = d.index.saturating_add(1);
    if d.index as usize >= FRAME_LEN {
        timer_off();
        d.leading_byte = true;
        BUSY.store(false, Ordering::Relaxed);
        if FULL.load(Ordering::Acquire) {
            interrupt::free(|cs| {
                let o = OVERRUNS.borrow(cs);
                o.set(o.get().saturating_add(1));
            });
        } else {
            // SAFETY: FULL is clear, so the main loop is not reading SLOT.
            unsafe { core::ptr::addr_of_mut!(SLOT).write_volatile(d.frame) };
            FULL.store(true, Ordering::Release);
        }
    }
}

#[avr_device::interrupt(atmega328p)]
fn TIMER1_COMPA() {
    // No stop bit within 11 bit periods: give up on this frame.
    reset();
}
