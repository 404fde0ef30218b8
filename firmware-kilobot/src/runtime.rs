//! The main loop's state machine (kilolib's states): system messages, the behaviour's ticks,
//! frames and broadcasts, motors and LED.

use crate::calibration::CalibMotion;
use crate::clock::Clock;
#[cfg(feature = "probe-frames")]
use crate::distance;
use crate::eeprom::{Eeprom, RobotData};
use crate::ir_rx;
use crate::ir_tx::{self, IrTransmitter};
use crate::led::Led;
use crate::motors::Motors;
use crate::ohc::System;
use crate::{jump_to, params, probe, Robot};
use qs_core::behaviour::{DropReason, FrameOutcome};
use qs_core::frame::{message_type, Frame};

/// kilolib's states (SETUP is folded into the first RUN).
#[derive(Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum State {
    Sleeping = qs_core::abi::state::SLEEPING,
    Idle = qs_core::abi::state::IDLE,
    Battery = qs_core::abi::state::BATTERY,
    Running = qs_core::abi::state::RUNNING,
    Charging = qs_core::abi::state::CHARGING,
    /// Calibration and uid read-out driven by the OHC.
    Moving = qs_core::abi::state::MOVING,
    /// The build parameters and the EEPROM data were rejected: nothing runs.
    Error = qs_core::abi::state::ERROR,
}

pub(crate) struct Runtime {
    pub(crate) clock: Clock,
    pub(crate) eeprom: Eeprom,
    pub(crate) data: RobotData,
    pub(crate) tx: IrTransmitter,
    pub(crate) rx: ir_rx::IrReceiver,
    pub(crate) motors: Motors,
    pub(crate) led: Led,
    pub(crate) robot: &'static mut Robot,
    /// RUN has set the robot up (kilolib's setup runs once).
    pub(crate) started: bool,
    pub(crate) state: State,
    pub(crate) last_tick: u32,
    pub(crate) calib_motion: CalibMotion,
    pub(crate) calib_applied: Option<CalibMotion>,
    pub(crate) calib_spin_until: u32,
    /// RUN arrived: start from `step`, not from inside `on_frame`, so that building the
    /// behaviour (the deepest stack of the firmware) does not sit on top of `on_frame`'s frame.
    pub(crate) run_requested: bool,
    /// Feature `send-messages`: how many of `QS_TX_MESSAGES` went out.
    #[cfg(feature = "send-messages")]
    pub(crate) test_messages_sent: u8,
}

impl Runtime {
    #[inline(never)]
    pub(crate) fn step(&mut self) {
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
            if robot.poll_transmit(now) && !self.rx.busy() {
                #[cfg(not(feature = "send-messages"))]
                let frame: Frame = robot.message();
                #[cfg(feature = "send-messages")]
                let Some(frame) = test_message(self.test_messages_sent) else {
                    return;
                };
                match self.tx.send(frame.bytes()) {
                    Ok(()) => {
                        robot.on_transmitted(now);
                        probe::sent();
                        #[cfg(feature = "send-messages")]
                        {
                            self.test_messages_sent += 1;
                        }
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
            let seed = qs_core::abi::robot_seed(p.uid);
            // Started at this tick: the sink's clock and the first broadcast count from here.
            if self.robot.restart(p, seed, self.clock.ticks()).is_err() {
                self.state = State::Error;
                return;
            }
            self.started = true;
        }
        self.state = State::Running;
        // Test-only (feature `stuck-after-run`): a program that hangs, interrupts on.
        #[cfg(feature = "stuck-after-run")]
        loop {
            core::hint::spin_loop();
        }
    }

    #[inline(never)]
    fn on_frame(&mut self, raw: ir_rx::RawFrame) {
        // A robot's frame while running goes straight to the behaviour, which checks its CRC
        // (checking it here as well cost 490 cycles a frame).
        if raw.bytes[9] < message_type::SYSTEM_FIRST && self.state == State::Running && self.started
        {
            let robot = &mut *self.robot;
            // The paper's protocols count every message heard and the behaviour ignores the
            // distance, so only the probe-frames build (which records it) estimates it: the
            // estimate's EEPROM reads cost 830 cycles a frame.
            #[cfg(feature = "probe-frames")]
            let distance = distance::DistanceTables {
                eeprom: &self.eeprom,
            }
            .estimate_mm(raw.amplitudes);
            #[cfg(not(feature = "probe-frames"))]
            let distance = 0;
            let now = self.clock.ticks();
            match robot.on_frame(&raw.bytes, distance, (), now) {
                FrameOutcome::Dropped(DropReason::BadCrc) => probe::dropped(),
                _ => probe::received(&raw.bytes, distance, raw.amplitudes),
            }
            return;
        }
        let Ok(frame) = Frame::parse(&raw.bytes) else {
            probe::dropped();
            return;
        };
        if !frame.is_system() {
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
}

/// Feature `send-messages`: message `index` of `QS_TX_MESSAGES`, CRC computed; `None` once all
/// went out (the test build then returns before the motors and LED, which it does not need).
#[cfg(feature = "send-messages")]
fn test_message(index: u8) -> Option<Frame> {
    let m = params::TX_MESSAGES.get(index as usize)?;
    let mut data = [0u8; 9];
    data.copy_from_slice(&m[..9]);
    Some(Frame::new(data, m[9]))
}
