//! IR receive: analog-comparator interrupt on rising edges, bit positions from Timer1 (clk/1),
//! amplitudes from the comparator-triggered ADC, as kilolib decodes; BOOT honoured right here.
//!
//! Decoding (receiver's bit period 269 cycles, kilolib's `rx_bitcycles`): a byte's start pulse
//! restarts Timer1; an edge at t cycles later is data bit k when 134 + 269 k <= t < 134 +
//! 269 (k + 1) (k = 0..=7) and the stop bit from 134 + 269 * 8 to 134 + 269 * 9. An edge
//! outside that resets the receiver (a framing error); so does Timer1 reaching 11 bit periods
//! (no next start pulse: a timeout). The leading byte must decode as 0x00, else it is a
//! collision. The ADC reads the high gain on the leading start pulse and the low gain on its
//! stop pulse.
//!
//! Why the interrupt looks as it does: a data bit's pulses come 270 cycles apart, so the
//! handler of one edge must be over well before the next one, even when Timer0's interrupt
//! delays it. It calls nothing (so it saves only the registers it uses), finds a bit by a
//! compare chain on the 16-bit timer value, and writes each byte straight into one of two
//! frame slots instead of copying the frame at the end. It also runs the frame's CRC one byte
//! per stop pulse, so that a BOOT message with a good CRC enters the bootloader from the
//! interrupt, whatever the main loop is doing (kilolib does the same).
//!
//! Mailbox: the slot `ready` is the main loop's while `full` is set; the interrupt fills the
//! other one. A frame completed while `full` is still set is dropped and counted.

use crate::adc;
use crate::distance::Amplitudes;
use avr_device::atmega328p::{PORTB, PORTD, TC0, TC1, TC2};
use avr_device::interrupt;
use core::sync::atomic::{compiler_fence, Ordering};
use qs_core::crc::{crc16_update, CRC_INIT};
use qs_core::frame::FRAME_LEN;

const RX_BIT_CYCLES: u16 = 269;
const HALF_BIT: u16 = RX_BIT_CYCLES / 2;
/// First timer value of data bit k (k = 1..=8, 8 being the stop bit).
const fn bit_from(k: u16) -> u16 {
    HALF_BIT + RX_BIT_CYCLES * k
}
/// Past the stop bit's window.
const PAST_STOP: u16 = bit_from(9);
/// `index` while the leading byte is being received.
const LEADING: u8 = 0xFF;
/// kilolib's BOOT message type.
const BOOT: u8 = 0x80;
/// The bootloader's byte address.
pub const BOOTLOADER: u16 = 0x7000;

/// A received frame, before its CRC check (16 bytes: slot arithmetic is a shift).
#[derive(Clone, Copy)]
#[repr(C)]
pub struct RawFrame {
    pub bytes: [u8; FRAME_LEN],
    pub amplitudes: Amplitudes,
}

/// Why frames were lost in the receiver (before any CRC check), counted by the interrupts.
#[derive(Clone, Copy, Default)]
#[repr(C)]
pub struct RxErrors {
    /// An edge outside every slot of its byte.
    pub framing: u16,
    /// No next start pulse within 11 bit periods.
    pub timeouts: u16,
    /// A pulse inside the leading byte.
    pub collisions: u16,
    /// A frame completed while the mailbox was still full.
    pub overruns: u16,
}

/// Decoder state, touched only by the two receive interrupts (which cannot nest).
#[repr(C)]
struct Decoder {
    /// The next edge is a byte's start pulse.
    at_start: bool,
    /// Frame bytes done, or [`LEADING`].
    index: u8,
    value: u8,
    /// A software-started amplitude conversion to collect at the next edge.
    pending: Pending,
    /// CRC of the frame bytes so far (bytes 0..10).
    crc: u16,
    /// The slot being filled (0 or 1).
    write: u8,
}

#[derive(Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
enum Pending {
    Nothing,
    HighGain,
    LowGain,
}

static mut DECODER: Decoder = Decoder {
    at_start: true,
    index: LEADING,
    value: 0,
    pending: Pending::Nothing,
    crc: CRC_INIT,
    write: 0,
};
const EMPTY: RawFrame =
    RawFrame { bytes: [0; FRAME_LEN], amplitudes: Amplitudes { high_gain: 0, low_gain: 0 } };
static mut SLOTS: [RawFrame; 2] = [EMPTY; 2];
static mut ERRORS: RxErrors = RxErrors { framing: 0, timeouts: 0, collisions: 0, overruns: 0 };
/// Flags shared by the interrupt and the main loop, each one byte (so a load or a store is
/// atomic on the AVR without the interrupt-disabling sequence `Atomic*` compiles to).
#[repr(C)]
struct Flags {
    /// The mailbox slot `ready` holds a frame for the main loop.
    full: bool,
    ready: u8,
    /// A frame is being received (carrier present): the main loop does not transmit then.
    busy: bool,
}
static mut FLAGS: Flags = Flags { full: false, ready: 1, busy: false };

fn full() -> bool {
    // SAFETY: a one-byte volatile read.
    unsafe { core::ptr::addr_of!(FLAGS.full).read_volatile() }
}

fn set_full(v: bool) {
    // SAFETY: a one-byte volatile write.
    unsafe { core::ptr::addr_of_mut!(FLAGS.full).write_volatile(v) }
}

fn set_busy(v: bool) {
    // SAFETY: a one-byte volatile write.
    unsafe { core::ptr::addr_of_mut!(FLAGS.busy).write_volatile(v) }
}

/// The receiver's peripherals: Timer1, the analog comparator and the ADC's trigger. Built once
/// in `main`; the interrupts reach the same registers through `steal`.
pub struct IrReceiver {
    _tc1: avr_device::atmega328p::TC1,
    ac: avr_device::atmega328p::AC,
}

impl IrReceiver {
    /// Sets up comparator, Timer1 and ADC trigger (kilolib's `rx_timer_setup`, `acomp_setup`).
    pub fn new(tc1: avr_device::atmega328p::TC1, ac: avr_device::atmega328p::AC) -> IrReceiver {
        tc1.tccr1a().reset();
        tc1.tccr1b().reset();
        tc1.ocr1a().write(|w| w.set(11 * RX_BIT_CYCLES));
        tc1.timsk1().write(|w| w.ocie1a().set_bit());
        ac.acsr().write(|w| w.acie().set_bit().acis().on_rising_edge());
        ac.didr1().write(|w| w.ain0d().set_bit().ain1d().set_bit());
        // SAFETY: interrupts are not enabled yet, so nothing else touches the decoder.
        unsafe { reset() };
        IrReceiver { _tc1: tc1, ac }
    }

    /// Comparator interrupt off (sleep) / back on with its flag cleared.
    pub fn enable(&self, on: bool) {
        if on {
            // ACI is cleared by writing one.
            self.ac.acsr().modify(|_, w| w.acie().set_bit().aci().set_bit());
        } else {
            self.ac.acsr().modify(|_, w| w.acie().clear_bit());
        }
    }

    /// Whether a frame is on the air (kilolib's `rx_busy`).
    pub fn busy(&self) -> bool {
        // SAFETY: a one-byte volatile read.
        unsafe { core::ptr::addr_of!(FLAGS.busy).read_volatile() }
    }

    pub fn clear_busy(&self) {
        set_busy(false);
    }

    /// The frame the interrupt captured, if any.
    pub fn take(&self) -> Option<RawFrame> {
        if !full() {
            return None;
        }
        compiler_fence(Ordering::Acquire);
        // SAFETY: while `full` is set the interrupt writes neither `ready` nor that slot.
        let frame = unsafe {
            let slot = usize::from(core::ptr::addr_of!(FLAGS.ready).read_volatile() & 1);
            core::ptr::addr_of!(SLOTS[slot]).read_volatile()
        };
        compiler_fence(Ordering::Release);
        set_full(false);
        Some(frame)
    }

    /// The loss counters so far.
    pub fn errors(&self) -> RxErrors {
        // SAFETY: the interrupts are the only writers and cannot run inside `free`.
        interrupt::free(|_| unsafe { core::ptr::addr_of!(ERRORS).read_volatile() })
    }
}

/// Timer1, from the receive interrupts and `reset`.
fn tc1() -> TC1 {
    // SAFETY: Timer1 is the receiver's; its interrupts and `reset` do not run concurrently.
    unsafe { TC1::steal() }
}

#[inline(always)]
fn timer_off() {
    let tc1 = tc1();
    tc1.tccr1b().reset();
    tc1.tcnt1().reset();
}

/// Back to waiting for a frame's first pulse.
///
/// # Safety
/// Only from the receive interrupts, or before interrupts are enabled.
#[inline(always)]
unsafe fn reset() {
    timer_off();
    // SAFETY: the caller guarantees exclusive access.
    let d = unsafe { &mut *core::ptr::addr_of_mut!(DECODER) };
    d.at_start = true;
    d.index = LEADING;
    d.pending = Pending::Nothing;
    set_busy(false);
    adc::trigger_on_comparator(adc::channel::HIGH_GAIN);
}

/// 1 << k for the data bit k whose window holds `t` (t from `HALF_BIT` to `bit_from(8)`).
#[inline(always)]
fn bit_mask(t: u16) -> u8 {
    if t < bit_from(4) {
        if t < bit_from(2) {
            if t < bit_from(1) {
                0x01
            } else {
                0x02
            }
        } else if t < bit_from(3) {
            0x04
        } else {
            0x08
        }
    } else if t < bit_from(6) {
        if t < bit_from(5) {
            0x10
        } else {
            0x20
        }
    } else if t < bit_from(7) {
        0x40
    } else {
        0x80
    }
}

/// Bumps a loss counter.
#[inline(always)]
fn count(field: *mut u16) {
    // SAFETY: `field` points into ERRORS, written only by the (non-nesting) receive interrupts.
    unsafe { field.write_volatile(field.read_volatile().wrapping_add(1)) }
}

/// Collects a software-started amplitude conversion (only where the ADC trigger is missing:
/// simavr). It was started at the previous edge, 2420 or 286 cycles ago, so it is finished.
#[inline(always)]
fn collect_pending(d: &mut Decoder, slot: &mut RawFrame) {
    if d.pending != Pending::Nothing {
        store_amplitude(slot, d.pending, adc::finish());
        d.pending = Pending::Nothing;
    }
}

#[inline(always)]
fn store_amplitude(slot: &mut RawFrame, which: Pending, v: u16) {
    if which == Pending::HighGain {
        slot.amplitudes.high_gain = v;
    } else {
        slot.amplitudes.low_gain = v;
    }
}

/// kilolib's BOOT: motors and the tick interrupt off, then the bootloader, from the interrupt.
#[inline(always)]
fn enter_bootloader() -> ! {
    // SAFETY: interrupts are off (an interrupt handler) and the main loop never runs again:
    // nothing else uses these timers from here. The bootloader sets the machine up afresh and
    // never returns; Z holds its word address.
    unsafe {
        let (tc0, tc2) = (TC0::steal(), TC2::steal());
        tc2.ocr2a().reset();
        tc2.ocr2b().reset();
        // The motor pins released (kilolib's `motors_off`).
        PORTB::steal().ddrb().modify(|_, w| w.pb3().clear_bit());
        PORTD::steal().ddrd().modify(|_, w| w.pd3().clear_bit());
        tc0.timsk0().reset();
        tc0.tcnt0().reset();
        core::arch::asm!("ijmp", in("Z") BOOTLOADER >> 1, options(noreturn, nostack))
    }
}

#[avr_device::interrupt(atmega328p)]
fn ANALOG_COMP() {
    let tc1 = tc1();
    let t = tc1.tcnt1().read().bits();
    // SAFETY: the receive interrupts are the decoder's and the filling slot's only users, and
    // do not nest; `write` is 0 or 1.
    let (d, slot) = unsafe {
        let d = &mut *core::ptr::addr_of_mut!(DECODER);
        let slot = &mut *core::ptr::addr_of_mut!(SLOTS[usize::from(d.write & 1)]);
        (d, slot)
    };
    // The loss counter of a failed frame; every other path returns.
    // SAFETY: ERRORS belongs to the receive interrupts.
    let lost: *mut u16 = 'lost: {
        let at_start = d.at_start;
        if at_start {
            // A byte's start pulse: its slots count from here.
            tc1.tcnt1().reset();
            tc1.tccr1b().write(|w| w.cs1().direct());
        } else {
            if t <= HALF_BIT || t >= PAST_STOP {
                break 'lost unsafe { core::ptr::addr_of_mut!(ERRORS.framing) };
            }
            if t < bit_from(8) {
                d.value |= bit_mask(t);
                return;
            }
        }
        // A start or a stop pulse: no other edge comes for at least 280 cycles.
        collect_pending(d, slot);
        if d.index == LEADING {
            // Amplitudes: high gain on the leading start pulse, low gain on its stop pulse.
            let (wanted, next) = if at_start {
                (Pending::HighGain, adc::channel::LOW_GAIN)
            } else {
                (Pending::LowGain, adc::channel::HIGH_GAIN)
            };
            match adc::read_triggered() {
                Some(v) => store_amplitude(slot, wanted, v),
                None => d.pending = wanted,
            }
            adc::trigger_on_comparator(next);
        }
        if at_start {
            d.at_start = false;
            d.value = 0;
            if d.index == LEADING {
                set_busy(true);
            }
            return;
        }
        // The stop pulse.
        d.at_start = true;
        let value = d.value;
        if d.index == LEADING {
            if value != 0 {
                // A pulse between the two leading pulses: another sender's frame overlaps.
                break 'lost unsafe { core::ptr::addr_of_mut!(ERRORS.collisions) };
            }
            d.index = 0;
            d.crc = CRC_INIT;
            return;
        }
        let i = d.index;
        if let Some(b) = slot.bytes.get_mut(usize::from(i)) {
            *b = value;
        }
        if i < 10 {
            d.crc = crc16_update(d.crc, value);
        }
        d.index = i.wrapping_add(1);
        if usize::from(d.index) < FRAME_LEN {
            return;
        }
        // The frame is complete.
        timer_off();
        d.index = LEADING;
        set_busy(false);
        let crc = d.crc;
        if slot.bytes[10] == crc as u8
            && slot.bytes[11] == (crc >> 8) as u8
            && slot.bytes[9] == BOOT
        {
            enter_bootloader();
        }
        if !full() {
            // SAFETY: `full` is clear, so the main loop reads neither `ready` nor a slot.
            unsafe { core::ptr::addr_of_mut!(FLAGS.ready).write_volatile(d.write) };
            d.write ^= 1;
            compiler_fence(Ordering::Release);
            set_full(true);
            return;
        }
        unsafe { core::ptr::addr_of_mut!(ERRORS.overruns) }
    };
    count(lost);
    if lost != unsafe { core::ptr::addr_of_mut!(ERRORS.overruns) } {
        // SAFETY: a receive interrupt.
        unsafe { reset() };
    }
}

#[avr_device::interrupt(atmega328p)]
fn TIMER1_COMPA() {
    // No next start pulse within 11 bit periods: give up on this frame.
    // SAFETY: ERRORS and the decoder belong to the receive interrupts.
    unsafe {
        count(core::ptr::addr_of_mut!(ERRORS.timeouts));
        reset();
    }
}
