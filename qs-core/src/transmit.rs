//! When a robot broadcasts: kilolib's transmit schedule, in kilo-ticks, without a timer.
//!
//! kilolib's Timer0 interrupt fires every tick (255 timer counts at clk/1024, ~32.8 ms) and adds
//! 255 counts to a transmit clock; it tries to send once the clock passes 3906 counts (0.5 s),
//! i.e. on the 16th tick after the last successful send (~0.52 s, "twice a second"). A busy
//! channel (carrier sensed) makes the next interrupt come after a random 0-255 counts instead of
//! 255, so the retry happens within the next tick, at a random moment inside it. The tick count
//! itself advances with that shortened interrupt.
//!
//! Here: [`TransmitSchedule::due`] says whether an attempt is due at tick `now`;
//! [`TransmitSchedule::sent`] restarts the period; [`TransmitSchedule::busy`] makes the next
//! attempt due one tick later and returns the random sub-tick delay in timer counts (0..=255),
//! which the firmware loads into the timer compare register and which the simulator may use
//! to order retries within a tick. Elapsed times are wrapping differences, so the schedule is
//! right across the u32 tick wrap and wherever the tick counter starts.

use rand_core::Rng;
use crate::digest::{Digest, StateDigest};

/// kilolib's period: 16 kilo-ticks (~0.52 s).
pub const KILOLIB_PERIOD_TICKS: u8 = 16;

/// The broadcast schedule of one robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TransmitSchedule {
    period: u8,
    /// Tick of the last successful send, or of the last busy attempt, or the start.
    last: u32,
    /// Ticks after `last` at which the next attempt is due.
    wait: u8,
    sent: u16,
    busy: u16,
}

impl TransmitSchedule {
    /// A schedule whose first attempt is due `period` ticks after `start`
    /// (a period of 0 is taken as 1).
    pub const fn new(period: u8, start: u32) -> TransmitSchedule {
        let period = if period == 0 { 1 } else { period };
        TransmitSchedule { period, last: start, wait: period, sent: 0, busy: 0 }
    }

    /// Whether an attempt is due at tick `now`.
    pub const fn due(&self, now: u32) -> bool {
        now.wrapping_sub(self.last) >= self.wait as u32
    }

    /// The frame went out at tick `now`: the next attempt is a full period later.
    pub fn sent(&mut self, now: u32) {
        self.last = now;
        self.wait = self.period;
        self.sent = self.sent.saturating_add(1);
    }

    /// The channel was busy at tick `now`: retry at the next tick. Returns the random delay
    /// (timer counts, 0..=255) kilolib puts before that next interrupt.
    pub fn busy<R: Rng + ?Sized>(&mut self, now: u32, rng: &mut R) -> u8 {
        self.last = now;
        self.wait = 1;
        self.busy = self.busy.saturating_add(1);
        (rng.next_u32() >> 24) as u8
    }

    /// The period, kilo-ticks.
    pub const fn period(&self) -> u8 {
        self.period
    }

    /// Successful sends so far (saturating).
    pub const fn sent_count(&self) -> u16 {
        self.sent
    }

    /// Busy-channel attempts so far (saturating).
    pub const fn busy_count(&self) -> u16 {
        self.busy
    }
}

impl StateDigest for TransmitSchedule {
    fn digest(&self, d: &mut Digest) {
        let TransmitSchedule { period, last, wait, sent, busy } = self;
        d.put(period).put(last).put(wait).put(sent).put(busy);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RobotRng;

    #[test]
    fn every_sixteenth_tick() {
        let mut s = TransmitSchedule::new(KILOLIB_PERIOD_TICKS, 0);
        let mut sends = 0u32;
        let mut last = 0;
        for now in 0..31 * 60 {
            if s.due(now) {
                if sends > 0 {
                    assert_eq!(now - last, 16);
                }
                s.sent(now);
                last = now;
                sends += 1;
            }
        }
        // 1860 ticks / 16 = 116.25 -> 116 sends in 60 s: 1.93 per second.
        assert_eq!(sends, 116);
    }

    #[test]
    fn busy_retries_next_tick_with_random_delay() {
        let mut rng = RobotRng::seed_from_u64(9);
        let mut s = TransmitSchedule::new(16, 100);
        assert!(!s.due(115));
        assert!(s.due(116));
        let mut delays = [0u16; 256];
        for i in 0..2560u32 {
            let now = 116 + i;
            assert!(s.due(now));
            delays[s.busy(now, &mut rng) as usize] += 1;
            assert!(!s.due(now));
        }
        // The delay is spread over its range, not constant.
        assert!(delays.iter().filter(|&&c| c > 0).count() > 200);
        s.sent(5000);
        assert!(!s.due(5015) && s.due(5016));
    }

    #[test]
    fn across_the_tick_wrap() {
        let mut s = TransmitSchedule::new(16, u32::MAX - 5);
        assert!(!s.due(u32::MAX));
        assert!(!s.due(9));
        assert!(s.due(10));
        s.sent(10);
        assert!(s.due(26));
    }
}
