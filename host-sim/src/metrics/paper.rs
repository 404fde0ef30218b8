//! The paper's scenarios and experiment grid, in one place: the experiment presets, the accumulators'
//! shapes, the figures' layout and the summary's judgements all read them from here.

/// One of the paper's scenarios as the metrics know it: its name and swarm size (the arena belongs to the
/// experiment presets).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PaperScenario {
    pub name: &'static str,
    pub robots: u16,
}

/// The paper's scenarios in its figures' column order: LD25, HD25, HD100.
pub const SCENARIOS: [PaperScenario; 3] = [
    PaperScenario {
        name: "ld25",
        robots: 25,
    },
    PaperScenario {
        name: "hd25",
        robots: 25,
    },
    PaperScenario {
        name: "hd100",
        robots: 100,
    },
];

/// The paper's scenario names in its figures' column order.
pub const FIGURE_ORDER: [&str; 3] = [SCENARIOS[0].name, SCENARIOS[1].name, SCENARIOS[2].name];

/// Ground truths G = 0.52, 0.56, ..., 1.00 in percent (13 values; the step from 0.96 to 1.00 is the last).
pub const G_PERCENTS: [u8; 13] = [52, 56, 60, 64, 68, 72, 76, 80, 84, 88, 92, 96, 100];

/// Smallest and largest threshold tau in percent; every integer percent in between is on the grid (51 values).
pub const TAU_PERCENT_RANGE: (u8, u8) = (50, 100);

/// The paper's timeout means, in seconds, ascending (the figure rows).
pub const T_M_S: [u32; 5] = [60, 120, 180, 300, 600];

/// The paper's minimum buffer size B_m.
pub const MIN_MESSAGES: u8 = 5;

/// Runs per configuration R and simulated seconds per run.
pub const RUNS: u32 = 100;
pub const DURATION_S: u32 = 900;

/// Thresholds tau in percent, ascending.
pub fn tau_percents() -> Vec<u8> {
    (TAU_PERCENT_RANGE.0..=TAU_PERCENT_RANGE.1).collect()
}

/// The AN_t^k mask sizes k1 = 1, k2 = N/5, k3 = 2N/5 (integer division; at least 1).
pub fn ks(n: u16) -> [u16; 3] {
    [1, (n / 5).max(1), (2 * n / 5).max(1)]
}

/// The scenario of this name, if it is one of the paper's.
pub fn scenario(name: &str) -> Option<PaperScenario> {
    SCENARIOS.iter().copied().find(|s| s.name == name)
}

/// Position of a scenario in the figures' column order: the paper's first, then any other in the given order.
pub fn figure_rank(name: &str) -> usize {
    FIGURE_ORDER
        .iter()
        .position(|&n| n == name)
        .unwrap_or(FIGURE_ORDER.len())
}
