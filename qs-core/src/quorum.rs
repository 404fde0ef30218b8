//! The quorum bit b_q and the estimate it is computed from.
//!
//! b_q = |B| >= B_m  and  committed >= tau * counted, where `counted` is |B| minus the masked
//! entries. tau is a fraction `num / den` of integers, compared by cross-multiplication, so
//! tau = 0.57 means exactly 57/100 and no float rounding moves the boundary.

use crate::digest::{Digest, StateDigest};

/// A quorum threshold tau = num / den with 0 <= num <= den, den > 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Threshold {
    num: u16,
    den: u16,
}

impl Threshold {
    /// tau = num / den; `None` unless 0 < den and num <= den.
    pub const fn new(num: u16, den: u16) -> Option<Threshold> {
        if den == 0 || num > den {
            None
        } else {
            Some(Threshold { num, den })
        }
    }

    /// tau = percent / 100; `None` above 100.
    pub const fn from_percent(percent: u8) -> Option<Threshold> {
        Threshold::new(percent as u16, 100)
    }

    /// The numerator.
    pub const fn num(self) -> u16 {
        self.num
    }

    /// The denominator.
    pub const fn den(self) -> u16 {
        self.den
    }

    /// Whether `yes / total >= tau`, exactly.
    #[inline]
    pub const fn reached(self, yes: u16, total: u16) -> bool {
        (yes as u32) * (self.den as u32) >= (self.num as u32) * (total as u32)
    }
}

/// How a robot turns its estimate into b_q.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct QuorumRule {
    /// B_m: fewer stored messages than this means "not detected".
    pub min_messages: u8,
    /// The authors' code's variant: the robot counts its own state as one more message,
    /// (own + committed) >= tau (counted + 1).
    pub count_own_state: bool,
}

impl QuorumRule {
    /// The paper's rule with B_m = 5 and no own-state counting.
    pub const PAPER: QuorumRule = QuorumRule {
        min_messages: 5,
        count_own_state: false,
    };
}

/// What a robot knows: stored, counted (unmasked) and committed-among-counted messages.
///
/// Exposed as counts so a caller can evaluate many thresholds on one estimate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct QuorumEstimate {
    /// |B_i|.
    pub stored: u8,
    /// |B_i| minus the masked entries.
    pub counted: u8,
    /// Committed messages among the counted ones.
    pub committed: u8,
}

impl QuorumEstimate {
    /// The (yes, total) pair the threshold is applied to under `rule`.
    #[inline]
    const fn votes(self, rule: QuorumRule, own_committed: bool) -> (u16, u16) {
        if rule.count_own_state {
            (
                self.committed as u16 + own_committed as u16,
                self.counted as u16 + 1,
            )
        } else {
            (self.committed as u16, self.counted as u16)
        }
    }

    /// b_q for threshold `tau`.
    #[inline]
    pub const fn quorum(self, rule: QuorumRule, tau: Threshold, own_committed: bool) -> bool {
        if self.stored < rule.min_messages {
            return false;
        }
        let (yes, total) = self.votes(rule, own_committed);
        tau.reached(yes, total)
    }

    /// The largest `p` in 0..=100 with b_q true at tau = p/100, or `None` if b_q is false for
    /// every tau (too few messages). b_q(p/100) is then exactly `p <= max_percent`.
    ///
    /// Uses a division: meant for the simulator evaluating 51 thresholds at once, not for the
    /// firmware, which calls [`QuorumEstimate::quorum`].
    pub fn max_percent(self, rule: QuorumRule, own_committed: bool) -> Option<u8> {
        if self.stored < rule.min_messages {
            return None;
        }
        let (yes, total) = self.votes(rule, own_committed);
        if total == 0 {
            return Some(100);
        }
        Some(((yes as u32 * 100) / total as u32).min(100) as u8)
    }
}

impl StateDigest for Threshold {
    fn digest(&self, d: &mut Digest) {
        let Threshold { num, den } = self;
        d.put(num).put(den);
    }
}

impl StateDigest for QuorumRule {
    fn digest(&self, d: &mut Digest) {
        let QuorumRule {
            min_messages,
            count_own_state,
        } = self;
        d.put(min_messages).put(count_own_state);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn exact_at_percent_boundaries() {
        // 57 of 100 committed reaches 0.57 but not 0.58; floats would wobble here.
        let e = QuorumEstimate {
            stored: 100,
            counted: 100,
            committed: 57,
        };
        assert!(e.quorum(
            QuorumRule::PAPER,
            Threshold::from_percent(57).unwrap(),
            false
        ));
        assert!(!e.quorum(
            QuorumRule::PAPER,
            Threshold::from_percent(58).unwrap(),
            false
        ));
        // 0.29 * 100 = 28.999999999999996 in f64.
        let e = QuorumEstimate {
            stored: 100,
            counted: 100,
            committed: 29,
        };
        assert!(e.quorum(
            QuorumRule::PAPER,
            Threshold::from_percent(29).unwrap(),
            false
        ));
    }

    #[test]
    fn too_few_messages() {
        let e = QuorumEstimate {
            stored: 4,
            counted: 4,
            committed: 4,
        };
        assert!(!e.quorum(
            QuorumRule::PAPER,
            Threshold::from_percent(50).unwrap(),
            true
        ));
        assert_eq!(e.max_percent(QuorumRule::PAPER, true), None);
    }

    #[test]
    fn own_state_variant() {
        let rule = QuorumRule {
            min_messages: 5,
            count_own_state: true,
        };
        let e = QuorumEstimate {
            stored: 9,
            counted: 9,
            committed: 4,
        };
        let half = Threshold::from_percent(50).unwrap();
        assert!(e.quorum(rule, half, true)); // 5/10
        assert!(!e.quorum(rule, half, false)); // 4/10
    }

    #[test]
    fn invalid_thresholds() {
        assert_eq!(Threshold::from_percent(101), None);
        assert_eq!(Threshold::new(1, 0), None);
    }

    proptest! {
        #[test]
        fn max_percent_agrees_with_every_threshold(
            counted in 0u8..=255, frac in 0.0f64..=1.0, stored_extra in 0u8..50, own: bool, own_rule: bool,
        ) {
            let committed = (counted as f64 * frac) as u8;
            let stored = counted.saturating_add(stored_extra);
            let e = QuorumEstimate { stored, counted, committed };
            let rule = QuorumRule { min_messages: 5, count_own_state: own_rule };
            let max = e.max_percent(rule, own);
            for p in 0..=100u8 {
                let q = e.quorum(rule, Threshold::from_percent(p).unwrap(), own);
                prop_assert_eq!(q, max.is_some_and(|m| p <= m));
            }
        }
    }
}
