//! A small record in SRAM for tests and debugging (read by simavr-kilobot through the ELF
//! symbol `FW_PROBE`): state, tick, counters and, with the feature `probe-frames`, the last
//! frame handed to the behaviour with its distance and amplitudes (zero without it).

use crate::distance::Amplitudes;
use qs_core::frame::FRAME_LEN;

#[repr(C)]
pub struct Probe {
    /// 0x4B ('K') once initialised.
    pub magic: u8,
    pub state: u8,
    pub ticks: u32,
    pub uid: u16,
    pub sent: u16,
    pub busy: u16,
    pub received: u16,
    pub dropped: u16,
    /// Frames lost because the receive mailbox was still full.
    pub overruns: u16,
    pub last_system: u8,
    pub last_distance: u8,
    pub last_high_gain: u16,
    pub last_low_gain: u16,
    pub last_frame: [u8; FRAME_LEN],
    /// size_of the behaviour and of the whole runtime state (on main's stack), bytes.
    pub robot_size: u16,
    pub runtime_size: u16,
    /// The receiver's other loss counters (`ir_rx::RxErrors`): framing, timeouts, collisions.
    pub framing: u16,
    pub timeouts: u16,
    pub collisions: u16,
}

#[no_mangle]
pub static mut FW_PROBE: Probe = Probe {
    magic: 0,
    state: 0,
    ticks: 0,
    uid: 0,
    sent: 0,
    busy: 0,
    received: 0,
    dropped: 0,
    overruns: 0,
    last_system: 0,
    last_distance: 0,
    last_high_gain: 0,
    last_low_gain: 0,
    last_frame: [0; FRAME_LEN],
    robot_size: 0,
    runtime_size: 0,
    framing: 0,
    timeouts: 0,
    collisions: 0,
};

fn probe() -> *mut Probe {
    core::ptr::addr_of_mut!(FW_PROBE)
}

// SAFETY (all below): the probe is written only from the main loop and read only by the
// simulator; volatile writes keep the stores in place.
pub fn boot(uid: u16, robot_size: u16, runtime_size: u16) {
    unsafe {
        core::ptr::addr_of_mut!((*probe()).robot_size).write_volatile(robot_size);
        core::ptr::addr_of_mut!((*probe()).runtime_size).write_volatile(runtime_size);
        core::ptr::addr_of_mut!((*probe()).uid).write_volatile(uid);
        core::ptr::addr_of_mut!((*probe()).magic).write_volatile(0x4B);
    }
}

pub fn state(state: u8, ticks: u32, errors: &crate::ir_rx::RxErrors) {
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
    unsafe { field.write_volatile(field.read_volatile().saturating_add(1)) }
}

pub fn sent() {
    bump(unsafe { core::ptr::addr_of_mut!((*probe()).sent) });
}

pub fn busy() {
    bump(unsafe { core::ptr::addr_of_mut!((*probe()).busy) });
}

pub fn dropped() {
    bump(unsafe { core::ptr::addr_of_mut!((*probe()).dropped) });
}

pub fn system(msg_type: u8) {
    unsafe { core::ptr::addr_of_mut!((*probe()).last_system).write_volatile(msg_type) }
}

/// A frame reached the behaviour. Its bytes, distance and amplitudes are kept only with the
/// feature `probe-frames`: the behaviour itself never reads the distance, so without the
/// capture the compiler drops the distance estimate (about 1 KB of flash) from the image.
pub fn received(bytes: &[u8; FRAME_LEN], distance: u8, a: Amplitudes) {
    bump(unsafe { core::ptr::addr_of_mut!((*probe()).received) });
    #[cfg(not(feature = "probe-frames"))]
    let _ = (bytes, distance, a);
    #[cfg(feature = "probe-frames")]
    unsafe {
        let p = probe();
        core::ptr::addr_of_mut!((*p).last_distance).write_volatile(distance);
        core::ptr::addr_of_mut!((*p).last_high_gain).write_volatile(a.high_gain);
        core::ptr::addr_of_mut!((*p).last_low_gain).write_volatile(a.low_gain);
        core::ptr::addr_of_mut!((*p).last_frame).write_volatile(*bytes);
    }
}
