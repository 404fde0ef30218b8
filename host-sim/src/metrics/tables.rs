//! The output tables: one row struct per CSV (built by [`super::analysis`]), written with exact headers.

use std::fmt::Write as _;
use std::path::Path;

use super::resilience::ResilienceRow;
use super::{ConfigId, MetricsError};

/// What the figures and the summary need to know about a scenario beyond its rows.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioMeta {
    pub scenario: String,
    pub n: u16,
    pub min_messages: u8,
    pub runs: u32,
    pub duration_s: u32,
    pub configs: Vec<ConfigId>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct DiversityRow {
    pub scenario: String,
    pub config: ConfigId,
    pub time_s: u32,
    /// M / (N - 1), averaged over robots and runs.
    pub m_frac: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct QuorumMapRow {
    pub scenario: String,
    pub config: ConfigId,
    pub g_pct: u8,
    pub tau_pct: u8,
    /// Median over t = 1..=duration of the run-averaged Q(t).
    pub q: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct IsolineRow {
    pub scenario: String,
    pub config: ConfigId,
    pub tau_pct: u8,
    /// G (fraction) where the map crosses 0.8, None if it does not within the sampled G.
    pub g_detect: Option<f64>,
    /// G (fraction) where the map crosses 0.2.
    pub g_reject: Option<f64>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct LatencyRow {
    pub scenario: String,
    pub config: ConfigId,
    pub tau_pct: u8,
    /// The selected G (smallest with G - tau >= 0.1 and map >= 0.8), None if there is none.
    pub g_pct: Option<u8>,
    /// Median over runs of T_c at that G, in seconds.
    pub t_c: Option<f64>,
}

/// Every table of a reproduction, for any number of scenarios.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tables {
    pub scenarios: Vec<ScenarioMeta>,
    pub diversity: Vec<DiversityRow>,
    pub quorum_map: Vec<QuorumMapRow>,
    pub isolines: Vec<IsolineRow>,
    pub latency: Vec<LatencyRow>,
    pub resilience: Vec<ResilienceRow>,
}

impl Tables {
    /// Appends another scenario's tables.
    pub fn extend(&mut self, other: Tables) {
        self.scenarios.extend(other.scenarios);
        self.diversity.extend(other.diversity);
        self.quorum_map.extend(other.quorum_map);
        self.isolines.extend(other.isolines);
        self.latency.extend(other.latency);
        self.resilience.extend(other.resilience);
    }

    pub fn scenario(&self, name: &str) -> Option<&ScenarioMeta> {
        self.scenarios.iter().find(|s| s.scenario == name)
    }

    /// The resilience rows (one per pair) of one configuration.
    pub fn resilience_of<'a>(
        &'a self,
        scenario: &'a str,
        config: ConfigId,
    ) -> impl Iterator<Item = &'a ResilienceRow> + 'a {
        self.resilience
            .iter()
            .filter(move |r| r.scenario == scenario && r.config == config)
    }

    /// Each configuration's fit-check pair, in scenario and configuration order.
    pub fn km_check_pairs(&self) -> Vec<&ResilienceRow> {
        self.scenarios
            .iter()
            .flat_map(|s| {
                s.configs.iter().filter_map(|&c| {
                    super::resilience::check_pair(self.resilience_of(&s.scenario, c))
                })
            })
            .collect()
    }

    /// The quorum map value at (scenario, config, G, tau), if present.
    pub fn q(&self, scenario: &str, config: ConfigId, g_pct: u8, tau_pct: u8) -> Option<f64> {
        self.quorum_map
            .iter()
            .find(|r| {
                r.scenario == scenario
                    && r.config == config
                    && r.g_pct == g_pct
                    && r.tau_pct == tau_pct
            })
            .map(|r| r.q)
    }
}

pub const DIVERSITY_HEADER: &str = "scenario,protocol,t_m,k,time_s,m_frac";
pub const QUORUM_MAP_HEADER: &str = "scenario,protocol,t_m,k,g,tau,q";
pub const ISOLINES_HEADER: &str = "scenario,protocol,t_m,k,tau,g_detect,g_reject";
pub const LATENCY_HEADER: &str = "scenario,protocol,t_m,k,tau,g,t_c";
pub const RESILIENCE_HEADER: &str = "scenario,protocol,t_m,k,g,tau,episodes,censored,e_r,t_r";
/// Not part of the output contract: for each configuration's fit-check pair ([`super::resilience::check_pair`]),
/// the Kaplan-Meier curve and the fitted Weibull survival at each step.
pub const KM_HEADER: &str =
    "scenario,protocol,t_m,k,g,tau,time_s,at_risk,events,km_survival,weibull_survival";

/// A percent as a fraction with two decimals, exactly (52 -> "0.52").
pub fn pct(p: u8) -> String {
    format!("{}.{:02}", p / 100, p % 100)
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

fn key(scenario: &str, c: &ConfigId) -> String {
    format!("{scenario},{},{},{}", c.protocol.as_str(), c.t_m_s, c.k)
}

/// The five CSVs as strings, by file name (plus km_curve.csv).
pub fn csv_files(t: &Tables) -> Vec<(&'static str, String)> {
    let mut diversity = format!("{DIVERSITY_HEADER}\n");
    for r in &t.diversity {
        let _ = writeln!(
            diversity,
            "{},{},{}",
            key(&r.scenario, &r.config),
            r.time_s,
            r.m_frac
        );
    }
    let mut map = format!("{QUORUM_MAP_HEADER}\n");
    for r in &t.quorum_map {
        let _ = writeln!(
            map,
            "{},{},{},{}",
            key(&r.scenario, &r.config),
            pct(r.g_pct),
            pct(r.tau_pct),
            r.q
        );
    }
    let mut iso = format!("{ISOLINES_HEADER}\n");
    for r in &t.isolines {
        let _ = writeln!(
            iso,
            "{},{},{},{}",
            key(&r.scenario, &r.config),
            pct(r.tau_pct),
            opt(r.g_detect),
            opt(r.g_reject)
        );
    }
    let mut lat = format!("{LATENCY_HEADER}\n");
    for r in &t.latency {
        let g = r.g_pct.map(pct).unwrap_or_default();
        let _ = writeln!(
            lat,
            "{},{},{},{}",
            key(&r.scenario, &r.config),
            pct(r.tau_pct),
            g,
            opt(r.t_c)
        );
    }
    let mut res = format!("{RESILIENCE_HEADER}\n");
    for r in &t.resilience {
        let _ = writeln!(
            res,
            "{},{},{},{},{},{},{}",
            key(&r.scenario, &r.config),
            pct(r.g_pct),
            pct(r.tau_pct),
            r.episodes,
            r.censored,
            r.e_r,
            opt(r.t_r)
        );
    }
    let mut km = format!("{KM_HEADER}\n");
    for r in t.km_check_pairs() {
        let k = format!(
            "{},{},{}",
            key(&r.scenario, &r.config),
            pct(r.g_pct),
            pct(r.tau_pct)
        );
        for s in &r.km {
            let w = r.weibull.map(|w| w.survival(s.time));
            let _ = writeln!(
                km,
                "{k},{},{},{},{},{}",
                s.time,
                s.at_risk,
                s.events,
                s.survival,
                opt(w)
            );
        }
    }
    vec![
        ("diversity.csv", diversity),
        ("quorum_map.csv", map),
        ("isolines.csv", iso),
        ("latency.csv", lat),
        ("resilience.csv", res),
        ("km_curve.csv", km),
    ]
}

/// Writes the CSVs into `dir` (created if missing); each file goes to a temporary name first, then is renamed.
pub fn write_csv(dir: &Path, t: &Tables) -> Result<(), MetricsError> {
    std::fs::create_dir_all(dir)?;
    for (name, text) in csv_files(t) {
        let tmp = dir.join(format!(".{name}.tmp"));
        std::fs::write(&tmp, text)?;
        std::fs::rename(&tmp, dir.join(name))?;
    }
    Ok(())
}
