//! The analysis: every output table of a scenario from its merged runs (CSV formatting is in [`super::tables`]).

use rayon::prelude::*;

use super::accumulate::Aggregate;
use super::stats::median_of;
use super::tables::{DiversityRow, IsolineRow, LatencyRow, QuorumMapRow, ScenarioMeta, Tables};
use super::{isolines, latency, resilience, DETECT_LEVEL, REJECT_LEVEL};

impl Aggregate {
    /// All tables of this scenario. Empty (no rows) before any run was added. Resilience has one row per
    /// (configuration, pair), configurations in shape order, pairs in [`resilience::pairs`] order.
    pub fn tables(&self) -> Tables {
        let s = &self.shape;
        let runs = self.runs();
        let mut t = Tables {
            scenarios: vec![ScenarioMeta {
                scenario: s.scenario.clone(),
                n: s.n,
                min_messages: s.min_messages,
                runs: runs as u32,
                duration_s: s.duration_s,
                configs: s.configs.clone(),
            }],
            ..Tables::default()
        };
        if runs == 0 {
            return t;
        }
        let n = f64::from(s.n);
        let r_n = runs as f64 * n;
        let duration = s.duration_s as usize;
        let (n_g, n_tau) = (s.g_percents.len(), s.tau_percents.len());
        let pairs = resilience::pairs(s);
        for (ci, &config) in s.configs.iter().enumerate() {
            for second in 0..duration {
                t.diversity.push(DiversityRow {
                    scenario: s.scenario.clone(),
                    config,
                    time_s: second as u32 + 1,
                    m_frac: self.diversity_sum[ci * duration + second] as f64 / (r_n * (n - 1.0)),
                });
            }
            // map[g][tau]
            let mut map = vec![vec![0.0; n_tau]; n_g];
            for (gi, &g_pct) in s.g_percents.iter().enumerate() {
                for (ti, &tau_pct) in s.tau_percents.iter().enumerate() {
                    let cell = (ci * n_g + gi) * n_tau + ti;
                    let series = cell * duration..(cell + 1) * duration;
                    let q = self.quorum_sum.median(series).unwrap_or(0.0) / r_n;
                    map[gi][ti] = q;
                    t.quorum_map.push(QuorumMapRow {
                        scenario: s.scenario.clone(),
                        config,
                        g_pct,
                        tau_pct,
                        q,
                    });
                }
            }
            for (ti, &tau_pct) in s.tau_percents.iter().enumerate() {
                let column: Vec<f64> = map.iter().map(|row| row[ti]).collect();
                t.isolines.push(IsolineRow {
                    scenario: s.scenario.clone(),
                    config,
                    tau_pct,
                    g_detect: isolines::crossing(&s.g_percents, &column, DETECT_LEVEL),
                    g_reject: isolines::crossing(&s.g_percents, &column, REJECT_LEVEL),
                });
                let selected = latency::select_g(&s.g_percents, tau_pct, &column);
                let t_c = selected.and_then(|gi| {
                    let cell = (ci * n_g + gi) * n_tau + ti;
                    let per_run: Vec<u32> =
                        self.latency_by_run.iter().map(|run| run[cell]).collect();
                    median_of(&per_run)
                });
                t.latency.push(LatencyRow {
                    scenario: s.scenario.clone(),
                    config,
                    tau_pct,
                    g_pct: selected.map(|gi| s.g_percents[gi]),
                    t_c,
                });
            }
            let stride = duration + 1;
            let first_row = t.resilience.len();
            // The pairs' Weibull fits (most of the merge's time) are independent: fitted in
            // parallel, collected in pair order, the same bits on any number of threads.
            let fitted: Vec<_> = pairs
                .par_iter()
                .enumerate()
                .map(|(pi, &pair)| {
                    let at = (ci * pairs.len() + pi) * stride;
                    let (closed, censored) = self.episodes.bins(at..at + stride);
                    resilience::row(&s.scenario, config, pair, &closed, &censored, r_n)
                })
                .collect();
            t.resilience.extend(fitted);
            // Only the check pair's Kaplan-Meier curve is drawn and written; the others would hold up to
            // duration steps for each of the grid's thousands of rows.
            let rows = &mut t.resilience[first_row..];
            let check = resilience::check_pair(rows.iter()).map(|r| (r.g_pct, r.tau_pct));
            for r in rows.iter_mut() {
                if check != Some((r.g_pct, r.tau_pct)) {
                    r.km = Vec::new();
                }
            }
        }
        t
    }
}
