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
use qs_core::crc::CRC_INIT;
use qs_core::frame::FRAME_LEN;

const RX_BIT_CYCLES: u16 = 269;
const HALF_BIT: u16 = RX_BIT_CYCLES / 2;
/// First timer value of data bit k (k = 1..=8, 8 being the stop bit).
const fn bit_from(k: u16) -> u16 {
    HALF_BIT + RX_BIT_CYCLES * k
}
/// Past the stop bit's window.
const PAST_STOP: u16 = bit_from(9);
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

/// Decoder state, touched only by the receive interrupts (which cannot nest). The
/// comparator interrupt's assembly reads and writes it by byte offset: keep the layout.
#[repr(C)]
pub struct Decoder {
    /// +0: 1 when the next edge is a byte's start pulse.
    at_start: u8,
    /// +1: 1 while the leading byte is being received.
    leading: u8,
    /// +2: data bits of the byte so far.
    value: u8,
    /// +3: frame bytes still to come (12 to 1).
    remaining: u8,
    /// +4: data-space address where the next frame byte goes.
    cursor: u16,
    /// +6: CRC of the frame bytes so far (bytes 0..10).
    crc: u16,
    /// +8: a software-started amplitude conversion to collect later.
    pending: Pending,
    /// +9: the slot being filled (0 or 1).
    write: u8,
}

#[derive(Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
enum Pending {
    Nothing,
    HighGain,
    LowGain,
}

#[no_mangle]
static mut RX_DECODER: Decoder = Decoder {
    at_start: 1,
    leading: 1,
    value: 0,
    remaining: 0,
    cursor: 0,
    crc: CRC_INIT,
    pending: Pending::Nothing,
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
    let d = unsafe { &mut *core::ptr::addr_of_mut!(RX_DECODER) };
    d.at_start = 1;
    d.leading = 1;
    d.pending = Pending::Nothing;
    set_busy(false);
    adc::trigger_on_comparator(adc::channel::HIGH_GAIN);
}

/// Bumps a loss counter.
#[inline(always)]
fn count(field: *mut u16) {
    // SAFETY: `field` points into ERRORS, written only by the (non-nesting) receive interrupts.
    unsafe { field.write_volatile(field.read_volatile().wrapping_add(1)) }
}

/// Collects a software-started amplitude conversion (only where the ADC trigger is missing:
/// simavr), started at the leading start pulse (collected 2420 cycles later, at its stop
/// pulse) or at the leading stop pulse (collected when the frame is complete).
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

/// Why the comparator interrupt's assembly calls [`rx_slow`].
mod slow {
    pub const LEADING_START: u8 = 0;
    pub const FRAMING: u8 = 1;
    pub const LEADING_STOP: u8 = 2;
    pub const COMPLETE: u8 = 3;
}

// The comparator interrupt. Most edges are a data bit, a byte's start pulse or its stop pulse;
// those are handled here, saving four registers. The rest (a frame's two leading pulses, its
// last stop pulse, a framing error: at least 280 cycles before the next edge of the frame)
// go to `rx_slow` with the other call-clobbered registers saved.
//
// Timer1 is read first; a start pulse restarts it at once. Bit windows: t <= 134 or t >= 2555
// is a framing error, 2286..2555 the stop bit, else data bit k for 134 + 269 k <= t < 134 +
// 269 (k + 1), found by three comparisons. At a stop pulse the byte goes to `cursor` and,
// for bytes 0..10, into the CRC-16/MCRF4XX (qs_core::crc::crc16_update, by hand:
// d = b ^ lo, d ^= d << 4; lo = hi ^ (d >> 4) ^ (d << 3); hi = d ^ (d >> 5)).
core::arch::global_asm!(
    ".section .text.rx_comparator,\"ax\",@progbits",
    ".global __vector_23",
    ".type __vector_23, @function",
    "__vector_23:",
    "push r24",
    "in r24, 0x3F",
    "push r24",
    "push r25",
    "lds r24, 0x84", // TCNT1L (latches TCNT1H)
    "lds r25, 0x85",
    "push r30",
    "push r31",
    "lds r30, {d}+0", // at_start
    "tst r30",
    "breq 1f",
    // A start pulse: Timer1 from zero (high byte first), clk/1.
    "ldi r30, 0",
    "sts 0x85, r30",
    "sts 0x84, r30",
    "sts {d}+0, r30",
    "sts {d}+2, r30",
    "ldi r30, 1",
    "sts 0x81, r30", // TCCR1B
    "lds r30, {d}+1", // leading
    "tst r30",
    "brne 14f",
    "rjmp 9f",
    "14:",
    "ldi r24, {leading_start}",
    "rjmp 8f",
    "1:",
    // t <= 134: framing error.
    "ldi r30, hi8(135)",
    "cpi r24, lo8(135)",
    "cpc r25, r30",
    "brsh 12f",
    "rjmp 7f", // (a conditional branch does not reach)
    "12:",
    "ldi r30, hi8(2286)",
    "cpi r24, lo8(2286)",
    "cpc r25, r30",
    "brlo 13f",
    "rjmp 2f",
    "13:",
    // A data bit: its mask into r31.
    "ldi r30, hi8(1210)",
    "cpi r24, lo8(1210)",
    "cpc r25, r30",
    "brsh 4f",
    "ldi r30, hi8(672)",
    "cpi r24, lo8(672)",
    "cpc r25, r30",
    "brsh 3f",
    "ldi r31, 0x01",
    "ldi r30, hi8(403)",
    "cpi r24, lo8(403)",
    "cpc r25, r30",
    "brlo 6f",
    "ldi r31, 0x02",
    "rjmp 6f",
    "3:",
    "ldi r31, 0x04",
    "ldi r30, hi8(941)",
    "cpi r24, lo8(941)",
    "cpc r25, r30",
    "brlo 6f",
    "ldi r31, 0x08",
    "rjmp 6f",
    "4:",
    "ldi r30, hi8(1748)",
    "cpi r24, lo8(1748)",
    "cpc r25, r30",
    "brsh 5f",
    "ldi r31, 0x10",
    "ldi r30, hi8(1479)",
    "cpi r24, lo8(1479)",
    "cpc r25, r30",
    "brlo 6f",
    "ldi r31, 0x20",
    "rjmp 6f",
    "5:",
    "ldi r31, 0x40",
    "ldi r30, hi8(2017)",
    "cpi r24, lo8(2017)",
    "cpc r25, r30",
    "brlo 6f",
    "ldi r31, 0x80",
    "6:",
    "lds r30, {d}+2",
    "or r30, r31",
    "sts {d}+2, r30",
    "rjmp 9f",
    "2:",
    // t >= 2555: framing error; else the stop pulse.
    "ldi r30, hi8(2555)",
    "cpi r24, lo8(2555)",
    "cpc r25, r30",
    "brsh 7f",
    "ldi r30, 1",
    "sts {d}+0, r30", // at_start: the next edge starts a byte
    "lds r30, {d}+1",
    "tst r30",
    "breq 10f",
    "ldi r24, {leading_stop}",
    "rjmp 8f",
    "10:",
    "lds r24, {d}+2", // the byte, to cursor
    "lds r30, {d}+4",
    "lds r31, {d}+5",
    "st Z+, r24",
    "sts {d}+4, r30",
    "sts {d}+5, r31",
    "lds r30, {d}+3", // remaining
    "cpi r30, 3",
    "brlo 11f", // the two CRC bytes are not part of the CRC
    "lds r30, {d}+6",
    "eor r24, r30", // d = b ^ lo
    "mov r25, r24",
    "swap r25",
    "andi r25, 0xF0",
    "eor r24, r25", // d ^= d << 4
    "lds r30, {d}+7",
    "mov r25, r24",
    "swap r25",
    "andi r25, 0x0F",
    "eor r30, r25", // hi ^ (d >> 4)
    "mov r25, r24",
    "lsl r25",
    "lsl r25",
    "lsl r25",
    "eor r30, r25", // ^ (d << 3)
    "sts {d}+6, r30",
    "mov r25, r24",
    "swap r25",
    "lsr r25",
    "andi r25, 0x07",
    "eor r25, r24", // d ^ (d >> 5)
    "sts {d}+7, r25",
    "11:",
    "lds r30, {d}+3",
    "dec r30",
    "sts {d}+3, r30",
    "brne 9f",
    "ldi r24, {complete}",
    "rjmp 8f",
    "7:",
    "ldi r24, {framing}",
    "8:",
    // The rest in Rust: save what a call may clobber (r24, r25, r30, r31 are saved already).
    "push r0",
    "push r1",
    "push r18",
    "push r19",
    "push r20",
    "push r21",
    "push r22",
    "push r23",
    "push r26",
    "push r27",
    "clr r1",
    "call {slow}",
    "pop r27",
    "pop r26",
    "pop r23",
    "pop r22",
    "pop r21",
    "pop r20",
    "pop r19",
    "pop r18",
    "pop r1",
    "pop r0",
    "9:",
    "pop r31",
    "pop r30",
    "pop r25",
    "pop r24",
    "out 0x3F, r24",
    "pop r24",
    "reti",
    ".size __vector_23, . - __vector_23",
    d = sym RX_DECODER,
    slow = sym rx_slow,
    leading_start = const slow::LEADING_START,
    leading_stop = const slow::LEADING_STOP,
    complete = const slow::COMPLETE,
    framing = const slow::FRAMING,
);

// The literal windows above are these.
const _: () = assert!(HALF_BIT + 1 == 135 && bit_from(8) == 2286 && PAST_STOP == 2555);
const _: () = assert!(bit_from(1) == 403 && bit_from(2) == 672 && bit_from(3) == 941);
const _: () = assert!(bit_from(4) == 1210 && bit_from(5) == 1479 && bit_from(6) == 1748);
const _: () = assert!(bit_from(7) == 2017);
// The decoder offsets the assembly uses.
const _: () = assert!(core::mem::offset_of!(Decoder, remaining) == 3);
const _: () = assert!(core::mem::offset_of!(Decoder, cursor) == 4);
const _: () = assert!(core::mem::offset_of!(Decoder, crc) == 6);

/// The comparator interrupt's uncommon edges, called from its assembly with interrupts off.
#[no_mangle]
extern "C" fn rx_slow(reason: u8) {
    // SAFETY: only called from the comparator interrupt: the decoder, the filling slot and
    // ERRORS are its alone; `write` is 0 or 1.
    let (d, slot) = unsafe {
        let d = &mut *core::ptr::addr_of_mut!(RX_DECODER);
        let slot = &mut *core::ptr::addr_of_mut!(SLOTS[usize::from(d.write & 1)]);
        (d, slot)
    };
    let lost: *mut u16 = 'lost: {
        match reason {
            slow::LEADING_START => {
                set_busy(true);
                match adc::read_triggered() {
                    Some(v) => slot.amplitudes.high_gain = v,
                    None => d.pending = Pending::HighGain,
                }
                adc::trigger_on_comparator(adc::channel::LOW_GAIN);
                return;
            }
            slow::LEADING_STOP => {
                collect_pending(d, slot);
                match adc::read_triggered() {
                    Some(v) => slot.amplitudes.low_gain = v,
                    None => d.pending = Pending::LowGain,
                }
                adc::trigger_on_comparator(adc::channel::HIGH_GAIN);
                if d.value != 0 {
                    // A pulse between the two leading pulses: another sender's frame overlaps.
                    break 'lost unsafe { core::ptr::addr_of_mut!(ERRORS.collisions) };
                }
                d.leading = 0;
                d.remaining = FRAME_LEN as u8;
                d.cursor = slot.bytes.as_mut_ptr() as u16;
                d.crc = CRC_INIT;
                return;
            }
            slow::COMPLETE => {}
            _ => break 'lost unsafe { core::ptr::addr_of_mut!(ERRORS.framing) },
        }
        // The frame is complete.
        collect_pending(d, slot);
        timer_off();
        d.leading = 1;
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
        // Dropped, the decoder is ready for the next frame already.
        count(unsafe { core::ptr::addr_of_mut!(ERRORS.overruns) });
        return;
    };
    count(lost);
    // SAFETY: a receive interrupt.
    unsafe { reset() };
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
