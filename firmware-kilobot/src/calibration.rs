//! Calibration driven by the overhead controller (kilolib's MOVING state): CALIB and READUID.

use crate::ohc::Calib;
use crate::runtime::{Runtime, State};

/// What the calibration mode drives (kilolib's `cur_motion`).
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum CalibMotion {
    Stop,
    Left,
    Right,
    Straight,
}

impl Runtime {
    #[inline(never)]
    pub(crate) fn enter_moving(&mut self) {
        if self.state != State::Moving {
            self.motors.on();
            self.led.set(0, 0, 0);
            self.calib_motion = CalibMotion::Stop;
            self.calib_applied = None;
            self.state = State::Moving;
        }
    }

    #[inline(never)]
    pub(crate) fn on_calib(&mut self, c: Calib) {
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
    pub(crate) fn calibrate(&mut self) {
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
            self.motors
                .set_raw(if l > 0 { 255 } else { 0 }, if r > 0 { 255 } else { 0 });
            self.calib_spin_until = now.wrapping_add(118);
        } else if now.wrapping_sub(self.calib_spin_until) < 0x8000_0000 {
            self.motors.set_raw(l, r);
        }
    }
}
