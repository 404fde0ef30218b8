//! The replay's [`StepObserver`]: every robot's pose and LED at every step, every reception,
//! and one configuration's buffers once per simulated second, for the chosen (configuration,
//! G, tau).
//!
//! The LED is the one the firmware would show for that choice (qs-core's `Behaviour::led`
//! rule: red / blue = uncommitted / committed under G, plus green while b_q = 1). b_q is
//! computed exactly as the sweep's per-second observation ([`Bank::estimate_under`] and
//! `max_percent`), so at whole seconds the quorum count equals the run's quorum counts
//! (tested).

use qs_core::behaviour::Behaviour;
use qs_core::QuorumRule;

use crate::bank::Bank;
use crate::channel::Delivery;
use crate::sim::StepObserver;
use crate::world::World;

/// LED byte layout: red level in bits 0-1, green 2-3, blue 4-5 (kilolib's 0..=3 levels),
/// b_q in bit 6, commitment under G in bit 7.
pub const LED_QUORUM: u8 = 1 << 6;
/// See [`LED_QUORUM`].
pub const LED_COMMITTED: u8 = 1 << 7;

/// The LED byte of a robot (see [`LED_QUORUM`]).
pub fn led_byte(committed: bool, quorum: bool) -> u8 {
    let (r, g, b) = (
        if committed { 0 } else { 2 },
        if quorum { 3 } else { 0 },
        if committed { 2 } else { 0 },
    );
    r | g << 2
        | b << 4
        | if quorum { LED_QUORUM } else { 0 }
        | if committed { LED_COMMITTED } else { 0 }
}

/// Heading in 1/256 turns.
fn heading_units(rad: f64) -> u8 {
    (libm::round(rad / core::f64::consts::TAU * 256.0) as i64).rem_euclid(256) as u8
}

/// Millimetres, saturated to u16.
fn mm(m: f64) -> u16 {
    libm::round(m * 1000.0).clamp(0.0, u16::MAX as f64) as u16
}

/// Everything the page shows, as recorded. Per-robot arrays are robot-major:
/// `[robot * steps + step]` and `[robot * seconds + t]`.
#[derive(Clone, Debug)]
pub struct Recording {
    /// Robots.
    pub n: usize,
    /// Frames: step 0 (placement) to the last step.
    pub steps: usize,
    /// Physics steps per second.
    pub steps_per_second: u64,
    /// Per-second samples: t = 0 (empty buffers) to the duration.
    pub seconds: usize,
    /// Configuration index into the scenario's configurations.
    pub config: usize,
    /// G-index of the chosen G.
    pub g_index: usize,
    /// tau in percent.
    pub tau_percent: u8,
    /// Commitment of every robot under the chosen G.
    pub committed: Vec<bool>,
    /// Centre, millimetres.
    pub x_mm: Vec<u16>,
    /// Centre, millimetres (y up).
    pub y_mm: Vec<u16>,
    /// Heading, 1/256 turns counter-clockwise from +x.
    pub heading: Vec<u8>,
    /// LED byte (see [`LED_QUORUM`]).
    pub led: Vec<u8>,
    /// Receptions per step.
    pub rx_per_step: Vec<u16>,
    /// Sender of each reception, in step order.
    pub rx_from: Vec<u16>,
    /// Receiver of each reception.
    pub rx_to: Vec<u16>,
    /// Distance the receiver measured, millimetres.
    pub rx_distance_mm: Vec<u8>,
    /// Stored entries per (robot, second).
    pub buffer_len: Vec<u8>,
    /// Masked entries (the lowest ones) per (robot, second).
    pub buffer_masked: Vec<u8>,
    /// Per robot: the senders of its entries, lowest remaining timeout first, second after second.
    pub buffer_senders: Vec<Vec<u16>>,
    /// Robots with b_q = 1 per second.
    pub quorum_count: Vec<u16>,
    /// Distinct senders among the counted entries, summed over robots, per second.
    pub diversity_sum: Vec<u32>,
}

/// Records a [`Recording`] while the simulator runs.
pub struct ReplayRecorder {
    rec: Recording,
    rule: QuorumRule,
    rx_dropped: u64,
    /// Scratch: senders seen in one buffer.
    seen: Vec<bool>,
}

impl ReplayRecorder {
    /// A recorder for `n` robots over `duration_s` seconds of `steps_per_second` steps.
    pub fn new(
        n: usize,
        duration_s: u32,
        steps_per_second: u64,
        config: usize,
        g_index: usize,
        tau_percent: u8,
        rule: QuorumRule,
    ) -> Self {
        let steps = duration_s as usize * steps_per_second as usize + 1;
        let seconds = duration_s as usize + 1;
        let rec = Recording {
            n,
            steps,
            steps_per_second,
            seconds,
            config,
            g_index,
            tau_percent,
            committed: vec![false; n],
            x_mm: vec![0; n * steps],
            y_mm: vec![0; n * steps],
            heading: vec![0; n * steps],
            led: vec![0; n * steps],
            rx_per_step: vec![0; steps],
            rx_from: Vec::new(),
            rx_to: Vec::new(),
            rx_distance_mm: Vec::new(),
            buffer_len: vec![0; n * seconds],
            buffer_masked: vec![0; n * seconds],
            buffer_senders: vec![Vec::new(); n],
            quorum_count: vec![0; seconds],
            diversity_sum: vec![0; seconds],
        };
        ReplayRecorder {
            rec,
            rule,
            rx_dropped: 0,
            seen: vec![false; n],
        }
    }

    /// The recording; receptions beyond u16::MAX in one step are dropped and counted (none
    /// happen with the channel's per-receiver limit below 655 robots).
    pub fn finish(self) -> (Recording, u64) {
        (self.rec, self.rx_dropped)
    }
}

impl StepObserver for ReplayRecorder {
    fn on_step<const CAP: usize>(
        &mut self,
        step: u64,
        world: &World,
        robots: &[Behaviour<Bank<CAP>, u16>],
        deliveries: &[Delivery],
    ) {
        let r = &mut self.rec;
        let s = step as usize;
        if s >= r.steps || robots.len() != r.n {
            return;
        }
        if s == 0 {
            for (i, robot) in robots.iter().enumerate() {
                r.committed[i] = (robot.sink().own_g_index() as usize) <= r.g_index;
            }
        }
        let second = step
            .is_multiple_of(r.steps_per_second)
            .then_some((step / r.steps_per_second) as usize);
        let mut quorum = 0u16;
        let mut diversity = 0u32;
        let seen = &mut self.seen;
        for (i, robot) in robots.iter().enumerate() {
            let k = i * r.steps + s;
            // The body disk as one sees it (its centre sits ahead of the tracked reference point
            // in the authors' model).
            let (bx, by) = world.body(i);
            r.x_mm[k] = mm(bx);
            r.y_mm[k] = mm(by);
            r.heading[k] = heading_units(world.heading[i]);
            let bank = robot.sink();
            debug_assert_eq!(
                bank.unsettled(),
                0,
                "the run settles the banks for the recorder"
            );
            let est = bank.estimate_under(r.config, r.g_index);
            let bq = est
                .max_percent(self.rule, r.committed[i])
                .is_some_and(|p| p >= r.tau_percent);
            r.led[k] = led_byte(r.committed[i], bq);
            if let Some(t) = second {
                quorum += bq as u16;
                let (entries, masked) = bank.buffer_of(r.config);
                r.buffer_len[i * r.seconds + t] = entries.len() as u8;
                r.buffer_masked[i * r.seconds + t] = masked;
                r.buffer_senders[i].extend(entries.iter().map(|e| e.tag));
                seen.iter_mut().for_each(|b| *b = false);
                for e in entries.get(masked as usize..).unwrap_or(&[]) {
                    if let Some(b) = seen.get_mut(e.tag as usize) {
                        diversity += !*b as u32;
                        *b = true;
                    }
                }
            }
        }
        if let Some(t) = second {
            r.quorum_count[t] = quorum;
            r.diversity_sum[t] = diversity;
        }
        let kept = deliveries.len().min(u16::MAX as usize);
        self.rx_dropped += (deliveries.len() - kept) as u64;
        r.rx_per_step[s] = kept as u16;
        for d in &deliveries[..kept] {
            r.rx_from.push(d.from as u16);
            r.rx_to.push(d.to as u16);
            r.rx_distance_mm.push(d.distance_mm);
        }
    }
}
