//! Kilobot runtime for the ATmega328P running the qs-core behaviour (replaces the C kilolib).
//!
//! Interrupts only count ticks (Timer0) and capture frames (comparator + Timer1); everything
//! else runs here in the main loop: system messages, the behaviour, transmission, motors, LED.
#![no_std]
#![no_main]
#![feature(abi_avr_interrupt)]
#![feature(asm_experimental_arch)]
// Lets the `ROBOT` static match on `Result<Robot, _>` without a destructor call at compile time.
#![feature(const_precise_live_drops)]
// The trace-replay build has its own entry point: the hardware runtime below goes unused.
#![cfg_attr(feature = "trace-replay", allow(dead_code, unused_imports))]

mod adc;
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
mod probe;
#[cfg(feature = "trace-replay")]
mod trace_replay;

use avr_device::atmega328p::{PORTB, PORTC, PORTD};
use clock::{Clock, Delay};
use eeprom::{Eeprom, RobotData};
use embedded_hal::delay::DelayNs;
use ir_tx::IrTransmitter;
use led::Led;
use motors::Motors;
use ohc::{Calib, System};
use qs_core::behaviour::{Behaviour, SingleSensor};
use qs_core::frame::{Frame, FRAME_LEN};

/// The behaviour with the build-time protocol.
type Robot = Behaviour<SingleSensor<params::TimeoutWordT, { params::BUFFER_CAPACITY }>, ()>;

/// The robot, built by the compiler from the build-time parameters (so it is `.data`, copied
/// from flash at reset) and restarted in place at RUN with this robot's uid and calibration.
/// Building it at run time instead put a second copy and the constructor's temporaries, about
/// 400 bytes, on the stack.
static mut ROBOT: Robot = match Robot::new_single(params::PARAMS, 0, 0) {
    Ok(r) => r,
    Err(_) => panic!("the QS_* build parameters do not make a robot"),
};

/// kilolib's states (SETUP is folded into the first RUN).
#[derive(Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum State {
    Sleeping = 0,
    Idle = 1,
    Battery = 2,
    Running = 4,
    Charging = 5,
    /// Calibration and uid read-out driven by the OHC.
    Moving = 6,
    /// The build parameters and the EEPROM data were rejected: nothing runs.
    Error = 7,
}

/// What the calibration mode drives (kilolib's `cur_motion`).
#[derive(Clone, Copy, PartialEq, Eq)]
enum CalibMotion {
    Stop,
    Left,
    Right,
    Straight,
}

struct Runtime {
    clock: Clock,
    eeprom: Eeprom,
    data: RobotData,
    tx: IrTransmitter,
    rx: ir_rx::IrReceiver,
    motors: Motors,
    led: Led,
    robot: &'static mut Robot,
    /// RUN has set the robot up (kilolib's setup runs once).
    started: bool,
    state: State,
    last_tick: u32,
    calib_motion: CalibMotion,
    calib_applied: Option<CalibMotion>,
    calib_spin_until: u32,
    /// RUN arrived: start from `step`, not from inside `on_frame`, so that building the
    /// behaviour (the deepest stack of the firmware) does not sit on top of `on_frame`'s frame.
    run_requested: bool,
}

#[cfg(not(feature = "trace-replay"))]
#[avr_device::entry]
fn main() -> ! {
    let dp = match avr_device::atmega328p::Peripherals::take() {
        Some(dp) => dp,
        None => halt(),
    };
    avr_device::interrupt::disable();
    // Watchdog off after a reset (kilolib's wdt_init).
    dp.CPU.mcusr().write(|w| unsafe { w.bits(0) });
    dp.WDT.wdtcsr().write(|w| unsafe { w.bits(0x18) });
    dp.WDT.wdtcsr().write(|w| unsafe { w.bits(0) });
    ports_off();
    ports_on();

    let eeprom = Eeprom::new(dp.EEPROM);
    let data = RobotData::load(&eeprom);
    if data.osccal != 0xFF {
        dp.CPU.osccal().write(|w| unsafe { w.bits(data.osccal) });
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
        calib_motion: CalibMotion::Stop,
        calib_applied: None,
        calib_spin_until: 0,
        run_requested: false,
    };
    probe::boot(
        rt.data.uid,
        core::mem::size_of::<Robot>() as u16,
        core::mem::size_of::<Runtime>() as u16,
    );
    unsafe { avr_device::interrupt::enable() };
    loop {
        rt.step();
    }
}

/// kilolib `ports_off`.
fn ports_off() {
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
fn ports_on() {
    // SAFETY: at boot and after sleep, with interrupts off; only PD2 changes.
    let d = unsafe { PORTD::steal() };
    d.ddrd().modify(|_, w| w.pd2().set_bit());
    d.portd().modify(|_, w| w.pd2().set_bit());
}

/// Nothing left to do: interrupts off, loop (LED red if it was shown).
fn halt() -> ! {
    avr_device::interrupt::disable();
    loop {
        core::hint::spin_loop();
    }
}

/// Jumps to a flash byte address with interrupts off (kilolib calls these from its interrupt).
fn jump_to(address: u16) -> ! {
    avr_device::interrupt::disable();
    unsafe {
        core::arch::asm!("ijmp", in("Z") address >> 1, options(noreturn));
    }
}

impl Runtime {
    #[inline(never)]
    fn step(&mut self) {
        if let Some(raw) = self.rx.take() {
            self.on_frame(raw);
        }
        if self.run_requested {
            self.run_requested = false;
            self.start();
        }
        let now = self.clock.ticks();
        let new_tick = now != self.last_tick;
        self.last_tick = now;
        probe::state(self.state as u8, now, &self.rx.errors());
        match self.state {
            State::Running => self.run(now, new_tick),
            State::Idle => {
                // kilolib: green for 1 ms about every 200 ms; here 1 ms every 8 ticks (262 ms).
                let lit = now & 7 == 0 && self.clock.counts() & 0xFF < 8;
                self.led.set(0, if lit { 3 } else { 0 }, 0);
            }
            // One reading a tick: each takes ~200 cycles with interrupts off.
            State::Battery => {
                if new_tick {
                    self.show_battery();
                }
            }
            State::Charging => {
                // SAFETY: a read of the charger's status input PD0.
                let charging = unsafe { avr_device::atmega328p::PORTD::steal() }
                    .pind()
                    .read()
                    .pd0()
                    .bit_is_clear();
                let lit = charging && now & 7 == 0 && self.clock.counts() & 0xFF < 8;
                self.led.set(if lit { 1 } else { 0 }, 0, 0);
            }
            State::Moving => self.calibrate(),
            State::Sleeping => self.sleep(),
            State::Error => self.led.set(3, 0, 0),
        }
    }

    #[inline(never)]
    fn run(&mut self, now: u32, new_tick: bool) {
        if !self.started {
            self.state = State::Error;
            return;
        }
        let robot = &mut *self.robot;
        if new_tick {
            robot.on_tick(now);
            if robot.transmit_due(now) && !self.rx.busy() {
                let frame: Frame = robot.message();
                match self.tx.send(frame.bytes()) {
                    Ok(()) => {
                        robot.on_transmitted(now);
                        probe::sent();
                    }
                    Err(ir_tx::Busy) => {
                        let delay = robot.on_channel_busy(now);
                        self.clock.back_off(delay);
                        probe::busy();
                    }
                }
            }
        }
        self.motors.apply(robot.motors(), self.clock.counts());
        let c = robot.led();
        self.led.set(c.r, c.g, c.b);
    }

    /// The RUN message: build the behaviour once (kilolib's setup), then run it.
    #[inline(never)]
    fn start(&mut self) {
        if self.state == State::Running {
            return;
        }
        self.motors.on();
        if !self.started {
            let p = params::for_robot(self.data.uid, self.data.motors);
            let seed = u64::from(p.uid) ^ 0x4b69_6c6f_626f_7400; // "Kilobot"
                                                                 // Started at this tick: the sink's clock and the first broadcast count from here.
            if self.robot.restart(p, seed, self.clock.ticks()).is_err() {
                self.state = State::Error;
                return;
            }
            self.started = true;
        }
        self.state = State::Running;
    }

    #[inline(never)]
    fn on_frame(&mut self, raw: ir_rx::RawFrame) {
        let Ok(frame) = Frame::parse(&raw.bytes) else {
            probe::dropped();
            return;
        };
        if !frame.is_system() {
            if self.state == State::Running {
                if self.started {
                    let robot = &mut *self.robot;
                    let distance = distance::DistanceTables { eeprom: &self.eeprom }
                        .estimate_mm(raw.amplitudes);
                    let now = self.clock.ticks();
                    robot.on_frame(&raw.bytes, distance, (), now);
                    probe::received(&raw.bytes, distance, raw.amplitudes);
                }
            }
            return;
        }
        let msg = System::parse(frame.msg_type(), &frame.data());
        probe::system(frame.msg_type());
        if msg.stops_motors() {
            self.motors.off();
        }
        match msg {
            // Entered from the receive interrupt already (`ir_rx`), whatever the main loop does.
            System::Boot => {}
            System::Reset => jump_to(0),
            System::Sleep => self.state = State::Sleeping,
            System::Wakeup => self.state = State::Idle,
            System::Charge => self.state = State::Charging,
            System::Voltage => self.state = State::Battery,
            System::Run => self.run_requested = true,
            System::ReadUid(bit) => {
                self.enter_moving();
                self.calib_motion = if bit < 16 && self.data.uid & (1 << bit) != 0 {
                    CalibMotion::Left
                } else {
                    CalibMotion::Stop
                };
            }
            System::Calib(c) => self.on_calib(c),
            System::Ignored => {}
        }
    }

    #[inline(never)]
    fn enter_moving(&mut self) {
        if self.state != State::Moving {
            self.motors.on();
            self.led.set(0, 0, 0);
            self.calib_motion = CalibMotion::Stop;
            self.calib_applied = None;
            self.state = State::Moving;
        }
    }

    #[inline(never)]
    fn on_calib(&mut self, c: Calib) {
        let m = &mut self.data.motors;
        match c {
            Calib::Save => {
                if self.state == State::Moving {
                    self.data.store_calibration(&mut self.eeprom);
                    self.motors.off();
                    self.state = State::Idle;
                }
                return;
            }
            Calib::Uid(uid) => {
                self.data.uid = uid;
                self.calib_motion = CalibMotion::Stop;
            }
            Calib::TurnLeft(d) => {
                if self.calib_motion != CalibMotion::Left || m.turn_left != d {
                    self.calib_applied = None;
                    self.calib_motion = CalibMotion::Left;
                    m.turn_left = d;
                }
            }
            Calib::TurnRight(d) => {
                if self.calib_motion != CalibMotion::Right || m.turn_right != d {
                    self.calib_applied = None;
                    self.calib_motion = CalibMotion::Right;
                    m.turn_right = d;
                }
            }
            Calib::Straight { left, right } => {
                if self.calib_motion != CalibMotion::Straight
                    || m.straight_left != left
                    || m.straight_right != right
                {
                    self.calib_applied = None;
                    self.calib_motion = CalibMotion::Straight;
                    m.straight_left = left;
                    m.straight_right = right;
                }
            }
        }
        self.enter_moving();
    }

    /// kilolib's MOVING state: 15 ms at 255 on the motors a new motion runs, then its duties.
    #[inline(never)]
    fn calibrate(&mut self) {
        let m = self.data.motors;
        let (l, r) = match self.calib_motion {
            CalibMotion::Stop => (0, 0),
            CalibMotion::Left => (m.turn_left, 0),
            CalibMotion::Right => (0, m.turn_right),
            CalibMotion::Straight => (m.straight_left, m.straight_right),
        };
        let now = self.clock.counts();
        if self.calib_applied != Some(self.calib_motion) {
            self.calib_applied = Some(self.calib_motion);
            self.motors.set_raw(if l > 0 { 255 } else { 0 }, if r > 0 { 255 } else { 0 });
            self.calib_spin_until = now.wrapping_add(118);
        } else if now.wrapping_sub(self.calib_spin_until) < 0x8000_0000 {
            self.motors.set_raw(l, r);
        }
    }

    /// kilolib's BATTERY state: colour by the battery reading (ADC6).
    #[inline(never)]
    fn show_battery(&mut self) {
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
    fn sleep(&mut self) {
        // SAFETY: with interrupts off the watchdog and the sleep control are this function's.
        let (wdt, cpu) =
            unsafe { (avr_device::atmega328p::WDT::steal(), avr_device::atmega328p::CPU::steal()) };
        avr_device::interrupt::disable();
        self.rx.enable(false);
        adc::off();
        ports_off();
        self.motors.off();
        self.clock.pause(true);
        // Watchdog interrupt after 8 s (WDP3 | WDP0), timed change sequence.
        wdt.wdtcsr().write(|w| w.wdce().set_bit().wde().set_bit());
        wdt.wdtcsr().write(|w| w.wdie().set_bit().wdph().set_bit().wdpl().cycles_4k_1024k());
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
    wdt.wdtcsr().write(|w| unsafe { w.bits(0x18) });
    wdt.wdtcsr().write(|w| unsafe { w.bits(0) });
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // Unreachable by construction: the test `firmware_no_panic` checks that no panic path is
    // linked into the ELF.
    halt()
}

#[allow(dead_code)]
const _FRAME_LEN_IS_12: () = assert!(FRAME_LEN == 12);
