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

/// Pending transmitters from which ARGoS contention counts pairs band by band of grid rows
/// (below it, testing every pair is cheaper than sorting them into bands; both count the same).
const BANDED_CONTENTION_FROM: usize = 32;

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
    /// ARGoS contention: the pending transmitters' positions, packed in grid order (banded:
    /// a range within the cell, more than `BANDED_CONTENTION_FROM` pending) or in `pending` order (otherwise), so each
    /// pair is tested once over contiguous loads.
    pending_xy: Vec<[f64; 2]>,
    /// Per entry of `pending_xy`, the other pending transmitters within range.
    contenders: Vec<u32>,
    /// Which robot each entry of `pending_xy` is.
    pending_ids: Vec<u32>,
    /// `pending_xy[..row_end[g]]` lies in rows of cells 0..=g (banded); a single entry,
    /// everything, otherwise.
    row_end: Vec<u32>,
    /// Whether each robot is pending (cleared after each step).
    is_pending: Vec<bool>,
    /// Each robot's pending transmitters within range, by robot index.
    contenders_of: Vec<u32>,
    /// One sender's receivers in range with their squared distances (scratch; one slot more
    /// than robots, the compaction writes one past the last kept).
    candidates: Vec<(u32, f64)>,
    /// Squared distance of each entry of `deliveries` (its distance estimate's input).
    delivery_d2: Vec<f64>,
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
            pending_ids: Vec::with_capacity(robots),
            row_end: Vec::new(),
            is_pending: vec![false; robots],
            contenders_of: vec![0; robots],
            candidates: vec![(0, 0.0); robots + 1],
            delivery_d2: Vec::with_capacity(robots * robots.saturating_sub(1).max(1)),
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
    /// `rngs` holds each robot's channel stream; `grid` is rebuilt at (x, y). Fills
    /// [`Channel::sent`] and [`Channel::deliveries`].
    ///
    /// With a range up to the grid's cell, the robots in range of one lie in its 3 x 3 block
    /// of cells, and only those are tested; a longer range tests every robot. Either way the
    /// same pairs are found (squared distances are the same bits either way round).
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
        let local = self.model.range <= grid.cell();
        let in_range = |a: usize, b: usize| {
            let (dx, dy) = (x[a] - x[b], y[a] - y[b]);
            dx * dx + dy * dy <= r2
        };
        for &i in pending {
            self.on_air[i as usize] = false;
        }
        match self.model.contention {
            Contention::Argos if local && pending.len() > BANDED_CONTENTION_FROM => {
                // The pending transmitters packed in grid order: rows of cells one after the
                // other, so the partners within range of one in row g are the later ones up to
                // the end of row g + 1 (each pair tested once, a contiguous run).
                for &i in pending {
                    self.is_pending[i as usize] = true;
                }
                let (xy, items) = (grid.items_xy(), grid.items());
                self.pending_xy.clear();
                self.pending_ids.clear();
                self.row_end.clear();
                let mut k0 = 0;
                for g in 0..grid.rows() {
                    let k1 = grid.row_end(g);
                    for k in k0..k1 {
                        let r = items[k];
                        if self.is_pending[r as usize] {
                            self.pending_xy.push(xy[k]);
                            self.pending_ids.push(r);
                        }
                    }
                    self.row_end.push(self.pending_xy.len() as u32);
                    k0 = k1;
                }
                count_pairs(&self.pending_xy, &self.row_end, r2, &mut self.contenders);
                for (&r, &c) in self.pending_ids.iter().zip(&self.contenders) {
                    self.contenders_of[r as usize] = c;
                }
                for &i in pending {
                    let i = i as usize;
                    self.is_pending[i] = false;
                    let n = self.contenders_of[i];
                    // Success with probability 1 / (n + 1).
                    let ok = n == 0 || (rngs[i].next_u32() as u64 * (n as u64 + 1)) >> 32 == 0;
                    if ok {
                        self.on_air[i] = true;
                        self.sent.push(i as u32);
                    }
                }
            }
            Contention::Argos => {
                self.pending_xy.clear();
                self.pending_xy
                    .extend(pending.iter().map(|&j| [x[j as usize], y[j as usize]]));
                // Other pending transmitters within range (`in_range`'s arithmetic; a pair's
                // squared distance is the same bits either way round, so each pair is
                // tested once and counted for both).
                self.row_end.clear();
                self.row_end.push(pending.len() as u32);
                count_pairs(&self.pending_xy, &self.row_end, r2, &mut self.contenders);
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
        // Deliveries, transmitter by transmitter (ascending), receivers in grid order (the
        // 3 x 3 block's, or every robot's in index order beyond the grid's cell).
        self.delivery_d2.clear();
        if self.candidates.len() <= x.len() {
            self.candidates.resize(x.len() + 1, (0, 0.0));
        }
        let xy = grid.items_xy();
        for si in 0..self.sent.len() {
            let s = self.sent[si] as usize;
            let (xs, ys) = (x[s], y[s]);
            let spans = if local {
                grid.row_spans_of(s)
            } else {
                [(0, x.len()), (0, 0), (0, 0)]
            };
            // The block's robots within range but s, compacted without a branch per
            // candidate (whether one is in range is a coin flip the predictor cannot learn).
            let mut m = 0;
            for (a, b) in spans {
                for k in a..b {
                    let (r, [xr, yr]) = if local {
                        (grid.item(k), xy[k])
                    } else {
                        (k as u32, [x[k], y[k]])
                    };
                    let (dx, dy) = (xr - xs, yr - ys);
                    let d2 = dx * dx + dy * dy;
                    self.candidates[m] = (r, d2);
                    m += (r as usize != s && d2 <= r2) as usize;
                }
            }
            for ci in 0..m {
                let (r, d2) = self.candidates[ci];
                let r = r as usize;
                if let Contention::Csma { frame_s } = self.model.contention {
                    // A frame overlapping this one from another transmitter in r's range
                    // corrupts both at r; and a receiver that is itself sending hears
                    // nothing.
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
                self.delivery_d2.push(d2);
            }
        }
        // Drops, distance noise and the per-receiver cap, in delivery order, with the
        // receiver's stream.
        let model = self.model;
        let mut kept = 0;
        for di in 0..self.deliveries.len() {
            let d = self.deliveries[di];
            let r = d.to as usize;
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
            let mut mm = self.delivery_d2[di].sqrt() * 1000.0;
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

/// For each point of `xy`, how many others lie within squared distance `r2`, where the points
/// of row band g (`xy[row_end[g - 1]..row_end[g]]`) can only be close to those of bands g - 1,
/// g and g + 1. Each pair is tested once and counted for both (its squared distance is the
/// same bits either way round).
fn count_pairs(xy: &[[f64; 2]], row_end: &[u32], r2: f64, counts: &mut Vec<u32>) {
    counts.clear();
    counts.resize(xy.len(), 0);
    let mut band = 0;
    for a in 0..xy.len() {
        while row_end.get(band).is_some_and(|&e| a >= e as usize) {
            band += 1;
        }
        let end = row_end
            .get(band + 1)
            .or(row_end.last())
            .map_or(xy.len(), |&e| e as usize)
            .min(xy.len());
        let [xa, ya] = xy[a];
        let (head, tail) = counts.split_at_mut(a + 1);
        let mut n = 0;
        for (c, &[xb, yb]) in tail[..end - (a + 1)].iter_mut().zip(&xy[a + 1..end]) {
            let (dx, dy) = (xa - xb, ya - yb);
            let close = (dx * dx + dy * dy <= r2) as u32;
            *c += close;
            n += close;
        }
        head[a] += n;
    }
}

/// A standard normal deviate (Box-Muller, one of the pair).
fn gaussian(rng: &mut RobotRng) -> f64 {
    let u1 = 1.0 - unit_f64(rng); // (0, 1]
    let u2 = unit_f64(rng);
    (-2.0 * libm::log(u1)).sqrt() * libm::cos(core::f64::consts::TAU * u2)
}
