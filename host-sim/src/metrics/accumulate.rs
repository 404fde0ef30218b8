//! Per-run accumulators fed once per simulated second, and their merge across runs.
//!
//! The hot path is `robots x configs x G` calls per second. A robot whose `max_percent` moved changes its
//! quorum level (the highest tau it meets, [`super::quorum_levels`]) in its (config, G) cell, and each
//! second's net level changes are coded as the run goes; the count of robots with b_q = 1 at a tau is the
//! sum of the cell's levels from that tau up, which the merge takes once per scenario. Only pairs with
//! |G - tau| <= 0.05 keep per-robot state (error
//! episodes), and their episode-length histograms are kept per (configuration, pair), as the authors'
//! analysis fits each pair on its own. Every sum is an integer, so merging runs gives the same bits in any
//! order; runs are still required in ascending run order so that floating-point steps downstream see one
//! fixed order.

use serde::{Deserialize, Serialize};

use super::quorum_levels::{LevelCoder, QuorumLevels};
use super::resilience::{self, ResiliencePair};
use super::sums::{EpisodeSums, QuorumSums};
use super::{MetricsError, ScenarioShape};
use crate::spare;

/// Inputs' bins: max_percent 0..=100 and one for "fewer than B_m messages".
const BIN_NONE: usize = 101;
/// The slot of an input at no level (meeting no tau) in a cell's [`RunAccumulator::levels`];
/// level k is at slot k + 1.
const NO_LEVEL: u8 = 0;
/// A cell's slots in [`RunAccumulator::levels`] come in multiples of this (one 16-byte
/// register of i16), so a second's changes are scanned eight at a time.
const SLOT_STEP: usize = 8;
/// A `last_input` value no observation produces (bins are <= 101, the ready flag is bit 7).
const NO_INPUT: u8 = 0x7f;
/// Episode lengths (seconds) counted in [`RunAccumulator::closed_short`].
const SHORT: usize = 128;

/// Everything one run contributes; fed by the simulator, consumed by [`Aggregate::add_run`].
pub struct RunAccumulator {
    shape: ScenarioShape,
    run_index: u32,
    n: usize,
    n_g: usize,
    n_tau: usize,
    duration: usize,
    /// Second being observed; 0 before the first observation.
    current_t: u32,
    /// [(config * n_g + g) * slots + 1 + level]: robots at that quorum level at the end of the
    /// last second closed (each robot at the level of its last observed state). Slot 0 of a
    /// cell ([`NO_LEVEL`]) stands for no level and stays 0, as do the slots past the cell's last
    /// level.
    levels: Vec<u16>,
    /// Same layout: this second's net change of `levels`, coded and applied when the second
    /// closes. A move is two adds and no test: slot 0 takes the changes of robots at no level
    /// (never observed included), which are dropped.
    level_changes: Vec<i16>,
    /// Slots per cell: n_tau + 1 up to a multiple of [`SLOT_STEP`].
    slots: usize,
    /// [`RunResult::quorum_levels`], coded a second at a time.
    coder: LevelCoder,
    /// Per input byte ([`input_of`]): the slot of its level, [`NO_LEVEL`] below the lowest
    /// tau, with too few messages, or [`NO_INPUT`].
    level_of_input: [u8; 256],
    /// [(config * n_g + g) * n_tau + tau]: first second with >= 0.8 N robots at b_q = 1; 0 = not yet.
    first_detect_s: Vec<u32>,
    /// [config * n_g + g]: how many of the lowest taus have been detected (their `first_detect_s`
    /// set); the detected taus are always a prefix, as the counts fall with tau.
    detected: Vec<u8>,
    /// [config * n_g + g]: robots with b_q = 1 at the lowest undetected tau (at its level or
    /// above) at the end of the last second closed.
    undetected_count: Vec<u16>,
    /// [config * duration + (t - 1)]: distinct senders summed over robots.
    diversity_sum: Vec<u64>,
    /// Resilience pairs, G-major; those of G index g are `pairs[pair_start[g]..pair_start[g + 1]]`.
    pairs: Vec<ResiliencePair>,
    pair_start: Vec<usize>,
    /// [(config * n + robot) * pairs.len() + pair]: second the open error episode began; 0 = none
    /// open. Configuration-major, as the changes are applied: one configuration's episode
    /// starts stay in cache while its robots are applied.
    open_since: OpenSince,
    /// [(config * n + robot) * n_g + g]: the (bin | ready << 7) in force (applied); NO_INPUT before
    /// the first.
    last_input: Vec<u8>,
    /// Same layout: the last observed, applied at the end of the second
    /// ([`RunAccumulator::apply_inputs`]).
    next_input: Vec<u8>,
    /// [config * n + robot]: observed since the last second was applied. Only those can
    /// differ from the state in force (most robots of most configurations are not observed in
    /// a second, their buffers' readings unchanged).
    observed: Vec<bool>,
    /// [g * 256 + input]: bit i set iff the pair `pair_start[g] + i` is in error under that input
    /// (NO_INPUT: none). An input change touches only the pairs whose bit flips; empty when some G
    /// has more than 64 pairs, and then every pair of that G is checked.
    error_masks: Vec<u64>,
    /// [(config * pairs.len() + pair) * (duration + 1) + d]: finished episodes lasting d seconds, but
    /// those counted in `closed_short` yet.
    closed_hist: Vec<u32>,
    /// [(d - 1) * cells + config * pairs.len() + pair], `cells` = configs x pairs: finished episodes
    /// of d = 1..=SHORT seconds, most of them, in a table small enough to stay in cache
    /// (`closed_hist` is 10 MB for the paper's grid, this 360 KB); a full bin (255) moves into
    /// `closed_hist`, and [`RunAccumulator::finish`] adds the rest. Length-major, as most episodes
    /// are short: lengths 1-16, more than half of all episodes, lie together in 45 KB for the
    /// paper's grid, few enough lines to stay in cache from one second to the next.
    closed_short: Vec<u8>,
    /// [config * pairs.len() + pair]: one past the longest length the cell's row of
    /// `closed_hist` holds (long episodes, or a full short bin's); 0 when the row is all 0.
    /// [`RunAccumulator::finish`] reads and clears each row only that far: `closed_hist` comes
    /// from [`spare::EPISODE_HISTS`] all 0 and goes back so.
    long_end: Vec<u32>,
}

/// Error episodes of one (configuration, resilience pair) and one length, as a run file keeps them: only
/// lengths that occurred are listed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeBin {
    /// `config * n_pairs + pair`, pairs in [`resilience::pairs`] order.
    pub cell: u32,
    /// Episode length in seconds, 1..=duration_s.
    pub length_s: u32,
    /// Episodes of this length that ended (the robot recovered).
    pub closed: u32,
    /// Episodes still open at the end of the run, observed this long (right-censored).
    pub censored: u32,
}

/// The serialisable outcome of one run (write it atomically per run; reload it on --resume).
///
/// Size: the paper's grid has 21 x 13 x 51 x 900 = 12.5 M (config, G, tau, second) counts whatever N
/// is, kept as the changes of the robots' quorum levels (0.5-3.5 M a run); the episode bins add
/// 16 bytes per occurring (config, pair, length). A runner that does not want to keep them per run
/// can keep an [`Aggregate`] instead, which is serialisable too.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    pub scenario: String,
    pub run_index: u32,
    pub n: u16,
    pub n_configs: u32,
    pub n_g: u32,
    pub n_tau: u32,
    pub duration_s: u32,
    /// Robots with b_q = 1 at each second: [`QuorumLevels::counts`]`[((config * n_g + g) *
    /// n_tau + tau) * duration + (t - 1)]` is that count at second t.
    pub quorum_levels: QuorumLevels,
    /// [(config * n_g + g) * n_tau + tau]: T_c of this run (duration_s if never reached).
    pub latency_s: Vec<u32>,
    /// [config * duration + (t - 1)]: distinct senders among unmasked entries, summed over robots.
    pub diversity_sum: Vec<u64>,
    /// Error episodes per (config, resilience pair) and length, ascending by (cell, length), no empty bin.
    pub episodes: Vec<EpisodeBin>,
}

impl RunAccumulator {
    /// Fresh accumulator for run `run_index` of the scenario `shape` (call [`ScenarioShape::validate`] first).
    pub fn new(shape: &ScenarioShape, run_index: u32) -> Self {
        let n = usize::from(shape.n);
        let n_cfg = shape.configs.len();
        let n_g = shape.g_percents.len();
        let n_tau = shape.tau_percents.len();
        let duration = shape.duration_s as usize;
        let pairs = resilience::pairs(shape);
        let mut pair_start = vec![0; n_g + 1];
        for p in &pairs {
            pair_start[p.g_index + 1] += 1;
        }
        for g in 0..n_g {
            pair_start[g + 1] += pair_start[g];
        }
        let n_pairs = pairs.len();
        let rows = n_cfg * n_g * n_tau;
        let slots = (n_tau + 1).next_multiple_of(SLOT_STEP);
        RunAccumulator {
            shape: shape.clone(),
            run_index,
            n,
            n_g,
            n_tau,
            duration,
            current_t: 0,
            levels: vec![0; n_cfg * n_g * slots],
            level_changes: vec![0; n_cfg * n_g * slots],
            slots,
            coder: LevelCoder::new(coded_buffer(rows * duration)),
            level_of_input: levels_of_inputs(&shape.tau_percents),
            first_detect_s: vec![0; rows],
            detected: vec![0; n_cfg * n_g],
            undetected_count: vec![0; n_cfg * n_g],
            diversity_sum: vec![0; n_cfg * duration],
            open_since: OpenSince::new(n_cfg * n_pairs * n, shape.duration_s),
            // 16 bytes more: `apply_inputs` reads a robot's states 16 at a time.
            last_input: vec![NO_INPUT; n_cfg * n * n_g + 16],
            next_input: vec![NO_INPUT; n_cfg * n * n_g + 16],
            observed: vec![false; n_cfg * n],
            error_masks: error_masks(&pairs, &pair_start),
            pairs,
            pair_start,
            // Given back all 0 (`long_end`), so taken without clearing.
            closed_hist: spare::EPISODE_HISTS.take(n_cfg * n_pairs * (duration + 1), false),
            closed_short: vec![0; n_cfg * n_pairs * SHORT],
            long_end: vec![0; n_cfg * n_pairs],
        }
    }

    /// Robot `robot`'s state at the end of second `t` (1..=duration_s) under configuration `config` and
    /// ground truth `g_index`: `max_percent` is the largest tau percent p with b_q(p/100) = 1 (None when
    /// fewer than B_m messages count), `buffer_ready` whether the buffer holds at least B_m entries.
    /// Seconds must not decrease. A robot keeps its last observed state until it is observed again, so a
    /// caller need only observe what changed; every robot must be observed in the first second.
    #[inline]
    pub fn observe_second(
        &mut self,
        t: u32,
        robot: u16,
        config: usize,
        g_index: usize,
        max_percent: Option<u8>,
        buffer_ready: bool,
    ) {
        if !self.enter_second(t) {
            return;
        }
        let robot = usize::from(robot);
        if robot >= self.n || config >= self.shape.configs.len() || g_index >= self.n_g {
            debug_assert!(
                false,
                "observation out of range: robot {robot}, config {config}, g {g_index}"
            );
            return;
        }
        self.next_input[(config * self.n + robot) * self.n_g + g_index] =
            input_of(max_percent, buffer_ready);
        self.observed[config * self.n + robot] = true;
    }

    /// [`RunAccumulator::observe_second`] for every G at once: `max_percent[g]` for G-index g (exactly
    /// `n_g` of them). The simulator's path: one robot's view of one configuration per call.
    #[inline]
    pub fn observe_robot(
        &mut self,
        t: u32,
        robot: u16,
        config: usize,
        max_percent: &[Option<u8>],
        buffer_ready: bool,
    ) {
        if !self.enter_second(t) {
            return;
        }
        let robot = usize::from(robot);
        if robot >= self.n || config >= self.shape.configs.len() || max_percent.len() != self.n_g {
            debug_assert!(
                false,
                "observation out of range: robot {robot}, config {config}, {} G",
                max_percent.len()
            );
            return;
        }
        self.observed[config * self.n + robot] = true;
        let next = &mut self.next_input[(config * self.n + robot) * self.n_g..][..self.n_g];
        for (input, &mp) in next.iter_mut().zip(max_percent) {
            *input = input_of(mp, buffer_ready);
        }
    }

    /// Applies second `t`'s observations (the last of each (robot, configuration, G)) that
    /// differ from the state in force, configuration by configuration. Most repeat it: only a
    /// change costs anything.
    fn apply_inputs(&mut self, t: u32) {
        let (n, n_g) = (self.n, self.n_g);
        for config in 0..self.shape.configs.len() {
            for robot in 0..n {
                if !std::mem::take(&mut self.observed[config * n + robot]) {
                    continue;
                }
                let at = (config * n + robot) * n_g;
                for from in (0..n_g).step_by(16) {
                    // Both arrays hold 16 bytes past their last state, so these reads fit.
                    let sixteen = |v: &[u8]| {
                        let bytes: [u8; 16] = v[at + from..][..16].try_into().unwrap_or([0; 16]);
                        u128::from_le_bytes(bytes)
                    };
                    let mut changed =
                        nonzero_bytes(sixteen(&self.next_input) ^ sixteen(&self.last_input))
                            & (u32::MAX >> (32 - (n_g - from).min(16)));
                    while changed != 0 {
                        let g = from + changed.trailing_zeros() as usize;
                        changed &= changed - 1;
                        let input = self.next_input[at + g];
                        self.set_input(t, robot, config, g, input);
                    }
                }
            }
        }
    }

    /// Starts second `t` (1..=duration_s, not decreasing): the seconds before it are complete, and a
    /// second nobody was observed in repeats the state before it. Observations call it themselves; a
    /// caller that observes only changes calls it every second, as a second may have none.
    pub fn begin_second(&mut self, t: u32) {
        self.enter_second(t);
    }

    /// [`RunAccumulator::begin_second`]; false (and nothing done) for a second out of order.
    #[inline]
    fn enter_second(&mut self, t: u32) -> bool {
        if t != self.current_t {
            if t < self.current_t || t == 0 || t as usize > self.duration {
                debug_assert!(
                    false,
                    "observation at second {t} after {} (duration {})",
                    self.current_t, self.duration
                );
                return false;
            }
            // From second 1 even when the first observation comes later: every second's
            // counts must be written (the buffers may come recycled, holding another run's).
            for second in self.current_t.max(1)..t {
                self.flush(second);
            }
            self.current_t = t;
        }
        true
    }

    /// Records `input` (see [`input_of`]) as the state of (robot, config, G) from second `t` on: the
    /// robot moves between quorum levels, and the error episodes whose state flips open or close.
    #[inline]
    fn set_input(&mut self, t: u32, robot: usize, config: usize, g_index: usize, input: u8) {
        let last = &mut self.last_input[(config * self.n + robot) * self.n_g + g_index];
        let previous = *last;
        if previous == input {
            return;
        }
        *last = input;
        let (from, to) = (
            self.level_of_input[usize::from(previous)],
            self.level_of_input[usize::from(input)],
        );
        if from != to {
            self.move_level(config * self.n_g + g_index, from, to);
        }

        // This robot's episode states for the pairs of this G are contiguous: [config][robot][pair].
        let (first, last) = (self.pair_start[g_index], self.pair_start[g_index + 1]);
        let base = (config * self.n + robot) * self.pairs.len();
        if !self.error_masks.is_empty() {
            let masks = &self.error_masks[g_index * 256..][..256];
            let (was, now) = (masks[usize::from(previous)], masks[usize::from(input)]);
            // Pairs entering error open an episode (no load), pairs leaving it close one.
            let mut opens = now & !was;
            while opens != 0 {
                let i = opens.trailing_zeros() as usize;
                opens &= opens - 1;
                self.open_since.set(base + first + i, t);
            }
            let mut closes = was & !now;
            while closes != 0 {
                let i = closes.trailing_zeros() as usize;
                closes &= closes - 1;
                let length = t - self.open_since.get(base + first + i);
                self.open_since.set(base + first + i, 0);
                self.close_episode(config * self.pairs.len() + first + i, length);
            }
            return;
        }
        let bin = usize::from(input & 0x7f);
        let max_percent = (bin != BIN_NONE).then_some(bin as u8);
        let buffer_ready = input & 0x80 != 0;
        for i in 0..last - first {
            let pair = &self.pairs[first + i];
            let detects = max_percent.is_some_and(|m| pair.tau_pct <= m);
            let wrong = buffer_ready && detects == pair.error_is_detection();
            let open = self.open_since.get(base + first + i);
            if wrong != (open != 0) {
                if wrong {
                    self.open_since.set(base + first + i, t);
                } else {
                    self.open_since.set(base + first + i, 0);
                    self.close_episode(config * self.pairs.len() + first + i, t - open);
                }
            }
        }
    }

    /// One robot of `cell` moves from slot `from` to slot `to` (either [`NO_LEVEL`]).
    #[inline]
    fn move_level(&mut self, cell: usize, from: u8, to: u8) {
        let changes = &mut self.level_changes[cell * self.slots..][..self.slots];
        changes[usize::from(from)] = changes[usize::from(from)].wrapping_sub(1);
        changes[usize::from(to)] = changes[usize::from(to)].wrapping_add(1);
    }

    /// Counts a finished episode of `length` seconds (>= 1) of episode cell `cell` (config, pair).
    #[inline]
    fn close_episode(&mut self, cell: usize, length: u32) {
        let length = length as usize;
        let stride = self.duration + 1;
        if (1..=SHORT).contains(&length) {
            let short = &mut self.closed_short[(length - 1) * self.long_end.len() + cell];
            if *short == u8::MAX {
                self.closed_hist[cell * stride + length] += u32::from(u8::MAX);
                self.long_end[cell] = self.long_end[cell].max(length as u32 + 1);
                *short = 0;
            }
            *short += 1;
        } else {
            self.closed_hist[cell * stride + length] += 1;
            self.long_end[cell] = self.long_end[cell].max(length as u32 + 1);
        }
    }

    /// Distinct senders among unmasked entries at the end of second `t`, summed over all robots, for `config`.
    pub fn observe_diversity(&mut self, t: u32, config: usize, distinct_senders_sum: u64) {
        if t == 0 || t as usize > self.duration || config >= self.shape.configs.len() {
            debug_assert!(
                false,
                "diversity observation out of range: t {t}, config {config}"
            );
            return;
        }
        self.diversity_sum[config * self.duration + (t as usize - 1)] += distinct_senders_sum;
    }

    /// Closes second `t`: applies its observations, codes its net level changes (rows
    /// ascending) and records the taus first detected at it.
    fn flush(&mut self, t: u32) {
        if t == 0 {
            return;
        }
        self.apply_inputs(t);
        let (n_tau, slots) = (self.n_tau, self.slots);
        let threshold = 4 * self.n;
        for (cell, (changes, levels)) in self
            .level_changes
            .chunks_exact_mut(slots)
            .zip(self.levels.chunks_exact_mut(slots))
            .enumerate()
        {
            // Slot 0 (no level) is not coded.
            changes[usize::from(NO_LEVEL)] = 0;
            // Robots at the lowest undetected tau j's level or above: slots above j.
            let j = usize::from(self.detected[cell]);
            let count = &mut self.undetected_count[cell];
            for (eight, (changes, levels)) in changes
                .chunks_exact_mut(SLOT_STEP)
                .zip(levels.chunks_exact_mut(SLOT_STEP))
                .enumerate()
            {
                let mut changed = nonzero_eight(changes);
                while changed != 0 {
                    let i = changed.trailing_zeros() as usize;
                    changed &= changed - 1;
                    let slot = eight * SLOT_STEP + i;
                    let change = std::mem::take(&mut changes[i]);
                    levels[i] = levels[i].wrapping_add_signed(change);
                    if slot > j {
                        *count = count.wrapping_add_signed(change);
                    }
                    self.coder
                        .change((cell * n_tau + slot - 1) as u32, i32::from(change));
                }
            }
            // The counts fall as tau rises, so the taus ever detected are a prefix of the
            // ascending list: only the first undetected one can be detected now.
            let detected = &mut self.detected[cell];
            while usize::from(*detected) < n_tau && 5 * usize::from(*count) >= threshold {
                self.first_detect_s[cell * n_tau + usize::from(*detected)] = t;
                // The next tau's count: without the robots at this one's level.
                *count = count.wrapping_sub(levels[1 + usize::from(*detected)]);
                *detected += 1;
            }
        }
        self.coder.end_second();
    }

    /// Closes the last second and the open episodes (right-censored at the end of the run).
    pub fn finish(mut self) -> RunResult {
        self.flush(self.current_t);
        // Seconds the run never reached count no robot: every level back to 0 at the first.
        if (self.current_t as usize) < self.duration {
            let (n_tau, slots) = (self.n_tau, self.slots);
            for (cell, levels) in self.levels.chunks_exact(slots).enumerate() {
                for (level, &robots) in levels[1..=n_tau].iter().enumerate() {
                    if robots != 0 {
                        let row = (cell * n_tau + level) as u32;
                        self.coder.change(row, -i32::from(robots));
                    }
                }
            }
        }
        for _ in self.current_t as usize..self.duration {
            self.coder.end_second();
        }
        let end = self.shape.duration_s + 1;
        let n_pairs = self.pairs.len();
        let stride = self.duration + 1;
        let cells = self.long_end.len();
        for cell in 0..cells {
            if self.long_end[cell] == 0 {
                continue;
            }
            // No episode outlasts the run: bins past the duration are empty.
            let short = self.closed_short[cell..].iter().step_by(cells);
            for (d, &count) in short.enumerate().take(self.duration) {
                self.closed_hist[cell * stride + d + 1] += u32::from(count);
            }
            let end = SHORT.min(self.duration) as u32 + 1;
            self.long_end[cell] = self.long_end[cell].max(end);
        }
        // The episodes still open at the end, observed for d seconds, one cell (configuration,
        // pair) at a time: its robots' open episodes, into a row of the cell's lengths.
        let (n, open_since) = (self.n, &self.open_since);
        let censored_of = |cell: usize, row: &mut [u32], touched: &mut Vec<usize>| {
            let (config, pair) = (cell / n_pairs, cell % n_pairs);
            for robot in 0..n {
                let open = open_since.get((config * n + robot) * n_pairs + pair);
                if open != 0 {
                    let d = (end - open) as usize;
                    row[d] += 1;
                    touched.push(d);
                }
            }
        };
        let closed = ClosedEpisodes {
            hist: &mut self.closed_hist,
            long_end: &self.long_end,
            short: &self.closed_short,
            stride,
        };
        let episodes = occupied_bins(closed, n, censored_of);
        // All 0 again: `occupied_bins` cleared the rows it read.
        spare::EPISODE_HISTS.give(std::mem::take(&mut self.closed_hist));
        let duration_s = self.shape.duration_s;
        RunResult {
            scenario: self.shape.scenario.clone(),
            run_index: self.run_index,
            n: self.shape.n,
            n_configs: self.shape.configs.len() as u32,
            n_g: self.n_g as u32,
            n_tau: self.n_tau as u32,
            duration_s,
            quorum_levels: self.coder.finish(self.shape.level_shape()),
            latency_s: self
                .first_detect_s
                .iter()
                .map(|&s| if s == 0 { duration_s } else { s })
                .collect(),
            diversity_sum: self.diversity_sum,
            episodes,
        }
    }
}

/// [`RunAccumulator::open_since`] in the narrowest width that holds every second of the run:
/// `u16` up to 65,535 s (the paper's 900 s), which halves the table that most episode updates
/// miss the cache in (1.1 MB for the paper's HD100 grid); `u32` for longer runs.
enum OpenSince {
    Narrow(Vec<u16>),
    Wide(Vec<u32>),
}

impl OpenSince {
    /// `len` seconds, all 0 (no episode open), narrow if every second up to `duration_s` fits.
    fn new(len: usize, duration_s: u32) -> Self {
        if u16::try_from(duration_s).is_ok() {
            OpenSince::Narrow(vec![0; len])
        } else {
            OpenSince::Wide(vec![0; len])
        }
    }

    #[inline]
    fn get(&self, i: usize) -> u32 {
        match self {
            OpenSince::Narrow(v) => u32::from(v[i]),
            OpenSince::Wide(v) => v[i],
        }
    }

    /// Sets entry `i` to second `t` (at most the duration the table was made for).
    #[inline]
    fn set(&mut self, i: usize, t: u32) {
        match self {
            OpenSince::Narrow(v) => v[i] = t as u16,
            OpenSince::Wide(v) => v[i] = t,
        }
    }
}

/// A buffer for a run's coded levels ([`RunResult::quorum_levels`]) of `counts` counts,
/// recycled if one is kept. It holds a byte a count, more than a run's changes take unless
/// every level changes nearly every second (the paper's grid: 0.06-0.35 bytes a count), so
/// that a run allocates as much whatever its length; pages never written take no memory.
fn coded_buffer(counts: usize) -> Vec<u8> {
    let mut coded = spare::RUN_CHANGES.take(0, true);
    if coded.capacity() < counts {
        coded.reserve_exact(counts);
    }
    coded
}

/// [`RunAccumulator::level_of_input`] for strictly ascending `tau_percents` (at most 101 of
/// them): an input's level is the index of the highest tau at or below its max_percent, at
/// that index's slot plus 1.
fn levels_of_inputs(tau_percents: &[u8]) -> [u8; 256] {
    let mut table = [NO_LEVEL; 256];
    for (input, level) in table.iter_mut().enumerate() {
        let bin = input & 0x7f;
        if input == usize::from(NO_INPUT) || bin >= BIN_NONE {
            continue;
        }
        let met = tau_percents
            .iter()
            .take_while(|&&p| usize::from(p) <= bin)
            .count();
        *level = met as u8;
    }
    table
}

/// Bit i set iff `changes[i]` is not 0, for [`SLOT_STEP`] (8) slots of a cell. On x86-64 in
/// one SSE2 compare: most of a second's slots did not change.
#[inline]
fn nonzero_eight(changes: &[i16]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    if let Ok(eight) = <&[i16; 8]>::try_from(changes) {
        use core::arch::x86_64::*;
        // SAFETY: `eight` holds the 8 i16 (16 bytes) loaded; the compare, pack and mask are
        // register-only SSE2, which every x86-64 processor has.
        let zero = unsafe {
            let v = _mm_loadu_si128(eight.as_ptr().cast());
            let eq = _mm_cmpeq_epi16(v, _mm_setzero_si128());
            // Each i16 of all ones or zeros packed to a byte: one mask bit a slot.
            _mm_movemask_epi8(_mm_packs_epi16(eq, eq)) as u32 & 0xff
        };
        return !zero & 0xff;
    }
    changes
        .iter()
        .take(SLOT_STEP)
        .enumerate()
        .fold(0, |mask, (i, &c)| mask | (u32::from(c != 0) << i))
}

/// Bit k set iff byte k of `d` (little-endian) is not 0: a robot's states that changed, found
/// sixteen at a time (most of a robot's G keep theirs from one second to the next).
#[inline]
fn nonzero_bytes(d: u128) -> u32 {
    const LOW7: u64 = 0x7f7f_7f7f_7f7f_7f7f;
    let eight = |d: u64| {
        // Each byte's high bit: set iff the byte is not 0 (its low seven bits plus 0x7f carry
        // into it, or it was set); the multiply gathers the eight into the top byte.
        let high = (((d & LOW7) + LOW7) | d) & !LOW7;
        ((high >> 7).wrapping_mul(0x0102_0408_1020_4080) >> 56) as u32
    };
    eight(d as u64) | (eight((d >> 64) as u64) << 8)
}

/// The byte a (robot, config, G) state is kept as: its bin (max_percent 0..=100, or
/// [`BIN_NONE`]) with the ready flag in bit 7.
#[inline]
fn input_of(max_percent: Option<u8>, buffer_ready: bool) -> u8 {
    let bin = match max_percent {
        Some(m) => m.min(100),
        None => BIN_NONE as u8,
    };
    bin | if buffer_ready { 0x80 } else { 0 }
}

/// [`RunAccumulator::error_masks`]: for each G and each input byte, which of that G's pairs are
/// in error; empty if some G has more than 64 pairs.
fn error_masks(pairs: &[ResiliencePair], pair_start: &[usize]) -> Vec<u64> {
    let n_g = pair_start.len().saturating_sub(1);
    if (0..n_g).any(|g| pair_start[g + 1] - pair_start[g] > 64) {
        return Vec::new();
    }
    let mut masks = vec![0u64; n_g * 256];
    for g in 0..n_g {
        for input in 0..256usize {
            let (bin, ready) = (input & 0x7f, input & 0x80 != 0);
            if input == usize::from(NO_INPUT) || bin > BIN_NONE {
                continue;
            }
            let max_percent = (bin != BIN_NONE).then_some(bin as u8);
            for (i, pair) in pairs[pair_start[g]..pair_start[g + 1]].iter().enumerate() {
                let detects = max_percent.is_some_and(|m| pair.tau_pct <= m);
                if ready && detects == pair.error_is_detection() {
                    masks[g * 256 + input] |= 1 << i;
                }
            }
        }
    }
    masks
}

/// A run's finished episodes per (configuration, pair) cell and length: in `hist`'s row of
/// the cell (`stride` = duration + 1 lengths) up to its `long_end`, the short ones added in,
/// when that is not 0; else in `short` (lengths 1..=[`SHORT`], length-major as
/// [`RunAccumulator::closed_short`]), the row all 0.
struct ClosedEpisodes<'a> {
    hist: &'a mut [u32],
    long_end: &'a [u32],
    short: &'a [u8],
    stride: usize,
}

/// The episode bins of a run: every (cell, length) with a closed or censored episode, from
/// `closed` and `censored_of(cell, row, touched)`, which adds each of the cell's (at most
/// `per_cell`) censored episodes to `row` at its length and lists that length in `touched`;
/// ascending. A censored row is made for one cell at a time and cleared where touched, so the
/// censored episodes never take a run-sized table (10 MB of fresh pages a run for the paper's
/// grid); a cell is read from its short bins or its row up to the longest closed episode, and
/// up to its longest censored one, so `hist` (10 MB) is read, and cleared, only where it holds
/// episodes. Most long lengths are empty, so eight at a time are skipped with one test; the
/// bins are counted first, so the list is one allocation whatever the run's length.
fn occupied_bins(
    closed: ClosedEpisodes<'_>,
    per_cell: usize,
    censored_of: impl Fn(usize, &mut [u32], &mut Vec<usize>),
) -> Vec<EpisodeBin> {
    const SPAN: usize = 8;
    let stride = closed.stride;
    let short_lengths = SHORT.min(stride.saturating_sub(1));
    let mut censored = vec![0u32; stride];
    // A short cell's closed episodes: lengths 1..=short_lengths written for each, the rest 0.
    let mut from_short = vec![0u32; stride];
    let mut touched = Vec::with_capacity(per_cell);
    let mut episodes = spare::EPISODE_LISTS.take(0, true);
    for counting in [true, false] {
        let mut occupied = 0;
        for (cell, &end) in closed.long_end.iter().enumerate() {
            censored_of(cell, &mut censored, &mut touched);
            let end = end as usize;
            let (row, lengths): (&mut [u32], usize) = if end > 0 {
                let last = touched.iter().fold(end - 1, |m, &d| m.max(d));
                (&mut closed.hist[cell * stride..][..stride], last + 1)
            } else {
                let cells = closed.long_end.len();
                let short = closed.short[cell..]
                    .iter()
                    .step_by(cells)
                    .take(short_lengths);
                for (c, &s) in from_short[1..].iter_mut().zip(short) {
                    *c = u32::from(s);
                }
                let last = touched.iter().fold(short_lengths, |m, &d| m.max(d));
                (&mut from_short[..], last + 1)
            };
            for (span, (c8, z8)) in row[..lengths]
                .chunks(SPAN)
                .zip(censored[..lengths].chunks(SPAN))
                .enumerate()
            {
                let any = c8.iter().zip(z8).fold(0, |any, (&c, &z)| any | c | z);
                if any == 0 {
                    continue;
                }
                for (i, (&c, &z)) in c8.iter().zip(z8).enumerate() {
                    if c | z == 0 {
                        continue;
                    }
                    if counting {
                        occupied += 1;
                    } else {
                        episodes.push(EpisodeBin {
                            cell: cell as u32,
                            length_s: (span * SPAN + i) as u32,
                            closed: c,
                            censored: z,
                        });
                    }
                }
            }
            if end > 0 && !counting {
                row[..end].fill(0);
            }
            for &d in &touched {
                censored[d] = 0;
            }
            touched.clear();
        }
        if counting && episodes.capacity() < occupied {
            // An eighth more, so that a recycled list seldom grows for the next run.
            episodes.reserve_exact(occupied + occupied / 8);
        }
    }
    episodes
}

/// Sums over runs of one scenario; serialisable so a runner can checkpoint it instead of every run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Aggregate {
    pub shape: ScenarioShape,
    /// Run indices merged, ascending.
    pub run_indices: Vec<u32>,
    /// Same layout as [`QuorumLevels::counts`], summed over runs, as narrow as the runs
    /// allow. While a merge adds run files' coded level changes into it, it holds their sums
    /// second-major until the merge turns them into the counts' sums once
    /// ([`super::quorum_levels::counts_of_level_changes`]).
    pub quorum_sum: QuorumSums,
    /// `[run][cell]`: each run's T_c per (config, G, tau), in run order.
    pub latency_by_run: Vec<Vec<u32>>,
    pub diversity_sum: Vec<u64>,
    /// [(config * n_pairs + pair) * (duration + 1) + d]: recovered error episodes of length d,
    /// and right-censored episodes observed for d seconds, summed over runs.
    pub episodes: EpisodeSums,
}

impl Aggregate {
    /// An aggregate for any number of runs (quorum sums of 32 bits, episode sums of 64).
    pub fn new(shape: &ScenarioShape) -> Self {
        Aggregate::with_sums(shape, u64::from(u32::MAX))
    }

    /// An aggregate for at most `runs` runs, its sums as narrow as that allows: quorum sums of
    /// 16 bits when `runs` x N fits them, episode sums of 32 bits when `runs` x N x duration does.
    pub fn for_runs(shape: &ScenarioShape, runs: u32) -> Self {
        Aggregate::with_sums(shape, u64::from(runs))
    }

    /// Sums that hold `runs` runs.
    fn with_sums(shape: &ScenarioShape, runs: u64) -> Self {
        let n_cfg = shape.configs.len();
        let cells = n_cfg * shape.g_percents.len() * shape.tau_percents.len();
        let duration = shape.duration_s as usize;
        let episode_cells = n_cfg * resilience::pairs(shape).len() * (duration + 1);
        Aggregate {
            shape: shape.clone(),
            run_indices: Vec::new(),
            quorum_sum: QuorumSums::zeros(cells * duration, runs.saturating_mul(shape.n.into())),
            latency_by_run: Vec::new(),
            diversity_sum: vec![0; n_cfg * duration],
            episodes: EpisodeSums::zeros(
                episode_cells,
                runs.saturating_mul(Self::most_episodes(shape)),
            ),
        }
    }

    /// Adds one run; runs must come in strictly ascending run index and match the shape.
    pub fn add_run(&mut self, run: &RunResult) -> Result<(), MetricsError> {
        if run.quorum_levels.len() != self.quorum_sum.len() {
            return Err(self.shape_error(run));
        }
        self.check(run)?;
        if self.would_overflow() {
            // More runs than the narrow sums were made for.
            self.quorum_sum.widen();
        }
        match &mut self.quorum_sum {
            QuorumSums::Narrow(s) => run.quorum_levels.add_counts_into(s),
            QuorumSums::Wide(s) => run.quorum_levels.add_counts_into(s),
        }
        self.add_rest(run);
        Ok(())
    }

    /// Whether one more run could take a sum past what `quorum_sum`'s width holds.
    fn would_overflow(&self) -> bool {
        (self.runs() as u64 + 1) * u64::from(self.shape.n) > self.quorum_sum.capacity()
    }

    /// The most episodes a run puts in one bin: each of N robots at most one a second.
    fn most_episodes(shape: &ScenarioShape) -> u64 {
        u64::from(shape.n) * u64::from(shape.duration_s)
    }

    /// Adds one run whose quorum counts the caller adds into [`Aggregate::quorum_sum`] itself
    /// (the merge adds their level changes by [`crate::runfile::decode_adding_changes`], so
    /// that no run's counts are held whole, and turns them into counts once all runs are in); `run`'s own
    /// `quorum_levels` are ignored. The same checks as [`Aggregate::add_run`] otherwise.
    /// An error, too, if the run could take a sum past the sums' width, which the caller's
    /// additions would have wrapped: [`Aggregate::for_runs`] sizes them for every run.
    pub fn add_run_counted(&mut self, run: &RunResult) -> Result<(), MetricsError> {
        self.check(run)?;
        if self.would_overflow() {
            return Err(MetricsError::Shape(format!(
                "run {} of scenario {}: more runs than the quorum sums were sized for",
                run.run_index, run.scenario
            )));
        }
        self.add_rest(run);
        Ok(())
    }

    fn shape_error(&self, run: &RunResult) -> MetricsError {
        MetricsError::Shape(format!(
            "run {} of scenario {} does not match the scenario shape of {}",
            run.run_index, run.scenario, self.shape.scenario
        ))
    }

    /// The shape (but the quorum counts' length) and the run order. The latencies are checked
    /// against the shape, not against `quorum_sum`, which a parallel merge lends to the threads
    /// decoding runs while it adds the rest in run order.
    fn check(&self, run: &RunResult) -> Result<(), MetricsError> {
        let s = &self.shape;
        let cells = s.configs.len() * s.g_percents.len() * s.tau_percents.len();
        let same_shape = run.scenario == s.scenario
            && run.n == s.n
            && run.n_configs as usize == s.configs.len()
            && run.n_g as usize == s.g_percents.len()
            && run.n_tau as usize == s.tau_percents.len()
            && run.duration_s == s.duration_s
            && run.latency_s.len() * s.duration_s as usize == cells * s.duration_s as usize
            && run.diversity_sum.len() == self.diversity_sum.len();
        let stride = s.duration_s as usize + 1;
        let most = Self::most_episodes(s);
        let bins_fit = run.episodes.iter().all(|b| {
            b.length_s >= 1
                && b.length_s as usize <= s.duration_s as usize
                && (b.cell as usize + 1) * stride <= self.episodes.len()
                && u64::from(b.closed) + u64::from(b.censored) <= most
        });
        if !same_shape || !bins_fit {
            return Err(self.shape_error(run));
        }
        if self
            .run_indices
            .last()
            .is_some_and(|&last| run.run_index <= last)
        {
            return Err(MetricsError::Shape(format!(
                "run {} merged after run {}: runs must be merged in ascending order",
                run.run_index,
                self.run_indices.last().copied().unwrap_or(0)
            )));
        }
        Ok(())
    }

    /// Everything of a checked run but its quorum counts.
    fn add_rest(&mut self, run: &RunResult) {
        let stride = self.shape.duration_s as usize + 1;
        for (sum, &d) in self.diversity_sum.iter_mut().zip(&run.diversity_sum) {
            *sum += d;
        }
        let most = (self.runs() as u64 + 1).saturating_mul(Self::most_episodes(&self.shape));
        if most > self.episodes.capacity() {
            // More runs than the narrow sums were made for.
            self.episodes.widen();
        }
        for b in &run.episodes {
            let at = b.cell as usize * stride + b.length_s as usize;
            self.episodes.add(at, b.closed, b.censored);
        }
        self.latency_by_run.push(run.latency_s.clone());
        self.run_indices.push(run.run_index);
    }

    /// Number of runs merged so far (R).
    pub fn runs(&self) -> usize {
        self.run_indices.len()
    }

    /// Merges runs given in run order.
    pub fn merge<'a>(
        shape: &ScenarioShape,
        runs: impl IntoIterator<Item = &'a RunResult>,
    ) -> Result<Self, MetricsError> {
        let mut agg = Aggregate::new(shape);
        for run in runs {
            agg.add_run(run)?;
        }
        Ok(agg)
    }
}

/// Hands a finished run's coded counts and episode list back for the next run's accumulator
/// to fill (its largest buffers, 3-9 MB and 1-3 MB for the paper's grid): a worker that
/// simulates run after run then touches few fresh pages. Optional: a run not recycled is
/// simply freed.
pub fn recycle(run: RunResult) {
    spare::RUN_CHANGES.give(run.quorum_levels.into_coded());
    spare::EPISODE_LISTS.give(run.episodes);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run coded into a recycled buffer full of stale bytes comes out as observed: every
    /// second reached, zeros after a run that stopped early.
    #[test]
    fn recycled_buffers_hold_no_stale_count() {
        let shape = ScenarioShape::paper("hd25", 25, 200);
        let (n_g, n_tau) = (shape.g_percents.len(), shape.tau_percents.len());
        let run = |mut acc: RunAccumulator, reached: u32| {
            for t in 1..=reached {
                for robot in 0..25u16 {
                    for config in 0..shape.configs.len() {
                        // Robot r reads r + t percent (capped), so counts change every second.
                        let m = (u32::from(robot) + t).min(100) as u8;
                        acc.observe_robot(t, robot, config, &vec![Some(m); n_g], true);
                    }
                }
            }
            acc.finish()
        };
        for reached in [200, 150, 64, 1] {
            spare::RUN_CHANGES.give(vec![0xff; 1 << 16]);
            let r = run(RunAccumulator::new(&shape, 0), reached);
            let counts = r.quorum_levels.counts();
            for (i, &tau) in shape.tau_percents.iter().enumerate() {
                for t in 1..=200u32 {
                    let want = if t <= reached {
                        (0..25u32)
                            .filter(|&robot| (robot + t).min(100) >= u32::from(tau))
                            .count()
                    } else {
                        0
                    };
                    for cell in [0, 21 * n_g - 1] {
                        let at = (cell * n_tau + i) * 200 + t as usize - 1;
                        assert_eq!(usize::from(counts[at]), want, "tau {tau} t {t}");
                    }
                }
            }
        }
    }

    /// `nonzero_bytes` marks exactly the bytes that are not 0: each byte value in each of the
    /// sixteen places (0x80 and 0x7f are where the carry trick could go wrong), and
    /// pseudo-random mixes of zero and nonzero bytes.
    #[test]
    fn nonzero_bytes_marks_each_nonzero_byte() {
        let naive =
            |d: u128| (0..16).fold(0u32, |m, k| m | (u32::from((d >> (8 * k)) as u8 != 0) << k));
        for k in 0..16 {
            for v in 0..=255u128 {
                let d = v << (8 * k);
                assert_eq!(nonzero_bytes(d), naive(d), "byte {k} = {v:#x}");
                let others = !(0xffu128 << (8 * k)) & 0x0180_7f01_80ff_0001_7f80_0102_0300_ff01;
                assert_eq!(
                    nonzero_bytes(d | others),
                    naive(d | others),
                    "byte {k} = {v:#x}"
                );
            }
        }
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..10_000 {
            let mut d = 0u128;
            for k in 0..16 {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                if x & 3 == 0 {
                    d |= u128::from((x >> 8) as u8) << (8 * k);
                }
            }
            assert_eq!(nonzero_bytes(d), naive(d), "{d:#034x}");
        }
    }

    /// The coded levels give every count and T_c that the robots' observed states give when
    /// counted one by one: taus not every percent (from 0, up to 100), states with too few
    /// messages, seconds nobody is observed in, robots observed twice a second, runs that stop
    /// early.
    #[test]
    fn levels_give_the_counts_and_latencies_of_the_states() {
        let mut next = crate::test_draws::xorshift64(0x7a75_1e7e);
        for (taus, n, duration, reached) in [
            (vec![0u8, 37, 50, 99, 100], 7u16, 40u32, 40u32),
            (vec![50, 51, 52], 5, 30, 17),
            ((0..=100).collect::<Vec<u8>>(), 9, 25, 25),
            (vec![100], 4, 12, 12),
        ] {
            let mut shape = ScenarioShape::paper("t", n, duration);
            shape.tau_percents = taus.clone();
            shape.configs.truncate(2);
            shape.g_percents.truncate(3);
            shape.validate().unwrap();
            let (n_cfg, n_g, n_tau) = (2usize, 3usize, taus.len());
            let nn = usize::from(n);
            let mut acc = RunAccumulator::new(&shape, 0);
            // [(config * n + robot) * n_g + g]: the state in force (max_percent), None at first.
            let mut state = vec![None::<u8>; n_cfg * nn * n_g];
            let mut want = vec![0u16; n_cfg * n_g * n_tau * duration as usize];
            let mut latency = vec![duration; n_cfg * n_g * n_tau];
            for t in 1..=reached {
                let quiet = t > 1 && next().is_multiple_of(5);
                for robot in 0..n {
                    for config in 0..n_cfg {
                        for g in 0..n_g {
                            if quiet || (t > 1 && next().is_multiple_of(3)) {
                                continue;
                            }
                            for _ in 0..1 + next() % 2 {
                                let m = match next() % 4 {
                                    0 => None,
                                    _ => Some((next() % 110) as u8),
                                };
                                state[(config * nn + usize::from(robot)) * n_g + g] = m;
                                acc.observe_second(
                                    t,
                                    robot,
                                    config,
                                    g,
                                    m,
                                    next().is_multiple_of(2),
                                );
                            }
                        }
                    }
                }
                if quiet {
                    acc.begin_second(t);
                }
                for config in 0..n_cfg {
                    for g in 0..n_g {
                        for (j, &tau) in taus.iter().enumerate() {
                            let count = (0..nn)
                                .filter(|&r| {
                                    state[(config * nn + r) * n_g + g]
                                        .is_some_and(|m| m.min(100) >= tau)
                                })
                                .count();
                            let row = (config * n_g + g) * n_tau + j;
                            want[row * duration as usize + t as usize - 1] = count as u16;
                            if 5 * count >= 4 * nn && latency[row] == duration {
                                latency[row] = t;
                            }
                        }
                    }
                }
            }
            let run = acc.finish();
            let what = format!("taus {taus:?}, {reached} of {duration} s");
            assert_eq!(run.quorum_levels.counts(), want, "{what}");
            assert_eq!(run.latency_s, latency, "{what}");
        }
    }

    /// The episode bins of runs with long episodes, short ones and full short bins, each run
    /// after the other in one process (the closed-episode table passed from run to run, which
    /// `finish` clears only where it wrote): every run gives the bins the same run gives first,
    /// and they are those the robots' episodes give when counted one by one.
    #[test]
    fn recycled_episode_tables_hold_no_stale_episode() {
        let shape = ScenarioShape::paper("hd25", 5, 700);
        let n_g = shape.g_percents.len();
        // Robot r of configuration c: 100 % for the seconds of a square wave of period p(r, c),
        // else 0 %, so every resilience pair has episodes of p / 2 seconds, up to 300 s.
        let period = |robot: u32, config: u32| [2, 6, 40, 260, 600][robot as usize] + 2 * config;
        let run = |k: u32| {
            let mut acc = RunAccumulator::new(&shape, k);
            for t in 1..=700u32 {
                for robot in 0..5u16 {
                    for config in 0..shape.configs.len() {
                        let p = period(u32::from(robot), config as u32);
                        let m = if (t / (p / 2)) % 2 == 1 { 100 } else { 0 };
                        acc.observe_robot(t, robot, config, &vec![Some(m); n_g], true);
                    }
                }
            }
            acc.finish()
        };
        let first = run(0).episodes;
        assert!(first.iter().any(|b| b.length_s > 128 && b.closed > 0));
        for k in 1..4 {
            assert_eq!(run(k).episodes, first, "run {k}");
        }
        // Each pair counts one robot's episodes: robot r's half periods, in each configuration.
        let closed: u32 = first.iter().map(|b| b.closed).sum();
        let censored: u32 = first.iter().map(|b| b.censored).sum();
        let mut want = (0u32, 0u32);
        for config in 0..shape.configs.len() as u32 {
            for robot in 0..5 {
                let half = period(robot, config) / 2;
                // Its error episodes under the pairs where 100 % is wrong, then where 0 % is:
                // closed when the wave turns, the last one censored if still open at 700 s.
                let in_error = |t: u32, wrong_high: bool| ((t / half) % 2 == 1) == wrong_high;
                for wrong_high in [false, true] {
                    let mut open = false;
                    let mut episodes = (0, 0);
                    for t in 1..=700u32 {
                        let e = in_error(t, wrong_high);
                        if open && !e {
                            episodes.0 += 1;
                        }
                        open = e;
                    }
                    if open {
                        episodes.1 += 1;
                    }
                    let pairs_wrong = resilience::pairs(&shape)
                        .iter()
                        .filter(|p| p.error_is_detection() == wrong_high)
                        .count() as u32;
                    want.0 += episodes.0 * pairs_wrong;
                    want.1 += episodes.1 * pairs_wrong;
                }
            }
        }
        assert_eq!((closed, censored), want);
    }

    /// Hundreds of episodes of one length in one cell (more than a short bin holds) are all
    /// counted: one robot in and out of error every second for 1,200 s.
    #[test]
    fn short_bins_overflow_into_the_histogram() {
        let shape = ScenarioShape::paper("hd25", 25, 1200);
        let n_g = shape.g_percents.len();
        let mut acc = RunAccumulator::new(&shape, 0);
        assert!(matches!(acc.open_since, OpenSince::Narrow(_)));
        for t in 1..=1200u32 {
            for robot in 0..25u16 {
                for config in 0..shape.configs.len() {
                    // Robot 0 of configuration 0 swings between 0 % and 100 %: under every
                    // pair, one of the two is the error.
                    let m = if robot == 0 && config == 0 && t % 2 == 0 {
                        100
                    } else {
                        0
                    };
                    acc.observe_robot(t, robot, config, &vec![Some(m); n_g], true);
                }
            }
        }
        let r = acc.finish();
        let pairs = resilience::pairs(&shape);
        for (p, _) in pairs.iter().enumerate() {
            let one_second = |b: &&EpisodeBin| b.cell as usize == p && b.length_s == 1;
            let bin = r.episodes.iter().find(one_second).expect("episodes of 1 s");
            // 600 episodes: 600 closed, or 599 closed and the last one censored.
            assert_eq!(bin.closed + bin.censored, 600, "pair {p}");
            assert!(bin.closed >= 599, "pair {p}");
        }
    }

    /// The per-G error masks give the same episodes as checking every pair of the G, and the
    /// narrow episode starts the same as the wide ones.
    #[test]
    fn error_masks_change_no_episode() {
        let shape = ScenarioShape::paper("hd25", 25, 60);
        let mut fast = RunAccumulator::new(&shape, 0);
        let mut plain = RunAccumulator::new(&shape, 0);
        assert!(!fast.error_masks.is_empty());
        plain.error_masks.clear();
        let OpenSince::Narrow(narrow) = &plain.open_since else {
            panic!("a 60 s run keeps its episode starts narrow");
        };
        plain.open_since = OpenSince::Wide(vec![0; narrow.len()]);
        // A fixed xorshift stream of inputs that stay put for a while, as buffers do.
        let mut x: u32 = 0x9e37_79b9;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x
        };
        let mut state = vec![(None, false); 25 * shape.configs.len() * shape.g_percents.len()];
        for t in 1..=60 {
            for (i, s) in state.iter_mut().enumerate() {
                if next() % 4 == 0 {
                    let r = next();
                    *s = ((r % 7 != 0).then_some((r >> 8) as u8 % 101), r % 5 != 0);
                }
                let (robot, cg) = ((i % 25) as u16, i / 25);
                let (config, g) = (cg / shape.g_percents.len(), cg % shape.g_percents.len());
                fast.observe_second(t, robot, config, g, s.0, s.1);
                plain.observe_second(t, robot, config, g, s.0, s.1);
            }
        }
        let (a, b) = (fast.finish(), plain.finish());
        assert!(
            a.episodes.len() > 100,
            "too few episodes to compare: {}",
            a.episodes.len()
        );
        assert_eq!(a, b);
    }
}
