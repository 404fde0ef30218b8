//! The IR channel: who hears whom in one physics step.
//!
//! Two contention models:
//! - [`Contention::Argos`] (default, as the ARGoS Kilobot plugin the authors ran): a transmitter
//!   with n other transmitters within range succeeds with probability 1/(n+1); otherwise it
//!   keeps its message pending and retries at the next step. A successful frame reaches every
//!   robot within range.
//! - [`Contention::Csma`]: frames of `frame_s` seconds start at random instants within the
//!   step; a sender that senses a frame in the air from a transmitter within range backs off to
//!   the next step; a receiver loses every frame that overlaps in time with another frame from
//!   a transmitter within its range.
//!
//! Both add an optional reception drop probability and Gaussian distance noise, and optionally
//! cap the frames one receiver takes in one step (ARGoS delivers at most 4).

use qs_core::RobotRng;
use rand_core::Rng;

use crate::grid::Grid;
use crate::seeds::unit_f64;

/// How simultaneous transmitters interfere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Contention {
    /// Success with probability 1 / (n + 1), n = other transmitters in range.
    Argos,
    /// Carrier sense at the sender, collisions at receivers; frames last `frame_s` seconds.
    Csma {
        /// Air time of one frame, seconds (a Kilobot frame is about 4.4 ms).
        frame_s: f64,
    },
}

/// Parameters of the IR channel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChannelModel {
    /// Communication range, metres (centre to centre).
    pub range: f64,
    /// Contention model.
    pub contention: Contention,
    /// Probability that a receiver misses a frame that reached it.
    pub drop_probability: f64,
    /// Standard deviation of the distance estimate, millimetres.
    pub distance_noise_mm: f64,
    /// Frames one receiver takes per step at most (0 = no cap).
    pub max_receptions_per_step: u8,
}

impl Default for ChannelModel {
    fn default() -> Self {
        ChannelModel {
            range: 0.10,
            contention: Contention::Argos,
            drop_probability: 0.0,
            distance_noise_mm: 0.0,
            max_receptions_per_step: 4,
        }
    }
}

/// One delivered frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Delivery {
    /// Transmitter index.
    pub from: u32,
    /// Receiver index.
    pub to: u32,
    /// Distance estimate the receiver measures, millimetres (saturated at 255, as kilolib's u8).
    pub distance_mm: u8,
}

/// Scratch state of the channel, reused every step (no allocation after warm-up).
#[derive(Clone, Debug, Default)]
pub struct Channel {
    model: ChannelModel,
    /// Per-transmitter start time within the step (CSMA) and whether it got on the air.
    start: Vec<f64>,
    on_air: Vec<bool>,
    order: Vec<u32>,
    /// The pending transmitters' positions, packed in `pending` order (ARGoS contention scans
    /// them once per transmitter: contiguous loads instead of two gathers per pair).
    pending_xy: Vec<[f64; 2]>,
    /// Per pending transmitter, the other pending ones within range (each pair tested once).
    contenders: Vec<u32>,
    received_this_step: Vec<u8>,
    /// Deliveries of the last step, in transmitter order then receiver order.
    pub deliveries: Vec<Delivery>,
    /// Transmitters whose frame went out in the last step.
    pub sent: Vec<u32>,
}

impl Channel {
    /// A channel for `robots` robots.
    pub fn new(model: ChannelModel, robots: usize) -> Channel {
        Channel {
            model,
            start: vec![0.0; robots],
            on_air: vec![false; robots],
            order: Vec::with_capacity(robots),
            pending_xy: Vec::with_capacity(robots),
            contenders: Vec::with_capacity(robots),
            received_this_step: vec![0; robots],
            // Every sender reaching every other robot: the list never reallocates.
            deliveries: Vec::with_capacity(robots * robots.saturating_sub(1).max(1)),
            sent: Vec::with_capacity(robots),
        }
    }

    /// The model.
    pub fn model(&self) -> &ChannelModel {
        &self.model
    }

    /// Resolves one step. `pending` lists the robots with a frame to send, ascending;
    /// `rngs` holds each robot's channel stream. Fills [`Channel::sent`] and
    /// [`Channel::deliveries`].
    pub fn step(
        &mut self,
        grid: &Grid,
        x: &[f64],
        y: &[f64],
        pending: &[u32],
        dt: f64,
        rngs: &mut [RobotRng],
    ) {
        self.sent.clear();
        self.deliveries.clear();
        if pending.is_empty() {
            return;
        }
        let r2 = self.model.range * self.model.range;
        let in_range = |a: usize, b: usize| {
            let (dx, dy) = (x[a] - x[b], y[a] - y[b]);
            dx * dx + dy * dy <= r2
        };
        for &i in pending {
            self.on_air[i as usize] = false;
        }
        match self.model.contention {
            Contention::Argos => {
                self.pending_xy.clear();
                self.pending_xy
                    .extend(pending.iter().map(|&j| [x[j as usize], y[j as usize]]));
                // Other pending transmitters within range (`in_range`'s arithmetic; a pair's
                // squared distance is the same bits either way round, so each pair is
                // tested once and counted for both).
                self.contenders.clear();
                self.contenders.resize(pending.len(), 0);
                for pi in 0..pending.len() {
                    let [xi, yi] = self.pending_xy[pi];
                    let (head, tail) = self.contenders.split_at_mut(pi + 1);
                    let mut n = 0;
                    for (c, &[xj, yj]) in tail.iter_mut().zip(&self.pending_xy[pi + 1..]) {
                        let (dx, dy) = (xi - xj, yi - yj);
                        let close = (dx * dx + dy * dy <= r2) as u32;
                        *c += close;
                        n += close;
                    }
                    head[pi] += n;
                }
                for (pi, &i) in pending.iter().enumerate() {
                    let i = i as usize;
                    let n = self.contenders[pi];
                    // Success with probability 1 / (n + 1).
                    let ok = n == 0 || (rngs[i].next_u32() as u64 * (n as u64 + 1)) >> 32 == 0;
                    if ok {
                        self.on_air[i] = true;
                        self.sent.push(i as u32);
                    }
                }
            }
            Contention::Csma { frame_s } => {
                self.order.clear();
                for &i in pending {
                    self.start[i as usize] = unit_f64(&mut rngs[i as usize]) * dt;
                    self.order.push(i);
                }
                let start = &self.start;
                self.order.sort_by(|&a, &b| {
                    start[a as usize]
                        .total_cmp(&start[b as usize])
                        .then(a.cmp(&b))
                });
                for oi in 0..self.order.len() {
                    let i = self.order[oi] as usize;
                    let t = self.start[i];
                    let busy = self.order[..oi].iter().any(|&j| {
                        let j = j as usize;
                        self.on_air[j] && t < self.start[j] + frame_s && in_range(i, j)
                    });
                    if !busy {
                        self.on_air[i] = true;
                    }
                }
                for &i in pending {
                    if self.on_air[i as usize] {
                        self.sent.push(i);
                    }
                }
            }
        }
        // Deliveries, transmitter by transmitter (ascending), receivers in grid order.
        for si in 0..self.sent.len() {
            let s = self.sent[si] as usize;
            for r in grid.near(s) {
                let r = r as usize;
                if r == s {
                    continue;
                }
                let (dx, dy) = (x[r] - x[s], y[r] - y[s]);
                if dx * dx + dy * dy > r2 {
                    continue;
                }
                if let Contention::Csma { frame_s } = self.model.contention {
                    // A frame overlapping this one from another transmitter in r's range
                    // corrupts both at r; and a receiver that is itself sending hears nothing.
                    if self.on_air[r] && (self.start[r] - self.start[s]).abs() < frame_s {
                        continue;
                    }
                    let clash = self.sent.iter().any(|&o| {
                        let o = o as usize;
                        o != s && (self.start[o] - self.start[s]).abs() < frame_s && in_range(o, r)
                    });
                    if clash {
                        continue;
                    }
                }
                self.deliveries.push(Delivery {
                    from: s as u32,
                    to: r as u32,
                    distance_mm: 0,
                });
            }
        }
        // Drops, distance noise and the per-receiver cap, in delivery order, with the
        // receiver's stream.
        let model = self.model;
        let mut kept = 0;
        for di in 0..self.deliveries.len() {
            let d = self.deliveries[di];
            let (s, r) = (d.from as usize, d.to as usize);
            let rng = &mut rngs[r];
            if model.drop_probability > 0.0 && unit_f64(rng) < model.drop_probability {
                continue;
            }
            if model.max_receptions_per_step > 0 {
                // Counters are reset lazily: a receiver's count is valid only for this step.
                if self.received_this_step[r] >= model.max_receptions_per_step {
                    continue;
                }
            }
            let (dx, dy) = (x[r] - x[s], y[r] - y[s]);
            let mut mm = (dx * dx + dy * dy).sqrt() * 1000.0;
            if model.distance_noise_mm > 0.0 {
                mm += model.distance_noise_mm * gaussian(rng);
            }
            self.received_this_step[r] = self.received_this_step[r].saturating_add(1);
            self.deliveries[kept] = Delivery {
                distance_mm: mm.round().clamp(0.0, 255.0) as u8,
                ..d
            };
            kept += 1;
        }
        self.deliveries.truncate(kept);
        for d in &self.deliveries {
            self.received_this_step[d.to as usize] = 0;
        }
    }
}

/// A standard normal deviate (Box-Muller, one of the pair).
fn gaussian(rng: &mut RobotRng) -> f64 {
    let u1 = 1.0 - unit_f64(rng); // (0, 1]
    let u2 = unit_f64(rng);
    (-2.0 * libm::log(u1)).sqrt() * libm::cos(core::f64::consts::TAU * u2)
}
