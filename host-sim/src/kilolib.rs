//! The transmit clock of the simulated kilolib in the ARGoS Kilobot plugin the authors ran
//! (`kilo_tx_clock` in its `kilolib.c`): a platform detail, not a robot decision, so it lives
//! here and not in qs-core.
//!
//! Every control step the clock advances by the step length, except in the step that reports
//! a successful send, which resets it to 0. A new attempt may begin only once the clock exceeds
//! the transmit period (100 ms); an attempt that lost contention keeps retrying every step. At
//! 10 steps per second a robot therefore attempts again at the earliest 3 steps after a
//! success. [`TxClock::always_ready`] turns the clock off (this project's earlier model).

/// Per-robot transmit clocks.
#[derive(Clone, Debug)]
pub struct TxClock {
    enabled: bool,
    step_us: u64,
    period_us: u64,
    clock_us: Vec<u64>,
    just_sent: Vec<bool>,
    attempting: Vec<bool>,
}

/// The simulated kilolib's transmit period (`kilo_tx_period`), microseconds.
pub const ARGOS_TX_PERIOD_US: u64 = 100_000;

impl TxClock {
    /// Clocks for `n` robots with steps of `step_us`.
    pub fn new(n: usize, step_us: u64) -> TxClock {
        TxClock {
            enabled: true,
            step_us,
            period_us: ARGOS_TX_PERIOD_US,
            clock_us: vec![0; n],
            just_sent: vec![false; n],
            attempting: vec![false; n],
        }
    }

    /// No clock: every robot may attempt whenever its behaviour has a frame.
    pub fn always_ready(n: usize) -> TxClock {
        TxClock {
            enabled: false,
            ..TxClock::new(n, 1)
        }
    }

    /// The start of a control step (kilolib's `preloop`).
    pub fn step(&mut self) {
        if !self.enabled {
            return;
        }
        for (c, s) in self.clock_us.iter_mut().zip(self.just_sent.iter_mut()) {
            if *s {
                *c = 0;
                *s = false;
            } else {
                *c = c.saturating_add(self.step_us);
            }
        }
    }

    /// Whether robot `i` may put a frame on the air in this step.
    pub fn ready(&self, i: usize) -> bool {
        !self.enabled || self.attempting[i] || self.clock_us[i] > self.period_us
    }

    /// Robot `i`'s frame went out in this step.
    pub fn sent(&mut self, i: usize) {
        self.attempting[i] = false;
        self.just_sent[i] = true;
    }

    /// Robot `i` lost contention in this step: it retries at the next.
    pub fn busy(&mut self, i: usize) {
        self.attempting[i] = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_steps_after_a_success_at_10_hz() {
        let mut c = TxClock::new(1, 100_000);
        c.step();
        assert!(!c.ready(0), "100 ms is not above the period");
        c.step();
        assert!(c.ready(0));
        c.sent(0); // step s
        for _ in 0..2 {
            c.step(); // s + 1 (reset), s + 2 (100 ms)
            assert!(!c.ready(0));
        }
        c.step(); // s + 3
        assert!(c.ready(0));
        c.busy(0);
        c.step();
        assert!(c.ready(0), "a lost attempt retries at once");
    }
}
