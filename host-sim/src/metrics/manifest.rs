//! manifest.json: everything needed to tell how an output directory was made.
//!
//! The runner supplies what only it knows (its parameters, the seeds, the wall time); this module adds the
//! scenarios and configurations of the tables, the metric conventions, the resolved crate versions and the
//! list of outputs.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;
use serde_json::{json, Value};

use super::resilience::MIN_EPISODES_FOR_FIT;
use super::summary::{ACCURACY_TOLERANCE_G, AN_BIAS_MIN_G, LATENCY_SIMILAR_FRACTION};
use super::{
    MetricsError, Tables, DETECT_LEVEL, LATENCY_MARGIN_PCT, REJECT_LEVEL, RESILIENCE_HALF_WIDTH_PCT,
};

/// The workspace lock file, read at compile time: the exact versions this binary was built with.
const CARGO_LOCK: &str = include_str!("../../../Cargo.lock");

/// Crates whose versions decide the numbers or the figures.
const TRACKED_CRATES: [&str; 8] = [
    "host-sim",
    "qs-core",
    "rand_core",
    "rand_xorshift",
    "rayon",
    "serde",
    "plotters",
    "epaint_default_fonts",
];

/// `name -> version` for the tracked crates, from Cargo.lock (a crate locked at two versions lists both).
pub fn crate_versions() -> BTreeMap<String, String> {
    let mut out: BTreeMap<String, String> = BTreeMap::new();
    let mut name: Option<&str> = None;
    for line in CARGO_LOCK.lines() {
        let value = |l: &str, key: &str| {
            l.strip_prefix(key)
                .map(|v| v.trim().trim_matches('"').to_string())
        };
        if let Some(n) = value(line, "name = ") {
            name = TRACKED_CRATES.iter().copied().find(|c| *c == n);
        } else if let (Some(n), Some(v)) = (name, value(line, "version = ")) {
            out.entry(n.to_string())
                .and_modify(|old| *old = format!("{old}, {v}"))
                .or_insert(v);
            name = None;
        }
    }
    out
}

/// The conventions the tables follow, written out so a reader of the outputs needs no source.
fn conventions() -> Value {
    json!({
        "sampling": "one observation per robot per simulated second, t = 1..=duration_s, the state at the end of second t, counted from the run's start (ARK's start-up included, nothing subtracted)",
        "first_sample_s": 1,
        "authors_sample_index": "the authors' analysis (data_extractor.py) indexes its 1 Hz samples from 0: it keeps every 10th line of the 10 Hz per-robot log and pads missing samples at the front, so the last sample is the run's last second and sample i lies within the 0.9 s before the end of second i + 1. Here t = i + 1: a detected T_c here is theirs + 1 s; never detected is duration_s in both (their `ticks`, the sample count)",
        "quorum_map": "median over t of the run-averaged Q(t) (sum over runs of robots with b_q = 1, divided by R N)",
        "detect_level": DETECT_LEVEL,
        "reject_level": REJECT_LEVEL,
        "isolines": "per tau, the first j with map(G_j) >= level > map(G_{j-1}), linear interpolation in G; empty if the map is already >= level at the smallest G or never reaches it",
        "latency": format!("per run the first second t (1-based, from the run's start) with at least 0.8 N robots at b_q = 1 (duration_s if never), median over runs; per tau at the smallest G with G - tau >= {:.2} (integer percents, exact) and map >= 0.8 (tolerance 1e-9)", f64::from(LATENCY_MARGIN_PCT) / 100.0),
        "resilience_set": format!("|G - tau| <= {:.2} (integer percents, exact)", f64::from(RESILIENCE_HALF_WIDTH_PCT) / 100.0),
        "error_episode": "maximal run of seconds in which b_q is wrong (1 when G < tau, 0 when G >= tau) while the buffer holds >= B_m entries; its length is the number of such seconds; still open at the end: right-censored, observed length",
        "resilience_rows": "one row per configuration and (G, tau) pair of the resilience set; a configuration is the cloud of its pairs, summarised by per-pair medians",
        "e_r": "per (G, tau) pair: that pair's episodes / (R N)",
        "t_r": format!("per (G, tau) pair: mean lambda Gamma(1 + 1/rho) of a Weibull fitted by maximum likelihood with right censoring to that pair's episodes; empty below {MIN_EPISODES_FOR_FIT} episodes (the authors' len > 100 counts one padding entry) or when the fit is undefined"),
        "km_curve": "Kaplan-Meier and fitted Weibull survival of each configuration's fit-check pair (the fitted pair with most episodes)",
        "diversity": "distinct senders among unmasked buffer entries, summed over robots and runs, / (R N (N - 1))",
        "summary_tolerances": {
            "an_bias_min_g": AN_BIAS_MIN_G,
            "accuracy_tolerance_g": ACCURACY_TOLERANCE_G,
            "latency_similar_fraction": LATENCY_SIMILAR_FRACTION,
        },
    })
}

/// Writes `manifest.json` into `dir`: `parameters` and `seeds` as the runner serialises them, plus the
/// scenarios, conventions, crate versions, wall time and outputs.
pub fn write<P: Serialize, S: Serialize>(
    dir: &Path,
    tables: &Tables,
    parameters: &P,
    seeds: &S,
    wall_time_s: f64,
) -> Result<(), MetricsError> {
    let scenarios: Vec<Value> = tables
        .scenarios
        .iter()
        .map(|s| {
            json!({
                "scenario": s.scenario,
                "n": s.n,
                "min_messages": s.min_messages,
                "runs": s.runs,
                "duration_s": s.duration_s,
                "configs": s.configs.iter().map(|c| json!({"protocol": c.protocol.as_str(), "t_m": c.t_m_s, "k": c.k})).collect::<Vec<_>>(),
            })
        })
        .collect();
    let to_value =
        |v: serde_json::Result<Value>| v.map_err(|e| MetricsError::Shape(format!("manifest: {e}")));
    let manifest = json!({
        "tool": "host-sim reproduce",
        "parameters": to_value(serde_json::to_value(parameters))?,
        "seeds": to_value(serde_json::to_value(seeds))?,
        "scenarios": scenarios,
        "conventions": conventions(),
        "crate_versions": crate_versions(),
        "wall_time_s": wall_time_s,
        "outputs": [
            "diversity.csv", "quorum_map.csv", "isolines.csv", "latency.csv", "resilience.csv", "km_curve.csv",
            "summary.md", "fig_diversity.png", "fig_diversity.svg", "fig_isolines.png", "fig_isolines.svg",
            "fig_latency.png", "fig_latency.svg", "fig_resilience.png", "fig_resilience.svg",
            "fig_recovery_km.png", "fig_recovery_km.svg",
        ],
    });
    let text = serde_json::to_string_pretty(&manifest)
        .map_err(|e| MetricsError::Shape(format!("manifest: {e}")))?;
    std::fs::create_dir_all(dir)?;
    let tmp = dir.join(".manifest.json.tmp");
    std::fs::write(&tmp, text + "\n")?;
    std::fs::rename(&tmp, dir.join("manifest.json"))?;
    Ok(())
}
