//! The ARK model: which robot gets a message when, and the frames that carry them.
//!
//! Each robot gets a message at most every max(`min_period`, N x `slot`) seconds (the overhead
//! controller takes a packet of 3 slots every 50 ms, so `slot` = 50 ms / 3). Messages are
//! encoded by `qs_core::ark` exactly as a real ARK host would send them, and the robots decode
//! them with their own code. Time is kept in integer microseconds. Two schedules
//! ([`ArkSchedule`]):
//! - **Authors** (their loop function `BestN_ALF.cpp`, default): every robot is served at the
//!   same instants, the first a period after the start. Its first message is an init (here:
//!   the threshold, [`ArkCommand::SetThreshold`]), its second its state
//!   ([`ArkCommand::SetCommitment`]), and from the third on position fixes, each robot in a
//!   frame of its own ([`IndividualFix`]: 2 cm cells and 24 degree sectors, floored). So the
//!   first fix comes with the third period: 3.0 s at N = 25, 5.1 s at N = 100 (10 steps/s).
//! - **Phased** (this project's earlier model): fixes only, each robot with its own random
//!   phase, three robots to a three-in-one message on the coarser [`PositionGrid`].

use qs_core::ark::{ArkCommand, ArkMessage, IndividualFix, PositionFix, PositionGrid, SLOTS};
use qs_core::params::Arena;
use qs_core::{Frame, RobotRng};
use rand_core::Rng;

/// The fix period for `n` robots, microseconds.
pub fn fix_period_us(n: usize, min_period_s: f64, slot_s: f64) -> u64 {
    let min = (min_period_s * 1e6).round() as u64;
    let per_robots = (n as f64 * slot_s * 1e6).round() as u64;
    min.max(per_robots).max(1)
}

/// When ARK serves the robots (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ArkSchedule {
    /// All robots together: init, state, then individual 2 cm fixes.
    #[default]
    Authors,
    /// Fixes only, random phases, three-in-one messages.
    Phased,
}

/// What ARK sends at start-up (the authors' schedule).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ArkStartup {
    /// The threshold sent in the init message, percent.
    pub tau_percent: u8,
}

/// When every robot's next message is due, and the encoder for them.
#[derive(Clone, Debug)]
pub struct ArkModel {
    schedule: ArkSchedule,
    period_us: u64,
    next_us: Vec<u64>,
    /// The earliest of `next_us` (u64::MAX without robots): before it nothing is due, and a
    /// step need not scan the robots.
    earliest_us: u64,
    /// Messages sent to each robot so far (the authors' schedule).
    sent: Vec<u32>,
    tau_percent: u8,
    grid: PositionGrid,
    due: Vec<u16>,
    /// Frames of the last call, with the robots each one addresses.
    pub frames: Vec<(Frame, [u16; SLOTS], u8)>,
}

impl ArkModel {
    /// Phased: robots get their first fix at a random moment within the first period
    /// (one draw each from `rng`). Authors: everyone a period after the start, no draw.
    pub fn new(
        n: usize,
        arena: Arena,
        period_us: u64,
        schedule: ArkSchedule,
        startup: ArkStartup,
        rng: &mut RobotRng,
    ) -> ArkModel {
        let next_us = match schedule {
            ArkSchedule::Phased => (0..n).map(|_| rng.next_u64() % period_us).collect(),
            ArkSchedule::Authors => vec![period_us; n],
        };
        ArkModel {
            schedule,
            period_us,
            earliest_us: next_us.iter().copied().min().unwrap_or(u64::MAX),
            next_us,
            sent: vec![0; n],
            tau_percent: startup.tau_percent,
            grid: PositionGrid::new(arena),
            due: Vec::with_capacity(n),
            frames: Vec::with_capacity(n),
        }
    }

    /// The fix period, microseconds.
    pub fn period_us(&self) -> u64 {
        self.period_us
    }

    /// Whether a message is due at `now_us` ([`ArkModel::fixes_due`] builds none before).
    pub fn any_due(&self, now_us: u64) -> bool {
        now_us >= self.earliest_us
    }

    /// Builds the frames for every message due up to `now_us`, from the poses (metres,
    /// radians) and commitments. Robots are served in index order (phased: 3 to a frame).
    pub fn fixes_due(
        &mut self,
        now_us: u64,
        x: &[f64],
        y: &[f64],
        heading: &[f64],
        committed: &[bool],
    ) {
        self.frames.clear();
        self.due.clear();
        if !self.any_due(now_us) {
            return;
        }
        for (i, next) in self.next_us.iter_mut().enumerate() {
            if *next <= now_us {
                self.due.push(i as u16);
                match self.schedule {
                    ArkSchedule::Phased => {
                        while *next <= now_us {
                            *next += self.period_us;
                        }
                    }
                    // The authors' loop function: served again once the period has passed
                    // since this message, whatever the step length.
                    ArkSchedule::Authors => *next = now_us + self.period_us,
                }
            }
        }
        self.earliest_us = self.next_us.iter().copied().min().unwrap_or(u64::MAX);
        if self.schedule == ArkSchedule::Authors {
            for &i in &self.due {
                let r = i as usize;
                let n = self.sent[r];
                self.sent[r] = n.saturating_add(1);
                let command = match n {
                    0 => ArkCommand::SetThreshold(self.tau_percent),
                    1 => ArkCommand::SetCommitment(committed[r]),
                    _ => {
                        let (x_mm, y_mm, angle) = tracked(x[r], y[r], heading[r]);
                        let fix = IndividualFix::quantise(i, x_mm, y_mm, angle);
                        // Ids below 1023 and sectors below 15: cannot fail.
                        if let Ok(frame) = fix.frame() {
                            self.frames.push((
                                frame,
                                [i, qs_core::ark::EMPTY_ID, qs_core::ark::EMPTY_ID],
                                1,
                            ));
                        }
                        continue;
                    }
                };
                let frame = if i < qs_core::ark::EMPTY_ID {
                    let mut msg = ArkMessage::new();
                    let _ = msg.push(i, command);
                    msg.frame()
                } else {
                    // Beyond the slots' 10-bit ids: the wide form, one robot a frame.
                    match qs_core::ark::wide_frame(i, command) {
                        Ok(frame) => frame,
                        Err(_) => continue,
                    }
                };
                self.frames.push((
                    frame,
                    [i, qs_core::ark::EMPTY_ID, qs_core::ark::EMPTY_ID],
                    1,
                ));
            }
            return;
        }
        // Robots the slots cannot address (ids from 1023 on) get a wide frame each.
        let narrow = self.due.partition_point(|&i| i < qs_core::ark::EMPTY_ID);
        for &i in &self.due[narrow..] {
            let r = i as usize;
            let (x_mm, y_mm, angle) = tracked(x[r], y[r], heading[r]);
            let fix = PositionFix::quantise(&self.grid, x_mm, y_mm, angle);
            if let Ok(frame) = qs_core::ark::wide_frame(i, ArkCommand::Position(fix)) {
                self.frames.push((
                    frame,
                    [i, qs_core::ark::EMPTY_ID, qs_core::ark::EMPTY_ID],
                    1,
                ));
            }
        }
        for chunk in self.due[..narrow].chunks(SLOTS) {
            let mut msg = ArkMessage::new();
            let mut ids = [qs_core::ark::EMPTY_ID; SLOTS];
            for (s, &i) in chunk.iter().enumerate() {
                let r = i as usize;
                let (x_mm, y_mm, angle) = tracked(x[r], y[r], heading[r]);
                let fix = PositionFix::quantise(&self.grid, x_mm, y_mm, angle);
                // Ids below 1023 and in-range fixes: cannot fail.
                let _ = msg.push(i, ArkCommand::Position(fix));
                ids[s] = i;
            }
            self.frames.push((msg.frame(), ids, chunk.len() as u8));
        }
    }
}

/// A tracked pose in ARK's units: mm (rounded to the camera's 1 mm pixel) and a binary
/// angle (65536 = one turn).
fn tracked(x: f64, y: f64, heading: f64) -> (u16, u16, u16) {
    let x_mm = (x * 1000.0).round().clamp(0.0, u16::MAX as f64) as u16;
    let y_mm = (y * 1000.0).round().clamp(0.0, u16::MAX as f64) as u16;
    let turn = heading.rem_euclid(core::f64::consts::TAU) / core::f64::consts::TAU;
    let angle = ((turn * 65536.0).round() as u32 & 0xFFFF) as u16;
    (x_mm, y_mm, angle)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn period_is_max_of_one_second_and_n_slots() {
        assert_eq!(fix_period_us(25, 1.0, 0.05 / 3.0), 1_000_000);
        assert_eq!(fix_period_us(60, 1.0, 0.05 / 3.0), 1_000_000);
        assert_eq!(fix_period_us(100, 1.0, 0.05 / 3.0), 1_666_667);
        assert_eq!(fix_period_us(300, 1.0, 0.05 / 3.0), 5_000_000);
    }

    #[test]
    fn every_robot_gets_one_fix_per_period() {
        for n in [25usize, 100] {
            let period = fix_period_us(n, 1.0, 0.05 / 3.0);
            let mut rng = RobotRng::seed_from_u64(7);
            let mut ark = ArkModel::new(
                n,
                Arena::LARGE,
                period,
                ArkSchedule::Phased,
                ArkStartup { tau_percent: 50 },
                &mut rng,
            );
            let (x, y, h) = (vec![0.5; n], vec![0.5; n], vec![0.0; n]);
            let mut fixes = vec![Vec::new(); n];
            let step = 100_000;
            for s in 1..=600u64 {
                ark.fixes_due(s * step, &x, &y, &h, &vec![false; n]);
                for (_, ids, len) in &ark.frames {
                    for &id in &ids[..*len as usize] {
                        fixes[id as usize].push(s * step);
                    }
                }
            }
            for f in &fixes {
                // 60 s: floor(60 s / period) or one more.
                let expect = 60_000_000 / period;
                assert!(
                    f.len() as u64 == expect || f.len() as u64 == expect + 1,
                    "{} fixes, period {period}",
                    f.len()
                );
                for w in f.windows(2) {
                    // Gaps are the period rounded to whole steps.
                    assert!(
                        w[1] - w[0] + step > period && w[1] - w[0] < period + step,
                        "gap {}",
                        w[1] - w[0]
                    );
                }
            }
        }
    }
}
