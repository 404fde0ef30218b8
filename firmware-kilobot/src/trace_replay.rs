//! Test-only input path (cargo feature `trace-replay`): the robot is driven by trace records
//! that a harness writes into an SRAM mailbox, instead of by the clock and the IR receiver.
//!
//! This is how the equivalence test (`tests/tests/equivalence.rs`) feeds one recorded trace
//! (see `qs_core::trace`) into this binary running in simavr and into the host build of
//! qs-core, and compares every output byte for byte. Only the behaviour runs here: no timer,
//! no IR, no interrupts (they stay off), so the distance comes from the trace and the IR
//! receive path itself is left to the loopback tests.
//!
//! Protocol, all through [`TRACE_MAILBOX`]: the firmware sets `state` to [`state::READY`] once
//! the C runtime has initialised RAM. The harness writes `len` and `bytes` (one trace header or
//! one input record) and then `state` = [`state::POSTED`]; the firmware answers with
//! - [`state::STARTED`]: a header was decoded and `ROBOT.restart(params, seed, start)` succeeded;
//! - [`state::OUTPUT`]: an input was applied with `qs_core::trace::apply`; `bytes` hold
//!   `TraceOutput::encode()` (`len` = `TraceOutput::LEN`);
//! - [`state::REJECTED`]: the record did not decode or restart refused it; `bytes[0]` says why
//!   ([`reject`]).

use core::ptr::{addr_of, addr_of_mut, read_volatile, write_volatile};

use qs_core::trace::{apply, TraceHeader, TraceInput, TraceOutput};

use crate::Robot;

/// Values of [`Mailbox::state`] and the refusal codes: the ABI's, which the harness uses.
use qs_core::abi::mailbox::{self as state, reject};

/// The largest record: a trace header.
pub const MAILBOX_BYTES: usize = TraceHeader::LEN;

/// One record in, one answer out; read and written by the harness between instructions.
#[repr(C)]
pub struct Mailbox {
    /// See [`state`].
    pub state: u8,
    /// Bytes used in `bytes`.
    pub len: u8,
    /// The record, or the answer.
    pub bytes: [u8; MAILBOX_BYTES],
}

/// The mailbox, at a fixed symbol the harness looks up in the ELF.
#[no_mangle]
pub static mut TRACE_MAILBOX: Mailbox = Mailbox {
    state: 0,
    len: 0,
    bytes: [0; MAILBOX_BYTES],
};

#[avr_device::entry]
fn main() -> ! {
    // SAFETY: the only reference to ROBOT; no interrupt is ever enabled in this build.
    let robot = unsafe { &mut *addr_of_mut!(crate::ROBOT) };
    let mb = addr_of_mut!(TRACE_MAILBOX);
    let mut started = false;
    // SAFETY (all mailbox accesses): volatile, so that each reads what the harness wrote last;
    // nothing else runs (no interrupts), so there is no race inside the MCU.
    unsafe { write_volatile(addr_of_mut!((*mb).state), state::READY) };
    loop {
        while unsafe { read_volatile(addr_of!((*mb).state)) } != state::POSTED {}
        let mut record = [0u8; MAILBOX_BYTES];
        let len = unsafe { read_volatile(addr_of!((*mb).len)) } as usize;
        for (i, b) in record.iter_mut().enumerate().take(len) {
            *b = unsafe { read_volatile(addr_of!((*mb).bytes[i])) };
        }
        let mut answer = [0u8; MAILBOX_BYTES];
        let (reply, reply_len) = match record.get(..len) {
            Some(r) if len > 0 => handle(robot, &mut started, r, &mut answer),
            _ => refuse(&mut answer, reject::LENGTH),
        };
        for (i, &b) in answer.iter().enumerate().take(reply_len) {
            unsafe { write_volatile(addr_of_mut!((*mb).bytes[i]), b) };
        }
        unsafe {
            write_volatile(addr_of_mut!((*mb).len), reply_len as u8);
            write_volatile(addr_of_mut!((*mb).state), reply);
        }
    }
}

/// Applies one record; returns the answer's state and length (written into `answer`).
#[inline(never)]
fn handle(
    robot: &mut Robot,
    started: &mut bool,
    record: &[u8],
    answer: &mut [u8; MAILBOX_BYTES],
) -> (u8, usize) {
    if record.first() == Some(&b'Q') {
        let Ok(header) = TraceHeader::decode(record) else {
            return refuse(answer, reject::HEADER);
        };
        // The deliberate bug of the `trace-fault` build: the seed passes through a `usize`,
        // which is 16 bits on the AVR (and 64 on the host, where nothing changes).
        #[cfg(feature = "trace-fault")]
        let seed = header.seed as usize as u64;
        #[cfg(not(feature = "trace-fault"))]
        let seed = header.seed;
        if robot.restart(header.params, seed, header.start).is_err() {
            return refuse(answer, reject::RESTART);
        }
        *started = true;
        return (state::STARTED, 0);
    }
    if !*started {
        return refuse(answer, reject::NOT_STARTED);
    }
    let Ok((input, _)) = TraceInput::decode(record) else {
        return refuse(answer, reject::INPUT);
    };
    let out = apply(robot, &input, ()).encode();
    answer[..TraceOutput::LEN].copy_from_slice(&out);
    (state::OUTPUT, TraceOutput::LEN)
}

fn refuse(answer: &mut [u8; MAILBOX_BYTES], why: u8) -> (u8, usize) {
    answer[0] = why;
    (state::REJECTED, 1)
}

const _OUTPUT_FITS: () =
    assert!(TraceOutput::LEN <= MAILBOX_BYTES && TraceInput::MAX_LEN <= MAILBOX_BYTES);
