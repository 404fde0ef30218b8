//! A self-contained HTML replay of one run: `host-sim replay`.
//!
//! The run is simulated again with a [`record::ReplayRecorder`] watching every step (the
//! run's result is the sweep's, byte for byte: tested), and [`page`] writes one HTML file
//! with inline CSS and JS and the recording embedded, deflated and in base64.

pub mod page;
pub mod record;

use anyhow::{anyhow, bail, Result};

use crate::experiment::{Experiment, Scenario};
use crate::metrics::{ProtocolName, RunResult};
use crate::sim::simulate_observed;
use crate::trace::TraceRecorder;
use record::{Recording, ReplayRecorder};

/// Which configuration, G and tau the page shows.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayChoice {
    /// `an`, `an-t` or `an-tk`.
    pub protocol: String,
    /// T_m in seconds; `None`: the scenario's first T_m.
    pub t_m_s: Option<u32>,
    /// k for AN_t^k; `None`: the scenario's first k.
    pub k: Option<u16>,
    /// Ground truth G, as a fraction (one of the experiment's G).
    pub g: f64,
    /// Threshold tau, as a fraction with at most two decimals.
    pub tau: f64,
}

impl Default for ReplayChoice {
    /// AN_t with the scenario's first T_m, G = 0.76, tau = 0.70.
    fn default() -> Self {
        ReplayChoice {
            protocol: "an-t".into(),
            t_m_s: None,
            k: None,
            g: 0.76,
            tau: 0.70,
        }
    }
}

/// The choice resolved against a scenario: (configuration index, G-index, tau percent).
pub fn resolve_choice(sc: &Scenario, choice: &ReplayChoice) -> Result<(usize, usize, u8)> {
    let protocol = match choice.protocol.as_str() {
        "an" => ProtocolName::An,
        "an-t" => ProtocolName::AnT,
        "an-tk" => ProtocolName::AnTk,
        other => bail!("--protocol: unknown protocol {other:?} (known: an, an-t, an-tk)"),
    };
    let config = sc
        .shape
        .configs
        .iter()
        .position(|c| {
            c.protocol == protocol
                && choice.t_m_s.is_none_or(|t| c.t_m_s == t)
                && choice.k.is_none_or(|k| c.k == k)
        })
        .ok_or_else(|| {
            let known: Vec<String> = sc
                .shape
                .configs
                .iter()
                .map(|c| format!("{} T_m={} k={}", c.protocol.as_str(), c.t_m_s, c.k))
                .collect();
            anyhow!(
                "scenario {} has no configuration {} with T_m {:?}, k {:?} (it has: {})",
                sc.shape.scenario,
                choice.protocol,
                choice.t_m_s,
                choice.k,
                known.join(", ")
            )
        })?;
    let percent = |name: &str, v: f64| -> Result<u8> {
        let p = (v * 100.0).round();
        if !(0.0..=100.0).contains(&p) || (v * 100.0 - p).abs() > 1e-6 {
            bail!("{name}: {v} is not a fraction in 0..=1 with at most two decimals");
        }
        Ok(p as u8)
    };
    let g = percent("--g", choice.g)?;
    let g_index = sc
        .shape
        .g_percents
        .iter()
        .position(|&x| x == g)
        .ok_or_else(|| {
            anyhow!(
                "--g: {} is not one of the experiment's G ({:?} percent)",
                choice.g,
                sc.shape.g_percents
            )
        })?;
    Ok((config, g_index, percent("--tau", choice.tau)?))
}

/// Simulates run `run` of scenario `scenario` of `exp` with a recorder for `choice`.
pub fn record_run(
    exp: &Experiment,
    scenario: &str,
    run: u32,
    choice: &ReplayChoice,
) -> Result<(RunResult, Recording)> {
    let sc = exp
        .scenarios
        .iter()
        .find(|s| s.shape.scenario == scenario)
        .ok_or_else(|| anyhow!("--scenario: no scenario {scenario:?} in this experiment"))?;
    if run >= exp.file.runs {
        bail!(
            "--run: run {run} is not in the experiment (runs 0..{})",
            exp.file.runs
        );
    }
    let (config, g_index, tau) = resolve_choice(sc, choice)?;
    let f = &exp.file;
    let mut rec = ReplayRecorder::new(
        sc.shape.n as usize,
        f.duration_s,
        f.steps_per_second as u64,
        config,
        g_index,
        tau,
        exp.rule,
    );
    let (result, _) = simulate_observed(exp, sc, run, &mut TraceRecorder::default(), &mut rec)?;
    let (recording, dropped) = rec.finish();
    if dropped > 0 {
        eprintln!(
            "replay: {dropped} receptions dropped from the page (more than 65535 in one step)"
        );
    }
    Ok((result, recording))
}

/// Records run `run` of `scenario` and returns the page's HTML.
pub fn replay_page(
    exp: &Experiment,
    scenario: &str,
    run: u32,
    choice: &ReplayChoice,
) -> Result<(String, Recording)> {
    let (_, recording) = record_run(exp, scenario, run, choice)?;
    let sc = exp
        .scenarios
        .iter()
        .find(|s| s.shape.scenario == scenario)
        .ok_or_else(|| anyhow!("no scenario {scenario:?}"))?;
    Ok((page::html(exp, sc, run, &recording), recording))
}

/// Writes the page of run `run` of `scenario` to `out`; returns its size in bytes.
pub fn write_page(
    exp: &Experiment,
    scenario: &str,
    run: u32,
    choice: &ReplayChoice,
    out: &std::path::Path,
) -> Result<usize> {
    let (html, _) = replay_page(exp, scenario, run, choice)?;
    std::fs::write(out, &html).map_err(|e| anyhow!("{}: {e}", out.display()))?;
    Ok(html.len())
}
