//! summary.md: the paper's seven findings, each judged on the tables with the numbers that decide it.
//!
//! Every finding becomes a set of pairwise comparisons, made per scenario and per T_m row as in the figures.
//! A finding **holds** when every comparison it needs holds, **does not hold** otherwise (with the count), and
//! is **not decided** when the tables lack what it needs (e.g. a single scenario for a cross-scenario claim).
//! Tolerances are written next to each rule.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use super::resilience::{self, ResilienceRow};
use super::stats::{mean, median, paired_differences, spearman};
use super::tables::ScenarioMeta;
use super::{paper, ConfigId, MetricsError, ProtocolName, Tables, DETECT_LEVEL};

/// "No significant loss of accuracy": AN_t^k's isoline bias and band width within this many G units of AN_t's
/// (half the G sampling step of 0.04).
pub const ACCURACY_TOLERANCE_G: f64 = 0.02;
/// "Similar latency": within this fraction of AN_t's mean latency.
pub const LATENCY_SIMILAR_FRACTION: f64 = 0.25;
/// "Well above the diagonal": AN's mean detection isoline at least this far above G = tau.
pub const AN_BIAS_MIN_G: f64 = 0.05;
/// Finding 3's false positives are looked for above this G and this tau, in percent (G > 0.9, tau > 0.9).
pub const FALSE_POSITIVE_ABOVE_PCT: u8 = 90;

/// Writes `summary.md` into `dir`.
pub fn write(dir: &Path, tables: &Tables) -> Result<(), MetricsError> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join("summary.md"), render(tables))?;
    Ok(())
}

/// Outcome of one finding.
struct Verdict {
    passed: usize,
    total: usize,
    undecided: Option<String>,
    /// A part of the finding these tables cannot judge (the verdict covers the rest).
    not_judged: Option<String>,
}

impl Verdict {
    fn new() -> Self {
        Verdict {
            passed: 0,
            total: 0,
            undecided: None,
            not_judged: None,
        }
    }
    fn check(&mut self, ok: bool) -> &'static str {
        self.total += 1;
        if ok {
            self.passed += 1;
            "yes"
        } else {
            "NO"
        }
    }
    fn text(&self) -> String {
        let main = self.main_text();
        match &self.not_judged {
            Some(part) if self.undecided.is_none() && self.total > 0 => {
                format!("{main}; not judged: {part}")
            }
            _ => main,
        }
    }
    fn main_text(&self) -> String {
        if let Some(why) = &self.undecided {
            format!("**not decided**: {why}")
        } else if self.total == 0 {
            "**not decided**: no comparison could be made (values missing)".into()
        } else if self.passed == self.total {
            format!("**holds** ({} of {} comparisons)", self.passed, self.total)
        } else {
            format!(
                "**does not hold** ({} of {} comparisons hold)",
                self.passed, self.total
            )
        }
    }
}

/// (scenario, configuration): the key of every per-configuration number.
type Key<'t> = (&'t str, ConfigId);
/// Per tau percent: G at Q = 0.8 and at Q = 0.2.
type IsolinePoints = Vec<(u8, Option<f64>, Option<f64>)>;

/// The per-(scenario, configuration) numbers the findings compare.
struct Index<'t> {
    tables: &'t Tables,
    /// Mean M / (N - 1) over the second half of the run (the steady part of the curve).
    diversity: HashMap<Key<'t>, f64>,
    /// tau percent -> (g_detect, g_reject)
    isolines: HashMap<Key<'t>, IsolinePoints>,
    /// tau percent -> t_c
    latency: HashMap<Key<'t>, Vec<(u8, Option<f64>)>>,
    /// One row per resilience pair.
    resilience: HashMap<Key<'t>, Vec<&'t ResilienceRow>>,
    /// (g, tau) -> q
    map: HashMap<Key<'t>, HashMap<(u8, u8), f64>>,
}

fn f(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "-".into())
}

impl<'t> Index<'t> {
    fn new(tables: &'t Tables) -> Self {
        let half: HashMap<&str, u32> = tables
            .scenarios
            .iter()
            .map(|s| (s.scenario.as_str(), s.duration_s / 2))
            .collect();
        let mut sums: HashMap<(&str, ConfigId), (f64, usize)> = HashMap::new();
        for r in &tables.diversity {
            if r.time_s > half.get(r.scenario.as_str()).copied().unwrap_or(0) {
                let e = sums
                    .entry((r.scenario.as_str(), r.config))
                    .or_insert((0.0, 0));
                e.0 += r.m_frac;
                e.1 += 1;
            }
        }
        let mut isolines: HashMap<_, Vec<_>> = HashMap::new();
        for r in &tables.isolines {
            isolines
                .entry((r.scenario.as_str(), r.config))
                .or_default()
                .push((r.tau_pct, r.g_detect, r.g_reject));
        }
        let mut latency: HashMap<_, Vec<_>> = HashMap::new();
        for r in &tables.latency {
            latency
                .entry((r.scenario.as_str(), r.config))
                .or_default()
                .push((r.tau_pct, r.t_c));
        }
        let mut resilience: HashMap<_, Vec<_>> = HashMap::new();
        for r in &tables.resilience {
            resilience
                .entry((r.scenario.as_str(), r.config))
                .or_default()
                .push(r);
        }
        let mut map: HashMap<_, HashMap<_, _>> = HashMap::new();
        for r in &tables.quorum_map {
            map.entry((r.scenario.as_str(), r.config))
                .or_default()
                .insert((r.g_pct, r.tau_pct), r.q);
        }
        Index {
            tables,
            diversity: sums
                .into_iter()
                .map(|(k, (s, n))| (k, s / n as f64))
                .collect(),
            isolines,
            latency,
            resilience,
            map,
        }
    }

    /// Scenarios in the figures' column order.
    fn scenarios(&self) -> Vec<&'t ScenarioMeta> {
        let mut v: Vec<&ScenarioMeta> = self.tables.scenarios.iter().collect();
        v.sort_by_key(|s| paper::figure_rank(&s.scenario));
        v
    }

    /// (T_m, AN_t, [k ascending]) rows of a scenario.
    fn rows(meta: &ScenarioMeta) -> Vec<(u32, Option<ConfigId>, Vec<ConfigId>)> {
        let mut t_ms: Vec<u32> = meta
            .configs
            .iter()
            .map(|c| c.t_m_s)
            .filter(|&t| t > 0)
            .collect();
        t_ms.sort_unstable();
        t_ms.dedup();
        t_ms.into_iter()
            .map(|t| {
                let ant = meta
                    .configs
                    .iter()
                    .copied()
                    .find(|c| c.protocol == ProtocolName::AnT && c.t_m_s == t);
                let mut ks: Vec<ConfigId> = meta
                    .configs
                    .iter()
                    .copied()
                    .filter(|c| c.protocol == ProtocolName::AnTk && c.t_m_s == t)
                    .collect();
                ks.sort_by_key(|c| c.k);
                (t, ant, ks)
            })
            .collect()
    }

    fn an(meta: &ScenarioMeta) -> Option<ConfigId> {
        meta.configs
            .iter()
            .copied()
            .find(|c| c.protocol == ProtocolName::An)
    }

    fn div(&self, s: &str, c: Option<ConfigId>) -> Option<f64> {
        self.diversity.get(&(s, c?)).copied()
    }

    /// Mean of g_detect - tau over taus with a detection isoline.
    fn bias(&self, s: &str, c: Option<ConfigId>) -> Option<f64> {
        mean(
            self.isolines
                .get(&(s, c?))?
                .iter()
                .filter_map(|&(tau, d, _)| Some(d? - f64::from(tau) / 100.0)),
        )
    }

    /// Mean width g_detect - g_reject of the undecided band over taus with both isolines.
    fn band(&self, s: &str, c: Option<ConfigId>) -> Option<f64> {
        mean(
            self.isolines
                .get(&(s, c?))?
                .iter()
                .filter_map(|&(_, d, r)| Some(d? - r?)),
        )
    }

    /// Mean latencies of two configurations over the taus where both have one.
    fn paired_latency(
        &self,
        s: &str,
        a: Option<ConfigId>,
        b: Option<ConfigId>,
    ) -> Option<(f64, f64)> {
        let la = self.latency.get(&(s, a?))?;
        let lb: HashMap<u8, Option<f64>> = self.latency.get(&(s, b?))?.iter().copied().collect();
        let pairs: Vec<(f64, f64)> = la
            .iter()
            .filter_map(|&(tau, x)| Some((x?, (*lb.get(&tau)?)?)))
            .collect();
        Some((
            mean(pairs.iter().map(|p| p.0))?,
            mean(pairs.iter().map(|p| p.1))?,
        ))
    }

    fn mean_latency(&self, s: &str, c: ConfigId) -> Option<f64> {
        mean(self.latency.get(&(s, c))?.iter().filter_map(|&(_, t)| t))
    }

    /// Spearman rank correlation of T_c with tau over taus that have a latency.
    fn latency_tau_correlation(&self, s: &str, c: ConfigId) -> Option<f64> {
        let pts: Vec<(f64, f64)> = self
            .latency
            .get(&(s, c))?
            .iter()
            .filter_map(|&(tau, t)| Some((f64::from(tau), t?)))
            .collect();
        spearman(&pts)
    }

    /// The resilience rows (one per pair) of a configuration.
    fn res<'a>(&'a self, s: &'a str, c: Option<ConfigId>) -> Option<&'a [&'t ResilienceRow]> {
        self.resilience.get(&(s, c?)).map(|v| v.as_slice())
    }
}

/// Per-pair E_r of a configuration's rows, keyed by (G, tau).
fn e_r_by_pair(rows: &[&ResilienceRow]) -> Vec<((u8, u8), f64)> {
    rows.iter().map(|r| ((r.g_pct, r.tau_pct), r.e_r)).collect()
}

/// Per-pair T_r of the fitted pairs, keyed by (G, tau).
fn t_r_by_pair(rows: &[&ResilienceRow]) -> Vec<((u8, u8), f64)> {
    rows.iter()
        .filter_map(|r| Some(((r.g_pct, r.tau_pct), r.t_r?)))
        .collect()
}

/// Median of `b - a` over the pairs both have, and how many pairs that was.
fn median_paired(a: &[((u8, u8), f64)], b: &[((u8, u8), f64)]) -> Option<(f64, usize)> {
    let d = paired_differences(a, b);
    Some((median(&d)?, d.len()))
}

/// The summary text.
pub fn render(tables: &Tables) -> String {
    let ix = Index::new(tables);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# The paper's seven findings, judged on this reproduction\n"
    );
    let runs: Vec<String> = ix
        .scenarios()
        .iter()
        .map(|s| {
            format!(
                "{} ({} runs, N = {}, {} s)",
                s.scenario, s.runs, s.n, s.duration_s
            )
        })
        .collect();
    let _ = writeln!(out, "Scenarios: {}.\n", runs.join(", "));
    let _ = writeln!(
        out,
        "Each finding is split into comparisons per scenario and T_m (the figures' panels). It holds when all of \
         them hold. Diversity D is the mean of M / (N - 1) over the second half of the run; the isoline bias is the \
         mean over tau of (G at Q = 0.8) - tau; the band is the mean of (G at Q = 0.8) - (G at Q = 0.2) over taus \
         with both isolines; latencies of two configurations are compared as means over the taus where both have one.\n"
    );
    finding1(&ix, &mut out);
    finding2(&ix, &mut out);
    finding3(&ix, &mut out);
    finding4(&ix, &mut out);
    finding5(&ix, &mut out);
    finding6(&ix, &mut out);
    finding7(&ix, &mut out);
    out
}

fn section(out: &mut String, title: &str, rule: &str, v: &Verdict, body: &str) {
    let _ = writeln!(out, "## {title}\n\n{}\n\nRule: {rule}\n\n{body}", v.text());
}

fn finding1(ix: &Index, out: &mut String) {
    let mut v = Verdict::new();
    let mut body = String::from("| scenario | T_m [s] | D(AN) | D(AN_t) | D(k1) | D(k2) | D(k3) | AN < AN_t | AN_t grows | k2, k3 < AN_t |\n|---|---|---|---|---|---|---|---|---|---|\n");
    for m in ix.scenarios() {
        let s = m.scenario.as_str();
        let an = ix.div(s, Index::an(m));
        let mut prev: Option<f64> = None;
        for (t, ant, ks) in Index::rows(m) {
            let d_ant = ix.div(s, ant);
            let dk: Vec<Option<f64>> = ks.iter().map(|&k| ix.div(s, Some(k))).collect();
            let c1 = match (an, d_ant) {
                (Some(a), Some(b)) => v.check(a < b),
                _ => "-",
            };
            let c2 = match (prev, d_ant) {
                (Some(p), Some(b)) => v.check(b > p),
                _ => "-",
            };
            let c3 = match (
                d_ant,
                dk.get(1).copied().flatten(),
                dk.get(2).copied().flatten(),
            ) {
                (Some(b), Some(k2), Some(k3)) => v.check(k2 < b && k3 < b),
                _ => "-",
            };
            prev = d_ant.or(prev);
            let cell = |i: usize| f(dk.get(i).copied().flatten(), 3);
            let _ = writeln!(
                body,
                "| {s} | {t} | {} | {} | {} | {} | {} | {c1} | {c2} | {c3} |",
                f(an, 3),
                f(d_ant, 3),
                cell(0),
                cell(1),
                cell(2)
            );
        }
    }
    section(
        out,
        "1. AN has the lowest message diversity, independent of T_m; AN_t has more, growing with T_m; AN_t^k (k2, k3) less than AN_t",
        "per scenario and T_m: D(AN) < D(AN_t); D(AN_t) larger than at the previous T_m; D(k2) and D(k3) < D(AN_t). \
         AN has one configuration, so its T_m independence holds by construction.",
        &v,
        &body,
    );
}

fn finding2(ix: &Index, out: &mut String) {
    let mut v = Verdict::new();
    let mean_d = |m: &ScenarioMeta| {
        mean(
            m.configs
                .iter()
                .filter_map(|&c| ix.div(&m.scenario, Some(c))),
        )
    };
    let hd25 = ix.tables.scenario("hd25").and_then(mean_d);
    let others: Vec<(&str, Option<f64>)> = ["ld25", "hd100"]
        .iter()
        .filter_map(|n| ix.tables.scenario(n))
        .map(|m| (m.scenario.as_str(), mean_d(m)))
        .collect();
    let mut body = format!(
        "| scenario | D averaged over configurations |\n|---|---|\n| hd25 | {} |\n",
        f(hd25, 3)
    );
    for (name, d) in &others {
        let _ = writeln!(body, "| {name} | {} |", f(*d, 3));
    }
    if hd25.is_none() || others.is_empty() {
        v.undecided =
            Some("needs hd25 and at least one of ld25, hd100 in the same reproduction".into());
    } else {
        for (_, d) in &others {
            if let (Some(h), Some(o)) = (hd25, d) {
                v.check(h > *o);
            }
        }
    }
    section(
        out,
        "2. M is highest in HD25; LD25 and HD100 are low",
        "D(hd25) > D(ld25) and D(hd25) > D(hd100), D averaged over all configurations.",
        &v,
        &body,
    );
}

/// Where AN's detection isoline lies at one tau above 0.9, relative to the diagonal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IsolinePoint {
    pub tau_pct: u8,
    /// G (fraction) where the map crosses 0.8.
    pub g_detect: f64,
    /// The sampled G on either side of the crossing, in percent: map(below) < 0.8 <= map(above).
    pub g_below_pct: u8,
    pub g_above_pct: u8,
}

impl IsolinePoint {
    /// Below the diagonal: detection at a G smaller than tau.
    pub fn below_diagonal(&self) -> bool {
        self.g_detect < f64::from(self.tau_pct) / 100.0 - 1e-12
    }
    /// Below the diagonal only because of the linear interpolation: no sampled G < tau reaches 0.8 (the first
    /// sampled G that does is >= tau).
    pub fn interpolated_only(&self) -> bool {
        self.below_diagonal() && self.g_above_pct >= self.tau_pct
    }
}

/// AN's detection isoline for tau > 0.9, with the sampled G that bracket each crossing (`g_percents` ascending).
pub fn isoline_points_above_90(
    g_percents: &[u8],
    isoline: &[(u8, Option<f64>, Option<f64>)],
) -> Vec<IsolinePoint> {
    isoline
        .iter()
        .filter(|&&(tau, _, _)| tau > FALSE_POSITIVE_ABOVE_PCT)
        .filter_map(|&(tau_pct, detect, _)| {
            let g_detect = detect?;
            let above = g_percents
                .iter()
                .position(|&g| f64::from(g) / 100.0 >= g_detect - 1e-12)?;
            Some(IsolinePoint {
                tau_pct,
                g_detect,
                g_below_pct: g_percents[above.checked_sub(1)?],
                g_above_pct: g_percents[above],
            })
        })
        .collect()
}

fn finding3(ix: &Index, out: &mut String) {
    let mut v = Verdict::new();
    let mut notes = String::new();
    let mut body = String::from(
        "| scenario | AN isoline bias | taus > 0.9 with the Q = 0.8 isoline below G = tau | of which only interpolated | \
         map cells G > 0.9, G < tau, Q >= 0.8 | example cell (G, tau, Q) | biased | isoline below the diagonal |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for m in ix.scenarios() {
        let s = m.scenario.as_str();
        let Some(an) = Index::an(m) else { continue };
        let bias = ix.bias(s, Some(an));
        let map = ix.map.get(&(s, an));
        let mut g_percents: Vec<u8> = map
            .map(|mp| mp.keys().map(|&(g, _)| g).collect())
            .unwrap_or_default();
        g_percents.sort_unstable();
        g_percents.dedup();
        let points = ix
            .isolines
            .get(&(s, an))
            .map(|iso| isoline_points_above_90(&g_percents, iso))
            .unwrap_or_default();
        let below: Vec<&IsolinePoint> = points.iter().filter(|p| p.below_diagonal()).collect();
        let interpolated: Vec<&IsolinePoint> = below
            .iter()
            .copied()
            .filter(|p| p.interpolated_only())
            .collect();
        let mut cells: Vec<(u8, u8, f64)> = map
            .map(|mp| {
                mp.iter()
                    .filter(|(&(g, tau), &q)| {
                        g > FALSE_POSITIVE_ABOVE_PCT && g < tau && q >= DETECT_LEVEL - 1e-9
                    })
                    .map(|(&(g, tau), &q)| (g, tau, q))
                    .collect()
            })
            .unwrap_or_default();
        cells.sort_by_key(|&(g, tau, _)| (g, tau));
        let c1 = match bias {
            Some(b) => v.check(b >= AN_BIAS_MIN_G),
            None => "-",
        };
        let c2 = if points.is_empty() {
            "-"
        } else {
            v.check(!below.is_empty())
        };
        let taus = |ps: &[&IsolinePoint]| {
            if ps.is_empty() {
                "none".to_string()
            } else {
                ps.iter()
                    .map(|p| format!("{:.2}", f64::from(p.tau_pct) / 100.0))
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        };
        let ex = cells
            .first()
            .map(|&(g, t, q)| {
                format!(
                    "({:.2}, {:.2}, {q:.2})",
                    f64::from(g) / 100.0,
                    f64::from(t) / 100.0
                )
            })
            .unwrap_or_else(|| "-".into());
        let _ = writeln!(
            body,
            "| {s} | {} | {} of {} ({}) | {} | {} | {ex} | {c1} | {c2} |",
            f(bias, 3),
            below.len(),
            points.len(),
            taus(&below),
            interpolated.len(),
            cells.len()
        );
        if !below.is_empty() && interpolated.len() == below.len() {
            let gaps: Vec<String> = {
                let mut g: Vec<String> = interpolated
                    .iter()
                    .map(|p| {
                        format!(
                            "{:.2} -> {:.2}",
                            f64::from(p.g_below_pct) / 100.0,
                            f64::from(p.g_above_pct) / 100.0
                        )
                    })
                    .collect();
                g.dedup();
                g
            };
            let _ = writeln!(
                notes,
                "- {s}: the isoline's dip below the diagonal comes only from interpolating across the {} gap in G \
                 (no sampled G < tau reaches Q = 0.8 there){}.",
                gaps.join(", "),
                if cells.is_empty() {
                    "; no map cell shows a false positive"
                } else {
                    ""
                }
            );
        }
    }
    if !notes.is_empty() {
        let _ = write!(body, "\n{notes}");
    }
    section(
        out,
        "3. AN is biased: its Q = 0.8 isoline lies well above the diagonal; for G > 0.9 it shows false positives",
        &format!(
            "per scenario: AN's isoline bias >= {AN_BIAS_MIN_G}; and, as the paper's figure shows it, AN's Q = 0.8 \
             isoline drops below the diagonal (G at Q = 0.8 < tau) for at least one tau > 0.9. Reported beside it, not \
             judged: the quorum-map cells with G > 0.9, G < tau and Q >= 0.8, i.e. false positives at a sampled G. \
             A dip is \"only interpolated\" when the first sampled G reaching Q = 0.8 is not below tau."
        ),
        &v,
        &body,
    );
}

fn finding4(ix: &Index, out: &mut String) {
    let mut v = Verdict::new();
    let mut body = String::from("| scenario | T_m [s] | band AN | band AN_t | band k1 / k2 / k3 | bias AN_t | bias k1 / k2 / k3 | AN_t narrower | AN_t^k as accurate |\n|---|---|---|---|---|---|---|---|---|\n");
    for m in ix.scenarios() {
        let s = m.scenario.as_str();
        let band_an = ix.band(s, Index::an(m));
        for (t, ant, ks) in Index::rows(m) {
            let (b_ant, bias_ant) = (ix.band(s, ant), ix.bias(s, ant));
            let c1 = match (band_an, b_ant) {
                (Some(a), Some(b)) => v.check(b < a),
                _ => "-",
            };
            let mut c2 = Vec::new();
            let (mut bands, mut biases) = (Vec::new(), Vec::new());
            for &k in &ks {
                let (bk, biask) = (ix.band(s, Some(k)), ix.bias(s, Some(k)));
                bands.push(f(bk, 3));
                biases.push(f(biask, 3));
                if let (Some(bk), Some(b), Some(biask), Some(bias)) = (bk, b_ant, biask, bias_ant) {
                    c2.push(v.check(
                        bk <= b + ACCURACY_TOLERANCE_G
                            && (biask - bias).abs() <= ACCURACY_TOLERANCE_G,
                    ));
                }
            }
            let _ = writeln!(
                body,
                "| {s} | {t} | {} | {} | {} | {} | {} | {c1} | {} |",
                f(band_an, 3),
                f(b_ant, 3),
                bands.join(" / "),
                f(bias_ant, 3),
                biases.join(" / "),
                if c2.is_empty() {
                    "-".to_string()
                } else {
                    c2.join(" / ")
                }
            );
        }
    }
    section(
        out,
        "4. AN_t narrows the undecided band between the isolines; AN_t^k loses no significant accuracy relative to AN_t",
        &format!(
            "per scenario and T_m: band(AN_t) < band(AN); for each k: band(AN_t^k) <= band(AN_t) + {ACCURACY_TOLERANCE_G} and \
             |bias(AN_t^k) - bias(AN_t)| <= {ACCURACY_TOLERANCE_G} (half the G step)."
        ),
        &v,
        &body,
    );
}

fn finding5(ix: &Index, out: &mut String) {
    let mut v = Verdict::new();
    let mut body = String::from("| scenario | T_m [s] | T_c AN vs AN_t [s] | AN faster | T_c AN_t [s] | slower than at previous T_m | T_c k1 / k2 / k3 vs AN_t [s] | similar |\n|---|---|---|---|---|---|---|---|\n");
    for m in ix.scenarios() {
        let s = m.scenario.as_str();
        let an = Index::an(m);
        let mut prev: Option<ConfigId> = None;
        for (t, ant, ks) in Index::rows(m) {
            let pair = ix.paired_latency(s, an, ant);
            let c1 = pair.map(|(a, b)| v.check(a < b)).unwrap_or("-");
            let grow = prev.and_then(|p| ix.paired_latency(s, Some(p), ant));
            let c2 = grow.map(|(a, b)| v.check(b >= a)).unwrap_or("-");
            let mut sims = Vec::new();
            let mut checks = Vec::new();
            for &k in &ks {
                match ix.paired_latency(s, Some(k), ant) {
                    Some((lk, la)) => {
                        sims.push(format!("{lk:.0} vs {la:.0}"));
                        checks.push(v.check((lk - la).abs() <= LATENCY_SIMILAR_FRACTION * la));
                    }
                    None => sims.push("-".into()),
                }
            }
            let _ = writeln!(
                body,
                "| {s} | {t} | {} | {c1} | {} | {c2} | {} | {} |",
                pair.map(|(a, b)| format!("{a:.0} vs {b:.0}"))
                    .unwrap_or_else(|| "-".into()),
                f(ant.and_then(|c| ix.mean_latency(s, c)), 0),
                sims.join(" / "),
                if checks.is_empty() {
                    "-".to_string()
                } else {
                    checks.join(" / ")
                }
            );
            prev = ant.or(prev);
        }
    }
    section(
        out,
        "5. AN has the shortest latency; AN_t is slower, faster with shorter T_m; AN_t^k similar to AN_t",
        &format!(
            "per scenario and T_m, means over the taus both configurations have: T_c(AN) < T_c(AN_t); T_c(AN_t) at this \
             T_m >= at the previous T_m; |T_c(AN_t^k) - T_c(AN_t)| <= {LATENCY_SIMILAR_FRACTION} T_c(AN_t)."
        ),
        &v,
        &body,
    );
}

fn finding6(ix: &Index, out: &mut String) {
    let mut v = Verdict::new();
    let mut body = String::from("| scenario | configurations with rho(tau, T_c) < 0 | median rho | mean T_c over configurations [s] |\n|---|---|---|---|\n");
    let mut means: HashMap<&str, f64> = HashMap::new();
    for m in ix.scenarios() {
        let s = m.scenario.as_str();
        let mut rhos: Vec<f64> = Vec::new();
        for &c in &m.configs {
            if let Some(r) = ix.latency_tau_correlation(s, c) {
                v.check(r < 0.0);
                rhos.push(r);
            }
        }
        let neg = rhos.iter().filter(|&&r| r < 0.0).count();
        let mean_t = mean(m.configs.iter().filter_map(|&c| ix.mean_latency(s, c)));
        if let Some(mt) = mean_t {
            means.insert(s, mt);
        }
        let _ = writeln!(
            body,
            "| {s} | {neg} of {} | {} | {} |",
            rhos.len(),
            f(median(&rhos), 2),
            f(mean_t, 0)
        );
    }
    // The paper's latency order: HD25 fastest, then HD100, then LD25.
    let order = ["hd25", "hd100", "ld25"];
    if order.iter().all(|n| means.contains_key(n)) {
        v.check(means["hd25"] < means["hd100"] && means["hd100"] < means["ld25"]);
        let _ = writeln!(
            body,
            "\nScenario order by mean T_c: hd25 {:.0} s, hd100 {:.0} s, ld25 {:.0} s.",
            means["hd25"], means["hd100"], means["ld25"]
        );
    } else {
        v.not_judged =
            Some("the scenario order (HD25 fastest, then HD100) needs all three scenarios".into());
    }
    section(
        out,
        "6. Latency falls as tau and G grow; HD25 fastest, then HD100",
        "for every configuration the Spearman correlation between tau and T_c (at the G chosen per tau, which grows with \
         tau) is negative; with all three scenarios, mean T_c(hd25) < T_c(hd100) < T_c(ld25).",
        &v,
        &body,
    );
}

fn finding7(ix: &Index, out: &mut String) {
    let mut v = Verdict::new();
    let mut body = String::from(
        "| scenario | T_m [s] | E_r AN_t | E_r k1 / k2 / k3 | T_r AN_t [s] | T_r k1 [s] | E_r k1 - AN_t (pairs) | \
         T_r k1 - AN_t [s] (pairs) | E_r k3 - k1 (pairs) | k1 lowers E_r | k1 raises T_r | k3 loses it |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let diff = |d: Option<(f64, usize)>, digits: usize| match d {
        Some((x, n)) => format!("{x:+.digits$} ({n})"),
        None => "-".into(),
    };
    for m in ix.scenarios() {
        let s = m.scenario.as_str();
        for (t, ant, ks) in Index::rows(m) {
            let r_ant = ix.res(s, ant);
            let rk: Vec<Option<&[&ResilienceRow]>> =
                ks.iter().map(|&k| ix.res(s, Some(k))).collect();
            let k1 = rk.first().copied().flatten();
            let k3 = if ks.len() >= 3 {
                rk.last().copied().flatten()
            } else {
                None
            };
            let cloud = |rows: Option<&[&ResilienceRow]>| {
                rows.map(|r| resilience::cloud(r.iter().copied()))
            };
            let (c_ant, c_k1) = (cloud(r_ant), cloud(k1));
            let d_e = r_ant
                .zip(k1)
                .and_then(|(a, b)| median_paired(&e_r_by_pair(a), &e_r_by_pair(b)));
            let d_t = r_ant
                .zip(k1)
                .and_then(|(a, b)| median_paired(&t_r_by_pair(a), &t_r_by_pair(b)));
            let d_k3 = k1
                .zip(k3)
                .and_then(|(a, b)| median_paired(&e_r_by_pair(a), &e_r_by_pair(b)));
            let c1 = d_e.map(|(x, _)| v.check(x < 0.0)).unwrap_or("-");
            let c2 = d_t.map(|(x, _)| v.check(x > 0.0)).unwrap_or("-");
            let c3 = d_k3.map(|(x, _)| v.check(x > 0.0)).unwrap_or("-");
            let e_rs: Vec<String> = rk
                .iter()
                .map(|r| f(cloud(*r).and_then(|c| c.e_r_all), 3))
                .collect();
            let _ = writeln!(
                body,
                "| {s} | {t} | {} | {} | {} | {} | {} | {} | {} | {c1} | {c2} | {c3} |",
                f(c_ant.and_then(|c| c.e_r_all), 3),
                e_rs.join(" / "),
                f(c_ant.and_then(|c| c.t_r_fitted), 1),
                f(c_k1.and_then(|c| c.t_r_fitted), 1),
                diff(d_e, 3),
                diff(d_t, 1),
                diff(d_k3, 3),
            );
        }
    }
    let _ = writeln!(
        body,
        "\nWeibull fits per configuration (T_r = lambda Gamma(1 + 1/rho), fitted per pair with at least {} episodes) \
         and their check against the Kaplan-Meier curve of the same episodes: sup |S_KM - S_Weibull| is the largest \
         gap at the KM steps. The check pair (most episodes) is the one fig_recovery_km draws and km_curve.csv lists.\n\n\
         | scenario | protocol | T_m [s] | k | pairs fitted | median rho | median lambda [s] | median T_r [s] | \
         median / max sup gap | check pair (G, tau): episodes, censored, sup gap |\n|---|---|---|---|---|---|---|---|---|---|",
        resilience::MIN_EPISODES_FOR_FIT
    );
    for m in ix.scenarios() {
        for &c in &m.configs {
            let rows: Vec<&ResilienceRow> = ix.res(&m.scenario, Some(c)).unwrap_or(&[]).to_vec();
            let fits: Vec<_> = rows
                .iter()
                .filter_map(|r| Some((r.weibull?, r.km_sup_distance?)))
                .collect();
            let rho: Vec<f64> = fits.iter().map(|(w, _)| w.shape).collect();
            let lambda: Vec<f64> = fits.iter().map(|(w, _)| w.scale).collect();
            let gaps: Vec<f64> = fits.iter().map(|(_, g)| *g).collect();
            let cl = resilience::cloud(rows.iter().copied());
            let check = resilience::check_pair(rows.iter().copied())
                .map(|r| {
                    format!(
                        "({:.2}, {:.2}): {}, {}, {}",
                        f64::from(r.g_pct) / 100.0,
                        f64::from(r.tau_pct) / 100.0,
                        r.episodes,
                        r.censored,
                        f(r.km_sup_distance, 3)
                    )
                })
                .unwrap_or_else(|| "-".into());
            let _ = writeln!(
                body,
                "| {} | {} | {} | {} | {} of {} | {} | {} | {} | {} / {} | {check} |",
                m.scenario,
                c.protocol.as_str(),
                c.t_m_s,
                c.k,
                cl.fitted,
                cl.pairs,
                f(median(&rho), 3),
                f(median(&lambda), 1),
                f(cl.t_r_fitted, 1),
                f(median(&gaps), 3),
                f(gaps.iter().copied().reduce(f64::max), 3),
            );
        }
    }
    section(
        out,
        "7. AN_t^k with k = 1 lowers E_r relative to AN_t and raises T_r; large k (data starvation) loses the effect",
        "per scenario and T_m, on the per-pair values of the resilience set |G - tau| <= 0.05 (each configuration is a \
         cloud of pairs): the median over pairs of the paired difference E_r(k1) - E_r(AN_t) (same G, tau) is < 0; \
         the median over pairs fitted in both of T_r(k1) - T_r(AN_t) is > 0; the median over pairs of \
         E_r(k3) - E_r(k1) is > 0. The E_r and T_r columns are per-pair medians: E_r over every pair, T_r over the \
         fitted pairs; the counts in parentheses are the pairs compared.",
        &v,
        &body,
    );
}
