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
//!
//! With [`TxTiming::Authors`] the schedule is the authors' `talk()`: [`TransmitSchedule::poll`]
//! prepares a message once at least `period` ticks have passed since the previous one was
//! prepared (their `kilo_ticks > last_broadcast_ticks + 15`), the message stays prepared through
//! busy attempts until it is sent, and the period counts from the preparation, not from the
//! send. How often the runtime polls is then part of the timing: the firmware polls every main
//! loop pass, host-sim once per control step, as the authors' ARGoS runs did.

use crate::digest::{Digest, StateDigest};
use rand_core::Rng;

use core::marker::PhantomData;

use crate::params::{tx_timing_in_force, AllVariants, TxTiming, Variants};

/// kilolib's period: 16 kilo-ticks (~0.52 s).
pub const KILOLIB_PERIOD_TICKS: u8 = 16;

/// The broadcast schedule of one robot; `V` fixes the timing at build time when it names one.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TransmitSchedule<V = AllVariants> {
    /// As the parameters say (with a fixed `V`, equal to `V::TX_TIMING`).
    timing: TxTiming,
    /// [`TxTiming::Authors`]: a message is prepared and waits to be sent.
    prepared: bool,
    period: u8,
    /// Tick of the last successful send, or of the last busy attempt, or the start.
    last: u32,
    /// Ticks after `last` at which the next attempt is due.
    wait: u8,
    sent: u16,
    busy: u16,
    _variants: PhantomData<V>,
}

impl<V: Variants> TransmitSchedule<V> {
    /// A schedule whose first attempt is due `period` ticks after `start`
    /// (a period of 0 is taken as 1).
    pub const fn new(period: u8, start: u32) -> Self {
        Self::with_timing(TxTiming::Kilolib, period, start)
    }

    /// A schedule of the given timing. [`TxTiming::Kilolib`]: the first attempt is due
    /// `period` ticks after `start`. [`TxTiming::Authors`]: the first poll prepares at once
    /// (the authors' `last_broadcast_ticks` starts at 0).
    pub const fn with_timing(timing: TxTiming, period: u8, start: u32) -> Self {
        let period = if period == 0 { 1 } else { period };
        let last = match timing {
            TxTiming::Kilolib => start,
            TxTiming::Authors => start.wrapping_sub(period as u32),
        };
        TransmitSchedule {
            timing,
            prepared: false,
            period,
            last,
            wait: period,
            sent: 0,
            busy: 0,
            _variants: PhantomData,
        }
    }

    /// The timing in force: `V`'s when it fixes one (a constant the optimiser folds).
    const fn timing(&self) -> TxTiming {
        tx_timing_in_force::<V>(self.timing)
    }

    /// Whether an attempt is due at tick `now`. [`TxTiming::Authors`]: whether a message is
    /// prepared, or a poll at `now` would prepare one.
    pub const fn due(&self, now: u32) -> bool {
        self.prepared || now.wrapping_sub(self.last) >= self.wait as u32
    }

    /// The runtime asks at tick `now` whether a frame is ready; [`TxTiming::Authors`] prepares
    /// one here when its period has passed. [`TxTiming::Kilolib`]: the same as [`Self::due`].
    pub fn poll(&mut self, now: u32) -> bool {
        match self.timing() {
            TxTiming::Kilolib => self.due(now),
            TxTiming::Authors => {
                if !self.prepared && now.wrapping_sub(self.last) >= self.period as u32 {
                    self.prepared = true;
                    self.last = now;
                }
                self.prepared
            }
        }
    }

    /// The frame went out at tick `now`: the next attempt is a full period later
    /// ([`TxTiming::Authors`]: a period after it was prepared).
    pub fn sent(&mut self, now: u32) {
        if let TxTiming::Kilolib = self.timing() {
            self.last = now;
            self.wait = self.period;
        }
        self.prepared = false;
        self.sent = self.sent.saturating_add(1);
    }

    /// The channel was busy at tick `now`: retry at the next tick ([`TxTiming::Authors`]: the
    /// message stays prepared). Returns the random delay (timer counts, 0..=255) kilolib puts
    /// before that next interrupt.
    pub fn busy<R: Rng + ?Sized>(&mut self, now: u32, rng: &mut R) -> u8 {
        if let TxTiming::Kilolib = self.timing() {
            self.last = now;
            self.wait = 1;
        }
        self.busy = self.busy.saturating_add(1);
        (rng.next_u32() >> 24) as u8
    }

    /// Whether a message is prepared ([`TxTiming::Authors`]; always false for kilolib's).
    pub const fn prepared(&self) -> bool {
        self.prepared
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

impl<V> StateDigest for TransmitSchedule<V> {
    fn digest(&self, d: &mut Digest) {
        let TransmitSchedule {
            timing,
            prepared,
            period,
            last,
            wait,
            sent,
            busy,
            _variants,
        } = self;
        d.put(timing)
            .put(prepared)
            .put(period)
            .put(last)
            .put(wait)
            .put(sent)
            .put(busy);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RobotRng;

    #[test]
    fn every_sixteenth_tick() {
        let mut s: TransmitSchedule = TransmitSchedule::new(KILOLIB_PERIOD_TICKS, 0);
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
        let mut s: TransmitSchedule = TransmitSchedule::new(16, 100);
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
    fn authors_timing_counts_from_preparation() {
        let mut rng = RobotRng::seed_from_u64(3);
        let mut s: TransmitSchedule = TransmitSchedule::with_timing(TxTiming::Authors, 16, 100);
        assert!(s.poll(100), "the first poll prepares at once");
        // Busy for 7 ticks: stays prepared; sent at 107.
        for t in 100..107 {
            s.busy(t, &mut rng);
            assert!(s.poll(t + 1));
        }
        s.sent(107);
        // The next one is prepared 16 ticks after the previous preparation (100), not the send.
        assert!(!s.poll(115));
        assert!(s.poll(116));
        s.sent(116);
        // Polled only every 3 ticks (a control step): preparation at the first poll >= 132.
        let polls: [u32; 6] = [119, 122, 125, 128, 131, 134];
        let first = polls.iter().copied().find(|&t| s.poll(t));
        assert_eq!(first, Some(134));
        assert_eq!(s.sent_count(), 2);
        assert_eq!(s.busy_count(), 7);
    }

    #[test]
    fn across_the_tick_wrap() {
        let mut s: TransmitSchedule = TransmitSchedule::new(16, u32::MAX - 5);
        assert!(!s.due(u32::MAX));
        assert!(!s.due(9));
        assert!(s.due(10));
        s.sent(10);
        assert!(s.due(26));
    }
}
