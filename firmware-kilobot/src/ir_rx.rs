//! IR receive: analog-comparator interrupt on rising edges, bit positions from Timer1 (clk/1),
//! amplitudes from the comparator-triggered ADC, as kilolib decodes; BOOT honoured right here.
//!
//! Decoding (receiver's bit period 269 cycles, kilolib's `rx_bitcycles`): a byte's start pulse
//! restarts Timer1; an edge at t cycles later is data bit k when 134 + 269 k <= t < 134 +
//! 269 (k + 1) (k = 0..=7) and the stop bit from 134 + 269 * 8 to 134 + 269 * 9. An edge
//! outside that resets the receiver (a framing error); so does Timer1 reaching 11 bit periods
//! (no next start pulse: a timeout). The leading byte must decode as 0x00, else it is a
//! collision.
//!
//! Amplitudes: the comparator edge itself starts each conversion (auto-trigger). The high gain
//! is converted on the leading start pulse and read on the leading stop pulse; the low gain is
//! converted on the leading stop pulse and read on byte 0's start pulse. Each read comes while
//! the next conversion, just triggered, is still running, so the data register still holds the
//! wanted one and nothing waits. simavr does not model the trigger: where an edge finds no
//! conversion running, the handler starts one itself (on a Kilobot that branch is never taken).
//!
//! Why the interrupt is in assembly: a data bit's pulses come 270 cycles apart, so the handler
//! of one edge must be over well before the next, even when the tick interrupt delays it. The
//! handler calls nothing and saves four registers; it finds a bit by three comparisons on the
//! timer value, writes each byte straight into one of two frame slots (no copy at the end),
//! and runs the frame's CRC one byte per stop pulse, so that a BOOT message with a good CRC
//! enters the bootloader from the interrupt, whatever the main loop is doing (as kilolib does).
//! The edge timings measured in simavr are in the README.
//!
//! Mailbox: the slot `ready` is the main loop's while `full` is set; the interrupt fills the
//! other one. A frame completed while `full` is still set is dropped and counted.

use crate::adc;
use crate::distance::Amplitudes;
use avr_device::atmega328p::{PORTB, PORTD, TC0, TC2};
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

/// Decoder state, touched only by the receive interrupts (which cannot nest). Their assembly
/// reads and writes it by byte offset: keep the layout (checked below).
#[repr(C)]
struct Decoder {
    /// +0: 1 when the next edge is a byte's start pulse.
    at_start: u8,
    /// +1: 1 while the leading byte is being received.
    leading: u8,
    /// +2: data bits of the byte so far.
    value: u8,
    /// +3: frame bytes still to come (12 to 1).
    remaining: u8,
    /// +4: data-space address of the next frame byte, in slot `write`.
    cursor: u16,
    /// +6: CRC of the frame bytes so far (bytes 0..10).
    crc: u16,
    /// +8: the slot being filled (0 or 1).
    write: u8,
}

static mut RX_DECODER: Decoder = Decoder {
    at_start: 1,
    leading: 1,
    value: 0,
    remaining: 0,
    cursor: 0,
    crc: CRC_INIT,
    write: 0,
};
const EMPTY: RawFrame = RawFrame {
    bytes: [0; FRAME_LEN],
    amplitudes: Amplitudes {
        high_gain: 0,
        low_gain: 0,
    },
};
/// The two frame slots (named for the simavr tests, which read what the decoder wrote).
#[no_mangle]
static mut RX_SLOTS: [RawFrame; 2] = [EMPTY; 2];
static mut ERRORS: RxErrors = RxErrors {
    framing: 0,
    timeouts: 0,
    collisions: 0,
    overruns: 0,
};

/// Flags shared by the interrupt and the main loop, each one byte (a load or a store is atomic
/// on the AVR, without the interrupt-disabling sequence `Atomic*` compiles to).
#[repr(C)]
struct Flags {
    /// +0: the mailbox slot `ready` holds a frame for the main loop.
    full: bool,
    /// +1
    ready: u8,
    /// +2: a frame is being received (carrier present): the main loop does not transmit then.
    busy: bool,
}
static mut FLAGS: Flags = Flags {
    full: false,
    ready: 1,
    busy: false,
};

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
        ac.acsr()
            .write(|w| w.acie().set_bit().acis().on_rising_edge());
        ac.didr1().write(|w| w.ain0d().set_bit().ain1d().set_bit());
        // The high-gain channel for the comparator-triggered conversions (kilolib's setup).
        adc::trigger_on_comparator(adc::channel::HIGH_GAIN);
        // SAFETY: interrupts are not enabled yet, so nothing else touches the decoder.
        unsafe {
            let d = &mut *core::ptr::addr_of_mut!(RX_DECODER);
            d.cursor = core::ptr::addr_of!(RX_SLOTS) as u16;
        }
        IrReceiver { _tc1: tc1, ac }
    }

    /// Comparator interrupt off (sleep) / back on with its flag cleared.
    pub fn enable(&self, on: bool) {
        if on {
            // ACI is cleared by writing one.
            self.ac
                .acsr()
                .modify(|_, w| w.acie().set_bit().aci().set_bit());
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
            core::ptr::addr_of!(RX_SLOTS[slot]).read_volatile()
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

/// kilolib's BOOT: motors and the tick interrupt off, then the bootloader. Jumped to by the
/// comparator interrupt (interrupts off, r1 cleared) when a BOOT frame's CRC is good.
#[no_mangle]
extern "C" fn rx_enter_bootloader() -> ! {
    // SAFETY: interrupts are off (an interrupt handler) and the main loop never runs again:
    // nothing else uses these timers and pins from here. The bootloader sets the machine up
    // afresh and never returns; Z holds its word address.
    unsafe {
        // (see SAFETY above)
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

// The two receive interrupts. Register use: r24, r25, r30, r31 and SREG, saved on entry.
//
// Comparator (`__vector_23`): Timer1 is read first; a start pulse restarts it at once.
// Windows: t <= 134 or t >= 2555 is a framing error, 2286..2555 the stop bit, else data bit
// k for 134 + 269 k <= t < 134 + 269 (k + 1), found by three comparisons. At a stop pulse the
// byte goes to `cursor` and, for bytes 0..10, into the CRC-16/MCRF4XX (qs_core::crc, written
// out: d = b ^ lo, d ^= d << 4; lo = hi ^ (d >> 4) ^ (d << 3); hi = d ^ (d >> 5)).
//
// Timer1 compare A (`__vector_11`): no next start pulse within 11 bit periods.
//
// Data-space addresses: TCCR1B 0x81, TCNT1 0x84/0x85, ADCL/ADCH 0x78/0x79, ADCSRA 0x7A
// (ADSC = bit 6), ADMUX 0x7C (channel 0 high gain, 1 low gain).
core::arch::global_asm!(
    ".section .text.rx_interrupts,\"ax\",@progbits",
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
    "breq 60f",
    "rjmp .Lstart", // (a conditional branch does not reach)
    "60:",
    // t <= 134: framing error.
    "ldi r30, hi8(135)",
    "cpi r24, lo8(135)",
    "cpc r25, r30",
    "brsh 61f",
    "rjmp .Lframing", // (a conditional branch does not reach)
    "61:",
    "ldi r30, hi8(2286)",
    "cpi r24, lo8(2286)",
    "cpc r25, r30",
    "brlo 62f",
    "rjmp .Lstop_window", // (a conditional branch does not reach)
    "62:",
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
    "rjmp .Lexit",
    // A start pulse: Timer1 from zero (high byte first), clk/1.
    ".Lstart:",
    "ldi r30, 0",
    "sts 0x85, r30",
    "sts 0x84, r30",
    "sts {d}+0, r30", // at_start = 0
    "sts {d}+2, r30", // value = 0
    "ldi r30, 1",
    "sts 0x81, r30",
    "lds r30, {d}+1",
    "tst r30",
    "breq 63f",
    "rjmp .Lleading_start", // (a conditional branch does not reach)
    "63:",
    // Byte 0's start pulse: the low gain converted at the leading stop pulse.
    "lds r30, {d}+3",
    "cpi r30, 12",
    "breq 64f",
    "rjmp .Lexit", // (a conditional branch does not reach)
    "64:",
    "lds r30, {d}+4",
    "lds r31, {d}+5",
    "lds r24, 0x78",
    "std Z+14, r24",
    "lds r24, 0x79",
    "std Z+15, r24",
    "rjmp .Lexit",
    ".Lleading_start:",
    "ldi r30, 1",
    "sts {f}+2, r30", // busy
    "rcall .Lconvert",
    "ldi r30, 1", // the next conversion: low gain
    "sts 0x7C, r30",
    "rjmp .Lexit",
    // Framing error or stop pulse.
    ".Lstop_window:",
    "ldi r30, hi8(2555)",
    "cpi r24, lo8(2555)",
    "cpc r25, r30",
    "brlo 65f",
    "rjmp .Lframing", // (a conditional branch does not reach)
    "65:",
    "ldi r30, 1",
    "sts {d}+0, r30", // at_start: the next edge starts a byte
    "lds r24, {d}+2", // the byte
    "lds r30, {d}+1",
    "tst r30",
    "breq 66f",
    "rjmp .Lleading_stop", // (a conditional branch does not reach)
    "66:",
    "lds r30, {d}+4", // to cursor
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
    "brne 67f",
    "rjmp .Lcomplete", // (a conditional branch does not reach)
    "67:",
    "rjmp .Lexit",
    ".Lleading_stop:",
    "tst r24",
    "breq 68f",
    "rjmp .Lcollision", // (a conditional branch does not reach)
    "68:", // a pulse between the leading pulses: another frame overlaps
    // The high gain converted at the leading start pulse.
    "lds r30, {d}+4",
    "lds r31, {d}+5",
    "lds r24, 0x78",
    "std Z+12, r24",
    "lds r24, 0x79",
    "std Z+13, r24",
    "rcall .Lconvert",
    "ldi r30, 0", // later conversions: high gain (kilolib's)
    "sts 0x7C, r30",
    "sts {d}+1, r30", // leading = 0
    "ldi r30, 12",
    "sts {d}+3, r30", // remaining
    "ldi r30, 0xFF",
    "sts {d}+6, r30", // crc = 0xFFFF
    "sts {d}+7, r30",
    "rjmp .Lexit",
    // The frame is complete: BOOT, or the mailbox (`.Lreset` then stops Timer1).
    ".Lcomplete:",
    "lds r30, {d}+4", // cursor - 3: the type byte, then the CRC
    "lds r31, {d}+5",
    "sbiw r30, 3",
    "ld r24, Z",
    "cpi r24, {boot}",
    "brne 12f",
    "ldd r24, Z+1",
    "lds r25, {d}+6",
    "cp r24, r25",
    "brne 12f",
    "ldd r24, Z+2",
    "lds r25, {d}+7",
    "cp r24, r25",
    "brne 12f",
    "clr r1",
    "jmp {boot_entry}",
    "12:",
    "lds r24, {f}+0", // full
    "tst r24",
    "breq 69f",
    "rjmp .Loverrun", // (a conditional branch does not reach)
    "69:",
    "lds r24, {d}+8", // ready = write, write ^= 1, full = 1
    "sts {f}+1, r24",
    "ldi r25, 1",
    "eor r24, r25",
    "sts {d}+8, r24",
    "sts {f}+0, r25",
    "rjmp .Lreset",
    ".Loverrun:",
    "ldi r30, lo8({e}+6)",
    "ldi r31, hi8({e}+6)",
    "rjmp .Lcount",
    ".Lcollision:",
    "ldi r30, lo8({e}+4)",
    "ldi r31, hi8({e}+4)",
    "rjmp .Lcount",
    ".Lframing:",
    "ldi r30, lo8({e}+0)",
    "ldi r31, hi8({e}+0)",
    ".Lcount:",
    "ld r24, Z",
    "ldd r25, Z+1",
    "adiw r24, 1",
    "st Z, r24",
    "std Z+1, r25",
    // Back to waiting for a frame: Timer1 off, high gain, cursor at the filling slot.
    ".Lreset:",
    "ldi r24, 0",
    "sts 0x81, r24",
    "sts 0x85, r24",
    "sts 0x84, r24",
    "sts 0x7C, r24",
    "sts {f}+2, r24", // busy = 0
    "ldi r24, 1",
    "sts {d}+0, r24",
    "sts {d}+1, r24",
    "ldi r30, lo8({slots})",
    "ldi r31, hi8({slots})",
    "lds r24, {d}+8",
    "sbrc r24, 0",
    "adiw r30, 16",
    "sts {d}+4, r30",
    "sts {d}+5, r31",
    ".Lexit:",
    "pop r31",
    "pop r30",
    "pop r25",
    "pop r24",
    "out 0x3F, r24",
    "pop r24",
    "reti",
    // No conversion running (simavr: the comparator does not trigger one): start it.
    ".Lconvert:",
    "lds r30, 0x7A",
    "sbrc r30, 6",
    "ret",
    "ori r30, 0x40",
    "sts 0x7A, r30",
    "ret",
    ".size __vector_23, . - __vector_23",
    "",
    ".global __vector_11",
    ".type __vector_11, @function",
    "__vector_11:",
    "push r24",
    "in r24, 0x3F",
    "push r24",
    "push r25",
    "push r30",
    "push r31",
    "ldi r30, lo8({e}+2)",
    "ldi r31, hi8({e}+2)",
    "rjmp .Lcount",
    ".size __vector_11, . - __vector_11",
    d = sym RX_DECODER,
    f = sym FLAGS,
    e = sym ERRORS,
    slots = sym RX_SLOTS,
    boot_entry = sym rx_enter_bootloader,
    boot = const BOOT,
);

// The literal windows above are these.
const _: () = assert!(HALF_BIT + 1 == 135 && bit_from(8) == 2286 && PAST_STOP == 2555);
const _: () = assert!(bit_from(1) == 403 && bit_from(2) == 672 && bit_from(3) == 941);
const _: () = assert!(bit_from(4) == 1210 && bit_from(5) == 1479 && bit_from(6) == 1748);
const _: () = assert!(bit_from(7) == 2017 && FRAME_LEN == 12);
// The offsets the assembly uses.
const _: () = assert!(core::mem::offset_of!(Decoder, remaining) == 3);
const _: () = assert!(core::mem::offset_of!(Decoder, cursor) == 4);
const _: () = assert!(core::mem::offset_of!(Decoder, crc) == 6);
const _: () = assert!(core::mem::offset_of!(Decoder, write) == 8);
const _: () = assert!(core::mem::offset_of!(Flags, busy) == 2);
const _: () = assert!(core::mem::offset_of!(RxErrors, overruns) == 6);
const _: () = assert!(core::mem::offset_of!(RawFrame, amplitudes) == 12);
const _: () = assert!(core::mem::size_of::<RawFrame>() == 16 && adc::channel::LOW_GAIN == 1);
