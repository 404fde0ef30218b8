//! Resilience per (G, tau) pair of the set |G - tau| <= 0.05, as the authors' analysis computes it:
//! E_r(G, tau) = that pair's error episodes / (R N); T_r(G, tau) = mean of a Weibull fitted with right
//! censoring to that pair's episodes, only when it has at least [`MIN_EPISODES_FOR_FIT`] of them.
//! A configuration is the cloud of its pairs; [`Cloud`] holds the medians the figure and the summary use.
//!
//! The authors' threshold (`fit_recovery`, `len(a_data) > 100`) counts a zero-length censored entry they
//! prepend to every pair's sorted durations, so a pair is fitted from 100 episodes on. That padding entry
//! itself is not reproduced: a censoring at time ~0 adds nothing to the likelihood.

use super::stats::{fit_weibull_censored, kaplan_meier, km_sup_distance, median};
use super::stats::{Observation, SurvivalStep, Weibull};
use super::{ConfigId, ScenarioShape, RESILIENCE_HALF_WIDTH_PCT};

/// Fewest episodes a pair needs for its Weibull fit (the authors' rule; see the module text).
pub const MIN_EPISODES_FOR_FIT: u64 = 100;

/// One (G, tau) pair of the resilience set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ResiliencePair {
    /// Index of G in the shape's `g_percents`.
    pub g_index: usize,
    pub g_pct: u8,
    pub tau_pct: u8,
}

impl ResiliencePair {
    /// G < tau: b_q = 1 is the error; otherwise b_q = 0 is.
    pub fn error_is_detection(&self) -> bool {
        self.g_pct < self.tau_pct
    }
}

/// The resilience set of a shape, G-major and tau ascending: every (G, tau) with |G - tau| <= 0.05, compared
/// exactly on integer percents. (The authors compare `abs(float(G) - float(tau)) <= 0.05` in floating point,
/// which drops 13 of the paper grid's 23 pairs at exactly 0.05, e.g. (0.60, 0.65): 121 pairs there, 134 here.)
pub fn pairs(shape: &ScenarioShape) -> Vec<ResiliencePair> {
    let mut out = Vec::new();
    for (g_index, &g_pct) in shape.g_percents.iter().enumerate() {
        for &tau_pct in &shape.tau_percents {
            if g_pct.abs_diff(tau_pct) <= RESILIENCE_HALF_WIDTH_PCT {
                out.push(ResiliencePair {
                    g_index,
                    g_pct,
                    tau_pct,
                });
            }
        }
    }
    out
}

/// Resilience of one configuration at one (G, tau) pair.
#[derive(Clone, Debug, PartialEq)]
pub struct ResilienceRow {
    pub scenario: String,
    pub config: ConfigId,
    pub g_pct: u8,
    pub tau_pct: u8,
    /// Error episodes of this pair over all robots and runs (recovered + censored).
    pub episodes: u64,
    pub censored: u64,
    /// Episodes / (R N).
    pub e_r: f64,
    /// Weibull mean recovery time in seconds; None below [`MIN_EPISODES_FOR_FIT`] episodes or when the fit is
    /// undefined (no recovery, or no spread in the durations).
    pub t_r: Option<f64>,
    pub weibull: Option<Weibull>,
    /// Largest gap between the Kaplan-Meier curve and the fitted Weibull survival.
    pub km_sup_distance: Option<f64>,
    /// The Kaplan-Meier curve of the episodes. The tables keep it only for each configuration's
    /// [`check_pair`] (empty for the other rows).
    pub km: Vec<SurvivalStep>,
}

/// The row of one pair from its episode-length histograms, indexed by length in seconds (index 0 unused:
/// an episode lasts at least 1 s). `robot_runs` is R N.
pub fn row(
    scenario: &str,
    config: ConfigId,
    pair: ResiliencePair,
    closed: &[u64],
    censored: &[u64],
    robot_runs: f64,
) -> ResilienceRow {
    let observations: Vec<Observation> = closed
        .iter()
        .zip(censored)
        .enumerate()
        .filter(|&(_, (&e, &c))| e + c > 0)
        .map(|(d, (&events, &censored))| Observation {
            time: d as f64,
            events,
            censored,
        })
        .collect();
    let n_censored: u64 = censored.iter().sum();
    let episodes = closed.iter().sum::<u64>() + n_censored;
    let km = kaplan_meier(&observations);
    let weibull = if episodes >= MIN_EPISODES_FOR_FIT {
        fit_weibull_censored(&observations)
    } else {
        None
    };
    ResilienceRow {
        scenario: scenario.to_string(),
        config,
        g_pct: pair.g_pct,
        tau_pct: pair.tau_pct,
        episodes,
        censored: n_censored,
        e_r: if robot_runs > 0.0 {
            episodes as f64 / robot_runs
        } else {
            0.0
        },
        t_r: weibull.map(|w| w.mean()),
        km_sup_distance: weibull.map(|w| km_sup_distance(&km, &w)),
        weibull,
        km,
    }
}

/// A configuration's cloud of pairs, summarised by medians.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cloud {
    /// Pairs in the resilience set.
    pub pairs: usize,
    /// Pairs with a Weibull fit (the points the scatter draws).
    pub fitted: usize,
    /// Median E_r over every pair of the set.
    pub e_r_all: Option<f64>,
    /// Median E_r and median T_r over the fitted pairs (the scatter's median marker).
    pub e_r_fitted: Option<f64>,
    pub t_r_fitted: Option<f64>,
}

/// Medians of one configuration's rows (pass only that configuration's rows).
pub fn cloud<'a>(rows: impl IntoIterator<Item = &'a ResilienceRow>) -> Cloud {
    let (mut all, mut fit_e, mut fit_t) = (Vec::new(), Vec::new(), Vec::new());
    for r in rows {
        all.push(r.e_r);
        if let Some(t) = r.t_r {
            fit_e.push(r.e_r);
            fit_t.push(t);
        }
    }
    Cloud {
        pairs: all.len(),
        fitted: fit_t.len(),
        e_r_all: median(&all),
        e_r_fitted: median(&fit_e),
        t_r_fitted: median(&fit_t),
    }
}

/// The pair whose Kaplan-Meier curve stands for a configuration in the fit check: most episodes among the
/// fitted pairs, the first in (G, tau) order on ties; None when no pair was fitted.
pub fn check_pair<'a>(
    rows: impl IntoIterator<Item = &'a ResilienceRow>,
) -> Option<&'a ResilienceRow> {
    let mut best: Option<&ResilienceRow> = None;
    for r in rows.into_iter().filter(|r| r.weibull.is_some()) {
        if best.is_none_or(|b| r.episodes > b.episodes) {
            best = Some(r);
        }
    }
    best
}
