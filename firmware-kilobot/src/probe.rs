//! A small record in SRAM for tests and debugging (read by simavr-kilobot through the ELF
//! symbol `FW_PROBE`): state, tick, counters and, with the feature `probe-frames`, the last
//! frame handed to the behaviour with its distance and amplitudes (zero without it).

use crate::distance::Amplitudes;
use qs_core::abi::Probe;
use qs_core::frame::FRAME_LEN;

/// The record's layout is the ABI's (`qs_core::abi::Probe`), which the host reads.
#[no_mangle]
pub static mut FW_PROBE: Probe = Probe::ZERO;

fn probe() -> *mut Probe {
    core::ptr::addr_of_mut!(FW_PROBE)
}

pub fn boot(uid: u16, robot_size: u16, runtime_size: u16) {
    // SAFETY: FW_PROBE is written only here, from the main loop, and read only by the simulator between instructions; volatile stores through raw pointers, no reference is formed.
    unsafe {
        core::ptr::addr_of_mut!((*probe()).robot_size).write_volatile(robot_size);
        core::ptr::addr_of_mut!((*probe()).runtime_size).write_volatile(runtime_size);
        core::ptr::addr_of_mut!((*probe()).uid).write_volatile(uid);
        core::ptr::addr_of_mut!((*probe()).magic).write_volatile(Probe::MAGIC);
    }
}

pub fn state(state: u8, ticks: u32, errors: &crate::ir_rx::RxErrors) {
    // SAFETY: FW_PROBE is written only here, from the main loop, and read only by the simulator between instructions; volatile stores through raw pointers, no reference is formed.
    unsafe {
        let p = probe();
        core::ptr::addr_of_mut!((*p).overruns).write_volatile(errors.overruns);
        core::ptr::addr_of_mut!((*p).framing).write_volatile(errors.framing);
        core::ptr::addr_of_mut!((*p).timeouts).write_volatile(errors.timeouts);
        core::ptr::addr_of_mut!((*p).collisions).write_volatile(errors.collisions);
        core::ptr::addr_of_mut!((*probe()).state).write_volatile(state);
        core::ptr::addr_of_mut!((*probe()).ticks).write_volatile(ticks);
    }
}

fn bump(field: *mut u16) {
    // SAFETY: FW_PROBE is written only here, from the main loop, and read only by the simulator between instructions; volatile stores through raw pointers, no reference is formed.
    unsafe { field.write_volatile(field.read_volatile().saturating_add(1)) }
}

pub fn sent() {
    // SAFETY: FW_PROBE is written only here, from the main loop, and read only by the simulator between instructions; volatile stores through raw pointers, no reference is formed.
    bump(unsafe { core::ptr::addr_of_mut!((*probe()).sent) });
}

pub fn busy() {
    // SAFETY: FW_PROBE is written only here, from the main loop, and read only by the simulator between instructions; volatile stores through raw pointers, no reference is formed.
    bump(unsafe { core::ptr::addr_of_mut!((*probe()).busy) });
}

pub fn dropped() {
    // SAFETY: FW_PROBE is written only here, from the main loop, and read only by the simulator between instructions; volatile stores through raw pointers, no reference is formed.
    bump(unsafe { core::ptr::addr_of_mut!((*probe()).dropped) });
}

pub fn system(msg_type: u8) {
    // SAFETY: FW_PROBE is written only here, from the main loop, and read only by the simulator between instructions; volatile stores through raw pointers, no reference is formed.
    unsafe { core::ptr::addr_of_mut!((*probe()).last_system).write_volatile(msg_type) }
}

/// A frame reached the behaviour. Its bytes, distance and amplitudes are kept only with the
/// feature `probe-frames`: the behaviour itself never reads the distance, so without the
/// capture the compiler drops the distance estimate (about 1 KB of flash) from the image.
pub fn received(bytes: &[u8; FRAME_LEN], distance: u8, a: Amplitudes) {
    // SAFETY: FW_PROBE is written only here, from the main loop, and read only by the simulator between instructions; volatile stores through raw pointers, no reference is formed.
    bump(unsafe { core::ptr::addr_of_mut!((*probe()).received) });
    #[cfg(not(feature = "probe-frames"))]
    let _ = (bytes, distance, a);
    #[cfg(feature = "probe-frames")]
    // SAFETY: FW_PROBE is written only here, from the main loop, and read only by the simulator between instructions; volatile stores through raw pointers, no reference is formed.
    unsafe {
        let p = probe();
        core::ptr::addr_of_mut!((*p).last_distance).write_volatile(distance);
        core::ptr::addr_of_mut!((*p).last_high_gain).write_volatile(a.high_gain);
        core::ptr::addr_of_mut!((*p).last_low_gain).write_volatile(a.low_gain);
        core::ptr::addr_of_mut!((*p).last_frame).write_volatile(*bytes);
    }
}
