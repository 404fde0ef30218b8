//! Kilobot runtime for the ATmega328P running the qs-core behaviour (replaces the C kilolib).
//!
//! Interrupts count ticks (Timer0), capture frames (comparator + Timer1) and honour BOOT;
//! everything else runs in the main loop (`runtime`): system messages, the behaviour,
//! transmission, motors, LED. This file: the entry point, the robot static, the panic handler.
#![no_std]
#![no_main]
#![feature(abi_avr_interrupt)]
#![feature(asm_experimental_arch)]
// Lets the `ROBOT` static match on `Result<Robot, _>` without a destructor call at compile time.
#![feature(const_precise_live_drops)]
// The trace-replay build has its own entry point: the hardware runtime below goes unused.
#![cfg_attr(feature = "trace-replay", allow(dead_code, unused_imports))]

mod adc;
mod calibration;
mod clock;
mod distance;
mod eeprom;
mod ir_rx;
mod ir_tx;
mod led;
mod mem;
mod motors;
mod ohc;
mod params;
mod power;
mod probe;
mod runtime;
#[cfg(feature = "trace-replay")]
mod trace_replay;

use clock::Clock;
use eeprom::{Eeprom, RobotData};
use ir_tx::IrTransmitter;
use led::Led;
use motors::Motors;
use qs_core::behaviour::{Behaviour, SingleSensor};
use qs_core::frame::FRAME_LEN;
use runtime::{Runtime, State};

/// The behaviour with the build-time protocol, linking only the build's walk and transmit
/// timing (`params::BuildVariants`). The trace replay takes every variant from its traces.
#[cfg(not(feature = "trace-replay"))]
pub(crate) type Robot = Behaviour<
    SingleSensor<params::TimeoutWordT, { params::BUFFER_CAPACITY }>,
    (),
    params::BuildVariants,
>;
#[cfg(feature = "trace-replay")]
pub(crate) type Robot =
    Behaviour<SingleSensor<params::TimeoutWordT, { params::BUFFER_CAPACITY }>, ()>;

/// The robot, built by the compiler from the build-time parameters (so it is `.data`, copied
/// from flash at reset) and restarted in place at RUN with this robot's uid and calibration.
/// Building it at run time instead put a second copy and the constructor's temporaries, about
/// 400 bytes, on the stack.
static mut ROBOT: Robot = match Robot::new_single(params::PARAMS, 0, 0) {
    Ok(r) => r,
    Err(_) => panic!("the QS_* build parameters do not make a robot"),
};

#[cfg(not(feature = "trace-replay"))]
#[avr_device::entry]
fn main() -> ! {
    let dp = match avr_device::atmega328p::Peripherals::take() {
        Some(dp) => dp,
        None => halt(),
    };
    avr_device::interrupt::disable();
    // Test-only (feature `mem-selftest`): check the mem routines, then stop.
    #[cfg(feature = "mem-selftest")]
    mem::selftest::run();
    if cfg!(feature = "mem-selftest") {
        halt();
    }
    // Watchdog off after a reset (kilolib's wdt_init).
    dp.CPU.mcusr().reset();
    dp.WDT
        .wdtcsr()
        .write(|w| w.wdce().set_bit().wde().set_bit());
    dp.WDT.wdtcsr().reset();
    power::ports_off();
    power::ports_on();

    let eeprom = Eeprom::new(dp.EEPROM);
    let data = RobotData::load(&eeprom);
    if data.osccal != 0xFF {
        dp.CPU.osccal().write(|w| w.set(data.osccal));
    }
    let clock = Clock::new(dp.TC0);
    let motors = Motors::new(dp.TC2);
    let rx = ir_rx::IrReceiver::new(dp.TC1, dp.AC);
    let mut rt = Runtime {
        rx,
        clock,
        eeprom,
        tx: IrTransmitter::new(data.tx_mask),
        data,
        motors,
        led: Led::new(),
        // SAFETY: the only reference to ROBOT, taken once here; interrupts never touch it.
        robot: unsafe { &mut *core::ptr::addr_of_mut!(ROBOT) },
        started: false,
        state: State::Idle,
        last_tick: 0,
        calib_motion: calibration::CalibMotion::Stop,
        calib_applied: None,
        calib_spin_until: 0,
        run_requested: false,
        #[cfg(feature = "send-messages")]
        test_messages_sent: 0,
    };
    probe::boot(
        rt.data.uid,
        core::mem::size_of::<Robot>() as u16,
        core::mem::size_of::<Runtime>() as u16,
    );
    // SAFETY: every peripheral and static the interrupts use is set up above.
    unsafe { avr_device::interrupt::enable() };
    loop {
        rt.step();
    }
}

/// Nothing left to do: interrupts off, loop (LED red if it was shown).
pub(crate) fn halt() -> ! {
    avr_device::interrupt::disable();
    loop {
        core::hint::spin_loop();
    }
}

/// Jumps to a flash byte address with interrupts off (kilolib calls these from its interrupt).
pub(crate) fn jump_to(address: u16) -> ! {
    avr_device::interrupt::disable();
    // SAFETY: interrupts are off and nothing returns here: the reset vector (0) or the
    // bootloader sets the machine up afresh. Z holds the word address.
    unsafe {
        core::arch::asm!("ijmp", in("Z") address >> 1, options(noreturn));
    }
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // Unreachable by construction: the test `firmware_no_panic` checks that no panic path is
    // linked into the ELF.
    halt()
}

#[allow(dead_code)]
const _FRAME_LEN_IS_12: () = assert!(FRAME_LEN == 12);
