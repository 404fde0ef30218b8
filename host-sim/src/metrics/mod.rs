//! The paper's measurements: message diversity, quorum map, isolines, latency and resilience.
//!
//! How the simulator feeds it (one [`RunAccumulator`] per (scenario, run), run on any thread):
//!
//! ```text
//! let shape = ScenarioShape::paper("hd25", 25, 900);          // 21 configs, 13 G, 51 tau
//! let mut acc = RunAccumulator::new(&shape, run_index);
//! for t in 1..=900 {                                          // after simulating second t
//!     for robot in 0..n { for config in 0..21 { for g_index in 0..13 {
//!         acc.observe_second(t, robot, config, g_index, max_percent, buffer_ready);
//!     }}}
//!     for config in 0..21 { acc.observe_diversity(t, config, distinct_senders_sum_over_robots); }
//! }
//! let run: RunResult = acc.finish();                          // serde: save it, reload on --resume
//! // later, per scenario, in run order:
//! let mut agg = Aggregate::new(&shape);
//! for run in runs { agg.add_run(&run)?; }
//! let mut tables = Tables::default();
//! tables.extend(agg.tables());                                // one per scenario (analysis.rs)
//! tables::write_csv(dir, &tables)?; figures::draw_all(dir, &tables)?; summary::write(dir, &tables)?;
//! manifest::write(dir, &tables, &experiment_parameters, &seeds, wall_time_s)?;
//! ```
//!
//! Conventions (the authors log once per simulated second):
//! - Seconds are `t = 1..=duration_s`, counted from the run's start (ARK's start-up included, nothing is
//!   subtracted); an observation at second t is the robot's state at the end of second t. Observations with
//!   `t = 0` or `t > duration_s` are ignored (and trip a debug assertion). T_c is such a t. The authors' 1 Hz
//!   samples carry a 0-based index i, sample i being (about) the end of second i + 1: t = i + 1.
//! - G and tau are integer percents: G_j = 52 + 4 j, tau = 50..=100; b_q(tau = p/100) is
//!   `max_percent.is_some_and(|m| p <= m)`. No floating-point comparison decides membership anywhere.
//! - Q(t) = (robots with b_q = 1) / N. Detection at second t: at least 0.8 N robots (`5 count >= 4 N`).
//! - Error episodes only for pairs with |G - tau| <= 5 percent points, kept per pair; see [`accumulate`] and
//!   [`resilience`].

pub mod accumulate;
pub mod analysis;
mod exp_lanes;
pub mod isolines;
pub mod latency;
pub mod manifest;
pub mod paper;
pub mod quorum_levels;
pub mod resilience;
pub mod stats;
pub mod summary;
pub mod sums;
pub mod tables;

pub use accumulate::{recycle, Aggregate, EpisodeBin, RunAccumulator, RunResult};
pub use quorum_levels::{LevelShape, QuorumLevels};
pub use sums::{EpisodeSums, QuorumSums, SumWord};
pub use tables::Tables;

use serde::{Deserialize, Serialize};

/// The three protocols as they appear in the output tables.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ProtocolName {
    An,
    AnT,
    AnTk,
}

impl ProtocolName {
    /// The spelling used in the CSV `protocol` column.
    pub fn as_str(self) -> &'static str {
        match self {
            ProtocolName::An => "an",
            ProtocolName::AnT => "an-t",
            ProtocolName::AnTk => "an-tk",
        }
    }
}

/// One protocol configuration of a scenario: what the CSV columns `protocol,t_m,k` hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ConfigId {
    pub protocol: ProtocolName,
    /// Mean timeout T_m in seconds; 0 for AN.
    pub t_m_s: u32,
    /// Masked entries; 0 unless AN_t^k.
    pub k: u16,
}

/// Detection isoline and latency level (Q >= 0.8), as a fraction.
pub const DETECT_LEVEL: f64 = 0.8;
/// Rejection isoline level (Q <= 0.2).
pub const REJECT_LEVEL: f64 = 0.2;
/// Half-width of the resilience set |G - tau| <= 0.05, in percent points.
pub const RESILIENCE_HALF_WIDTH_PCT: u8 = 5;
/// Latency margin G - tau >= 0.1, in percent points (exact on integer percents).
pub const LATENCY_MARGIN_PCT: u8 = 10;

/// Everything the accumulators need to know about a scenario: its size and its grid.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScenarioShape {
    /// Scenario name as written in the CSV `scenario` column (hd25, ld25, hd100 or custom).
    pub scenario: String,
    /// Number of robots N.
    pub n: u16,
    /// Minimum buffer size B_m (for the diversity reference line B_m / (N - 1)).
    pub min_messages: u8,
    /// Protocol configurations, in the order of the `config` index passed to the accumulator.
    pub configs: Vec<ConfigId>,
    /// Ground truths in percent, ascending, in the order of `g_index`.
    pub g_percents: Vec<u8>,
    /// Thresholds in percent, ascending.
    pub tau_percents: Vec<u8>,
    /// Simulated seconds per run; observations are for t = 1..=duration_s.
    pub duration_s: u32,
}

impl ScenarioShape {
    /// The rows and seconds of a run's quorum counts: a row per (configuration, G, tau).
    pub fn level_shape(&self) -> LevelShape {
        LevelShape {
            rows: (self.configs.len() * self.g_percents.len() * self.tau_percents.len()) as u32,
            n_tau: self.tau_percents.len() as u32,
            seconds: self.duration_s,
        }
    }

    /// The paper's grid for a swarm of `n` robots: AN; AN_t x T_m; AN_t^k x {1, N/5, 2N/5} x T_m
    /// (21 configurations, AN_t^k ordered k-major then T_m), G = 52..=100 step 4, tau = 50..=100.
    pub fn paper(scenario: &str, n: u16, duration_s: u32) -> Self {
        let mut configs = vec![ConfigId {
            protocol: ProtocolName::An,
            t_m_s: 0,
            k: 0,
        }];
        for &t_m_s in &paper::T_M_S {
            configs.push(ConfigId {
                protocol: ProtocolName::AnT,
                t_m_s,
                k: 0,
            });
        }
        for k in paper::ks(n) {
            for &t_m_s in &paper::T_M_S {
                configs.push(ConfigId {
                    protocol: ProtocolName::AnTk,
                    t_m_s,
                    k,
                });
            }
        }
        ScenarioShape {
            scenario: scenario.to_string(),
            n,
            min_messages: paper::MIN_MESSAGES,
            configs,
            g_percents: paper::G_PERCENTS.to_vec(),
            tau_percents: paper::tau_percents(),
            duration_s,
        }
    }

    /// Checks what the accumulators rely on; a clear message instead of a panic later.
    pub fn validate(&self) -> Result<(), MetricsError> {
        let bad = |why: &str| {
            Err(MetricsError::Shape(format!(
                "scenario {}: {why}",
                self.scenario
            )))
        };
        if self.n < 2 {
            return bad("needs at least 2 robots");
        }
        if self.configs.is_empty() || self.g_percents.is_empty() || self.tau_percents.is_empty() {
            return bad("empty configuration, G or tau list");
        }
        if self.duration_s == 0 {
            return bad("duration must be at least 1 s");
        }
        let ascending = |v: &[u8]| v.windows(2).all(|w| w[0] < w[1]) && v.iter().all(|&p| p <= 100);
        if !ascending(&self.g_percents) || !ascending(&self.tau_percents) {
            return bad("G and tau percents must be strictly ascending and at most 100");
        }
        Ok(())
    }
}

/// Errors of the metrics layer: inconsistent inputs and I/O.
#[derive(Debug)]
pub enum MetricsError {
    Shape(String),
    Io(std::io::Error),
    Plot(String),
}

impl std::fmt::Display for MetricsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MetricsError::Shape(s) => write!(f, "metrics: {s}"),
            MetricsError::Io(e) => write!(f, "metrics: i/o: {e}"),
            MetricsError::Plot(s) => write!(f, "figures: {s}"),
        }
    }
}

impl std::error::Error for MetricsError {}

impl From<std::io::Error> for MetricsError {
    fn from(e: std::io::Error) -> Self {
        MetricsError::Io(e)
    }
}
