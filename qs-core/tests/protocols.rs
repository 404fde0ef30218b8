//! Property tests of the protocols against a plain reference model.
//!
//! The reference stores *remaining* timeouts, decrements every one of them every unit, and
//! keeps a `Vec` in the documented order. The real buffer stores wrapping expiry stamps and
//! touches only expiring entries; the tests require identical contents, order, evictions and
//! estimates after every step.

use proptest::prelude::*;
use qs_core::buffer::{Entry, Mask, MessageBuffer, Tally};
use qs_core::protocol::{Protocol, ProtocolConfig, QuorumSensor};
use qs_core::timeout::{TimeBase, TimeoutMean};
use qs_core::{QuorumRule, RobotRng, Threshold};

/// The count-down model: (committed, remaining, tag), lowest remaining first.
#[derive(Clone, Debug, Default)]
struct Reference {
    entries: Vec<(bool, u16, u32)>,
    cap: usize,
}

impl Reference {
    fn advance(&mut self, units: u32) {
        for _ in 0..units.min(70_000) {
            for e in &mut self.entries {
                e.1 = e.1.saturating_sub(1);
            }
        }
    }
    fn insert(&mut self, committed: bool, remaining: u16, tag: u32) -> Option<(bool, u32)> {
        let evicted = if self.entries.len() == self.cap {
            let e = self.entries.remove(0);
            Some((e.0, e.2))
        } else {
            None
        };
        let pos = self.entries.iter().take_while(|e| e.1 <= remaining).count();
        self.entries.insert(pos, (committed, remaining, tag));
        evicted
    }
    fn fifo(&mut self, committed: bool, tag: u32) -> Option<(bool, u32)> {
        let evicted = if self.entries.len() == self.cap {
            let e = self.entries.remove(0);
            Some((e.0, e.2))
        } else {
            None
        };
        self.entries.push((committed, 0, tag));
        evicted
    }
    fn masked(&self, mask: Mask) -> usize {
        mask.masked(self.entries.len() as u8, self.cap as u8) as usize
    }
}

/// A tally that keeps the counted multiset by tag, to compare with the buffer's counted slice.
#[derive(Default)]
struct CountedTags(Vec<u32>);

impl<W: qs_core::TimeoutWord> Tally<W, u32> for CountedTags {
    fn count(&mut self, e: &Entry<W, u32>) {
        self.0.push(e.tag);
    }
    fn uncount(&mut self, e: &Entry<W, u32>) {
        let i = self
            .0
            .iter()
            .position(|&t| t == e.tag)
            .expect("uncount of an uncounted entry");
        self.0.swap_remove(i);
    }
}

#[derive(Clone, Debug)]
enum Op {
    Advance(u32),
    Insert(bool, u16),
    Fifo(bool),
}

fn ops(max_timeout: u16, fifo: bool) -> impl Strategy<Value = Vec<Op>> {
    let step = prop_oneof![
        3 => (0u32..40).prop_map(Op::Advance),
        1 => (0u32..100_000).prop_map(Op::Advance),
        4 => (any::<bool>(), 0..=max_timeout).prop_map(|(c, t)| Op::Insert(c, t)),
        1 => (any::<bool>(), 0u16..3).prop_map(|(c, t)| Op::Insert(c, t)),
    ];
    let fifo_step = prop_oneof![
        1 => (0u32..1000).prop_map(Op::Advance),
        3 => any::<bool>().prop_map(Op::Fifo),
    ];
    if fifo {
        proptest::collection::vec(fifo_step, 0..300).boxed()
    } else {
        proptest::collection::vec(step, 0..300).boxed()
    }
}

fn check_against_reference<W: qs_core::TimeoutWord, const CAP: usize>(
    bits: u8,
    mask: Mask,
    ops: &[Op],
) -> Result<(), TestCaseError> {
    let base = TimeBase { bits, shift: 0 };
    let mut buf: MessageBuffer<W, u32, CAP> = MessageBuffer::new(base, mask);
    let mut reference = Reference {
        entries: Vec::new(),
        cap: CAP,
    };
    let mut tally = CountedTags::default();
    let max = base.max_units();
    for (tag, op) in ops.iter().enumerate() {
        let tag = tag as u32;
        match *op {
            Op::Advance(u) => {
                buf.advance(u);
                reference.advance(u);
            }
            Op::Insert(c, t) => {
                let t = t.min(max);
                let got = buf
                    .insert(c, tag, t, &mut tally)
                    .map(|e| (e.committed(), e.tag));
                let want = reference.insert(c, t, tag);
                prop_assert_eq!(got, want, "evicted entry");
            }
            Op::Fifo(c) => {
                let got = buf
                    .push_newest(c, tag, &mut tally)
                    .map(|e| (e.committed(), e.tag));
                prop_assert_eq!(got, reference.fifo(c, tag));
            }
        }
        // Same contents, same order, same remaining timeouts.
        prop_assert!(buf.len() as usize <= CAP);
        let ours: Vec<(bool, u16, u32)> = buf
            .entries()
            .iter()
            .enumerate()
            .map(|(i, e)| (e.committed(), buf.remaining(i), e.tag))
            .collect();
        prop_assert_eq!(&ours, &reference.entries);
        // Ordered by remaining timeout.
        prop_assert!(ours.windows(2).all(|w| w[0].1 <= w[1].1));
        // The masked prefix and the counted set reported through the tally.
        let m = reference.masked(mask);
        prop_assert_eq!(buf.masked() as usize, m);
        let mut counted: Vec<u32> = buf.counted().iter().map(|e| e.tag).collect();
        let mut want: Vec<u32> = reference.entries[m..].iter().map(|e| e.2).collect();
        counted.sort_unstable();
        want.sort_unstable();
        prop_assert_eq!(&counted, &want);
        let mut tallied = tally.0.clone();
        tallied.sort_unstable();
        prop_assert_eq!(&tallied, &want, "tally out of step with the counted set");
        if buf.is_full() {
            if let Mask::WhenFull(k) = mask {
                prop_assert_eq!(buf.counted().len(), CAP - k as usize, "counted = |B| - k");
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn stamps_equal_countdown_bt15(ops in ops(32_767, false)) {
        check_against_reference::<u16, 24>(15, Mask::None, &ops)?;
    }

    #[test]
    fn stamps_equal_countdown_bt7(ops in ops(127, false)) {
        check_against_reference::<u8, 24>(7, Mask::None, &ops)?;
    }

    #[test]
    fn stamps_equal_countdown_small_bt(ops in ops(7, false)) {
        check_against_reference::<u8, 9>(3, Mask::None, &ops)?;
    }

    #[test]
    fn masked_when_full(ops in ops(200, false), k in 0u8..9) {
        check_against_reference::<u16, 9>(10, Mask::WhenFull(k), &ops)?;
    }

    #[test]
    fn masked_when_above_k(ops in ops(200, false), k in 0u8..9) {
        check_against_reference::<u16, 9>(10, Mask::WhenAbove(k), &ops)?;
    }

    #[test]
    fn masked_big_buffer(ops in ops(32_767, false), k in 0u8..40) {
        check_against_reference::<u16, 99>(15, Mask::WhenFull(k), &ops)?;
    }

    #[test]
    fn fifo_equals_reference(ops in ops(0, true)) {
        check_against_reference::<u8, 24>(7, Mask::None, &ops)?;
    }

    /// The evicted entry always has the lowest remaining timeout of those stored.
    #[test]
    fn evicts_a_lowest(ops in ops(1000, false)) {
        let base = TimeBase { bits: 15, shift: 0 };
        let mut buf: MessageBuffer<u16, u32, 12> = MessageBuffer::new(base, Mask::None);
        for (tag, op) in ops.iter().enumerate() {
            match *op {
                Op::Advance(u) => buf.advance(u),
                Op::Insert(c, t) => {
                    let lowest = (0..buf.len() as usize).map(|i| buf.remaining(i)).min();
                    let first = buf.remaining(0);
                    let full = buf.is_full();
                    let ev = buf.insert(c, tag as u32, t, &mut ());
                    prop_assert_eq!(ev.is_some(), full);
                    if full {
                        prop_assert_eq!(Some(first), lowest);
                    }
                }
                _ => {}
            }
        }
    }

    /// AN (FIFO) and AN_t with T_m = 0 make the same decisions on the same message stream.
    #[test]
    fn an_equals_ant_with_zero_mean(
        stream in proptest::collection::vec((any::<bool>(), 0u32..40), 0..400),
        seed: u64,
    ) {
        let base = TimeBase { bits: 15, shift: 0 };
        let an = ProtocolConfig { protocol: Protocol::An, time_base: base };
        let ant0 = ProtocolConfig { protocol: Protocol::AnT { mean: TimeoutMean::ZERO }, time_base: base };
        let mut a: QuorumSensor<u16, u32, 24> = QuorumSensor::new(an, 0).unwrap();
        let mut b: QuorumSensor<u16, u32, 24> = QuorumSensor::new(ant0, 0).unwrap();
        let mut rng_a = RobotRng::seed_from_u64(seed);
        let mut rng_b = RobotRng::seed_from_u64(seed ^ 1);
        let mut now = 0u32;
        for (i, &(c, dt)) in stream.iter().enumerate() {
            now = now.wrapping_add(dt);
            a.receive(c, i as u32, now, &mut rng_a, &mut ());
            b.receive(c, i as u32, now, &mut rng_b, &mut ());
            prop_assert_eq!(a.estimate(), b.estimate());
            let tags_a: Vec<u32> = a.buffer().entries().iter().map(|e| e.tag).collect();
            let tags_b: Vec<u32> = b.buffer().entries().iter().map(|e| e.tag).collect();
            prop_assert_eq!(tags_a, tags_b);
            for p in 50..=100 {
                let tau = Threshold::from_percent(p).unwrap();
                prop_assert_eq!(
                    a.estimate().quorum(QuorumRule::PAPER, tau, false),
                    b.estimate().quorum(QuorumRule::PAPER, tau, false)
                );
            }
        }
    }

    /// The sensor's incremental committed count equals a recount of the counted entries.
    #[test]
    fn estimate_equals_recount(
        stream in proptest::collection::vec((any::<bool>(), 0u32..200), 0..400),
        k in 0u8..20, seed: u64, t_m in 0u16..700,
    ) {
        let base = TimeBase { bits: 15, shift: 0 };
        let mean = TimeoutMean::from_seconds(t_m, base).unwrap();
        let cfg = ProtocolConfig {
            protocol: Protocol::AnTk { mean, k, mask_when_above_k: false },
            time_base: base,
        };
        let mut s: QuorumSensor<u16, (), 24> = QuorumSensor::new(cfg, 0).unwrap();
        let mut rng = RobotRng::seed_from_u64(seed);
        let mut now = 0u32;
        for &(c, dt) in &stream {
            now = now.wrapping_add(dt);
            s.receive(c, (), now, &mut rng, &mut ());
            let e = s.estimate();
            let counted = s.buffer().counted();
            prop_assert_eq!(e.counted as usize, counted.len());
            prop_assert_eq!(e.committed as usize, counted.iter().filter(|x| x.committed()).count());
            prop_assert_eq!(e.stored, s.buffer().len());
            if s.buffer().is_full() {
                prop_assert_eq!(e.counted, 24 - k);
            }
        }
    }
}

/// Runs the same receptions and ticks on two sensors, one `offset` kilo-ticks after the other
/// (mod 2^32), and requires the same buffer after every step. `offset` is a whole number of
/// units, so both see the same unit boundaries; the later run crosses the u32 tick wrap.
fn same_run_shifted(shift: u8, offset: u32) {
    let base = TimeBase { bits: 15, shift };
    let mean = TimeoutMean::from_seconds(20, base).unwrap();
    let cfg = ProtocolConfig {
        protocol: Protocol::AnT { mean },
        time_base: base,
    };
    let mut plain: QuorumSensor<u16, u32, 16> = QuorumSensor::new(cfg, 0).unwrap();
    let mut shifted: QuorumSensor<u16, u32, 16> = QuorumSensor::new(cfg, offset).unwrap();
    let (mut rng_a, mut rng_b) = (RobotRng::seed_from_u64(7), RobotRng::seed_from_u64(7));
    let contents = |s: &MessageBuffer<u16, u32, 16>| -> Vec<(bool, u16, u32)> {
        (0..s.len() as usize)
            .map(|i| {
                (
                    s.entries()[i].committed(),
                    s.remaining(i),
                    s.entries()[i].tag,
                )
            })
            .collect()
    };
    let (mut steps, mut saw_expired, mut saw_live) = (0u32, false, false);
    // 40,000 ticks, a reception every 60 (T_m is 620 ticks), so entries expire, the buffer
    // fills and (for the shifted run) the counter wraps in the middle.
    for t in (0u32..40_000).step_by(3) {
        let now = t.wrapping_add(offset);
        if t % 60 == 0 {
            plain.receive(t % 2 == 0, t, t, &mut rng_a, &mut ());
            shifted.receive(t % 2 == 0, t, now, &mut rng_b, &mut ());
        } else {
            plain.advance_to(t);
            shifted.advance_to(now);
        }
        let (a, b) = (plain.buffer(), shifted.buffer());
        assert_eq!(a.expired(), b.expired(), "shift {shift}, tick {t}");
        assert_eq!(contents(a), contents(b), "shift {shift}, tick {t}");
        assert_eq!(plain.estimate(), shifted.estimate());
        saw_expired |= a.expired() > 0;
        saw_live |= a.is_full() && a.expired() < a.len();
        steps += 1;
    }
    assert!(steps > 10_000);
    // The run expired entries and kept live ones, so equal expiry is a real check.
    assert!(saw_expired && saw_live, "shift {shift}");
}

#[test]
fn tick_counter_wrap_is_a_short_step_at_every_shift() {
    for shift in 0..=5u8 {
        // The wrap 20,000 ticks into the run (20,000 = 625 x 32, a whole number of units).
        same_run_shifted(shift, 0u32.wrapping_sub(20_000));
        // The wrap one unit after the start.
        same_run_shifted(shift, 0u32.wrapping_sub(1 << shift));
    }
}

#[test]
fn units_between_wraps_with_the_tick_counter() {
    for shift in 0..=5u8 {
        let base = TimeBase { bits: 15, shift };
        let unit = 1u32 << shift;
        assert_eq!(base.units_between(u32::MAX, 0), 1, "shift {shift}");
        assert_eq!(
            base.units_between(0u32.wrapping_sub(unit), unit),
            2,
            "shift {shift}"
        );
        assert_eq!(
            base.units_between(0u32.wrapping_sub(10 * unit), 6 * unit - 1),
            15,
            "shift {shift}"
        );
        assert_eq!(base.units_between(7 * unit, 7 * unit), 0);
        assert_eq!(base.units_between(3, 3 + 1000 * unit), 1000);
    }
}

#[test]
fn invalid_configs_are_errors() {
    use qs_core::ConfigError;
    let base = TimeBase { bits: 15, shift: 0 };
    let cfg = ProtocolConfig {
        protocol: Protocol::An,
        time_base: base,
    };
    // B_t = 15 does not fit a u8 word.
    assert!(matches!(
        QuorumSensor::<u8, (), 8>::new(cfg, 0),
        Err(ConfigError::TimeoutBits { bits: 15, max: 7 })
    ));
    let k8 = ProtocolConfig {
        protocol: Protocol::AnTk {
            mean: TimeoutMean::ZERO,
            k: 8,
            mask_when_above_k: false,
        },
        time_base: base,
    };
    assert!(matches!(
        QuorumSensor::<u16, (), 8>::new(k8, 0),
        Err(ConfigError::MaskTooLarge { k: 8, capacity: 8 })
    ));
    let zero_bits = ProtocolConfig {
        protocol: Protocol::An,
        time_base: TimeBase { bits: 0, shift: 0 },
    };
    assert!(QuorumSensor::<u16, (), 8>::new(zero_bits, 0).is_err());
}

/// Documented sizes: the buffer costs B_M words of B_t + 1 bits rounded up to a byte multiple.
#[test]
fn buffer_sizes() {
    use core::mem::size_of;
    assert_eq!(size_of::<Entry<u8, ()>>(), 1);
    assert_eq!(size_of::<Entry<u16, ()>>(), 2);
    // B_M = 24: B_t = 7 -> 24 B of entries, B_t = 15 -> 48 B (paper: 24 and 48 bytes).
    let s24_7 = size_of::<MessageBuffer<u8, (), 24>>();
    let s24_15 = size_of::<MessageBuffer<u16, (), 24>>();
    let s99_7 = size_of::<MessageBuffer<u8, (), 99>>();
    let s99_15 = size_of::<MessageBuffer<u16, (), 99>>();
    println!(
        "MessageBuffer sizes: 24x7 {s24_7} B, 24x15 {s24_15} B, 99x7 {s99_7} B, 99x15 {s99_15} B"
    );
    // Entries plus at most 12 bytes of bookkeeping (length, expired count, clock, time base, the
    // time base's largest timeout, mask: 10 on AVR, which has no padding; alignment padding on
    // the host).
    assert!(s24_7 <= 24 + 12 && s24_15 <= 48 + 12, "{s24_7} {s24_15}");
    assert!(s99_7 <= 99 + 12 && s99_15 <= 198 + 12, "{s99_7} {s99_15}");
}
