//! summary.md's verdict logic on constructed tables: finding 7 on per-pair paired differences, finding 3 on the
//! isoline's dip below the diagonal and on the quorum-map cells, with the interpolation flag.

use host_sim::metrics::resilience::ResilienceRow;
use host_sim::metrics::tables::{IsolineRow, QuorumMapRow, ScenarioMeta};
use host_sim::metrics::{isolines, paper, summary, ConfigId, ProtocolName, Tables};

const AN: ConfigId = ConfigId {
    protocol: ProtocolName::An,
    t_m_s: 0,
    k: 0,
};

fn config(protocol: ProtocolName, k: u16) -> ConfigId {
    ConfigId {
        protocol,
        t_m_s: if protocol == ProtocolName::An { 0 } else { 60 },
        k,
    }
}

fn meta(scenario: &str, configs: Vec<ConfigId>) -> ScenarioMeta {
    ScenarioMeta {
        scenario: scenario.into(),
        n: 25,
        min_messages: 5,
        runs: 100,
        duration_s: 900,
        configs,
    }
}

/// The section of finding `n` and its verdict line.
fn finding(text: &str, n: usize) -> (String, String) {
    let section = text
        .split("\n## ")
        .find(|s| s.starts_with(&format!("{n}. ")))
        .unwrap_or_else(|| panic!("no finding {n} in {text}"))
        .to_string();
    let verdict = section.lines().nth(2).unwrap().to_string();
    (section, verdict)
}

fn resilience_row(
    config: ConfigId,
    (g, tau): (u8, u8),
    e_r: f64,
    t_r: Option<f64>,
) -> ResilienceRow {
    ResilienceRow {
        scenario: "hd25".into(),
        config,
        g_pct: g,
        tau_pct: tau,
        episodes: (e_r * 2500.0) as u64,
        censored: 0,
        e_r,
        t_r,
        weibull: None,
        km_sup_distance: None,
        km: Vec::new(),
    }
}

/// AN_t and AN_t^k (k = 1, 5, 10) at T_m = 60 s on three pairs, given as (E_r, T_r) per pair.
fn finding7_tables(per_config: [[(f64, Option<f64>); 3]; 4]) -> Tables {
    let configs = vec![
        config(ProtocolName::AnT, 0),
        config(ProtocolName::AnTk, 1),
        config(ProtocolName::AnTk, 5),
        config(ProtocolName::AnTk, 10),
    ];
    let pairs = [(60, 58), (60, 60), (60, 63)];
    let mut t = Tables {
        scenarios: vec![meta("hd25", configs.clone())],
        ..Tables::default()
    };
    for (c, values) in configs.iter().zip(per_config) {
        for (&pair, (e_r, t_r)) in pairs.iter().zip(values) {
            t.resilience.push(resilience_row(*c, pair, e_r, t_r));
        }
    }
    t
}

#[test]
fn finding7_uses_paired_differences_per_pair_not_the_cloud_medians() {
    // E_r: AN_t (1, 2, 10), k1 (3, 1.9, 9.9): the clouds' medians say k1 is higher (3 > 2), but on the same
    // pairs k1 is lower on two of three (paired differences +2, -0.1, -0.1: median -0.1).
    // T_r: k1 above AN_t on every pair fitted in both (the third is fitted only for AN_t).
    // k3 above k1 on every pair.
    let t = finding7_tables([
        [(1.0, Some(10.0)), (2.0, Some(12.0)), (10.0, Some(30.0))],
        [(3.0, Some(11.0)), (1.9, Some(14.0)), (9.9, None)],
        [(2.0, None), (2.0, None), (2.0, None)],
        [(4.0, None), (2.5, None), (10.5, None)],
    ]);
    let (section, verdict) = finding(&summary::render(&t), 7);
    assert_eq!(verdict, "**holds** (3 of 3 comparisons)", "{section}");
    assert!(section.contains("| -0.100 (3) |"), "{section}");
    assert!(
        section.contains("| +1.5 (2) |"),
        "T_r paired median of +1 and +2: {section}"
    );
    // The per-pair medians are what the table shows: E_r AN_t 2.000, k1 3.000.
    assert!(
        section.contains("| hd25 | 60 | 2.000 | 3.000 / 2.000 / 4.000 |"),
        "{section}"
    );
}

#[test]
fn finding7_fails_when_k1_is_paired_higher_and_k3_does_not_lose_it() {
    let t = finding7_tables([
        [(1.0, Some(10.0)), (2.0, Some(12.0)), (3.0, Some(30.0))],
        [(1.5, Some(9.0)), (2.5, Some(11.0)), (3.5, Some(29.0))],
        [(1.0, None), (1.0, None), (1.0, None)],
        [(1.0, None), (2.0, None), (3.0, None)],
    ]);
    let (section, verdict) = finding(&summary::render(&t), 7);
    assert_eq!(
        verdict, "**does not hold** (0 of 3 comparisons hold)",
        "{section}"
    );
    // No AN_t^k at all: nothing to compare, so not decided rather than a pass.
    let mut t = finding7_tables([[(1.0, None); 3]; 4]);
    t.scenarios[0].configs.truncate(1);
    t.resilience
        .retain(|r| r.config.protocol == ProtocolName::AnT);
    let (_, verdict) = finding(&summary::render(&t), 7);
    assert!(verdict.starts_with("**not decided**"), "{verdict}");
}

/// AN's quorum map and isolines for one scenario from a map function over (G, tau) percents.
fn add_an_map(t: &mut Tables, scenario: &str, q: impl Fn(u8, u8) -> f64) {
    t.scenarios.push(meta(scenario, vec![AN]));
    let g = paper::G_PERCENTS;
    for tau in paper::tau_percents() {
        let column: Vec<f64> = g.iter().map(|&gp| q(gp, tau)).collect();
        for (&gp, &value) in g.iter().zip(&column) {
            t.quorum_map.push(QuorumMapRow {
                scenario: scenario.into(),
                config: AN,
                g_pct: gp,
                tau_pct: tau,
                q: value,
            });
        }
        t.isolines.push(IsolineRow {
            scenario: scenario.into(),
            config: AN,
            tau_pct: tau,
            g_detect: isolines::crossing(&g, &column, 0.8),
            g_reject: isolines::crossing(&g, &column, 0.2),
        });
    }
}

/// Detection from 6 percent points above tau (a bias of about +0.06), except where `special` says otherwise.
fn biased(special: impl Fn(u8, u8) -> Option<f64>) -> impl Fn(u8, u8) -> f64 {
    move |g, tau| special(g, tau).unwrap_or(if g >= tau + 6 { 1.0 } else { 0.0 })
}

#[test]
fn finding3_reports_the_isoline_dip_and_the_map_cells_and_flags_interpolation() {
    let mut t = Tables::default();
    // hd25: at tau = 0.99, Q(0.96) = 0.7 and Q(1.00) = 0.9: the isoline crosses at G = 0.98 < 0.99, but no sampled
    // G < tau reaches 0.8: the dip comes only from interpolating across 0.96 -> 1.00.
    add_an_map(
        &mut t,
        "hd25",
        biased(|g, tau| match (g, tau) {
            (96, 99) => Some(0.7),
            (100, 99) => Some(0.9),
            (_, 99) => Some(0.0),
            _ => None,
        }),
    );
    // hd100: at tau = 0.95, Q(0.88) = 0.5 and Q(0.92) = 0.85: a sampled false positive (G = 0.92 < tau) and the
    // isoline at 0.914.
    add_an_map(
        &mut t,
        "hd100",
        biased(|g, tau| match (g, tau) {
            (88, 95) => Some(0.5),
            (92, 95) => Some(0.85),
            (96 | 100, 95) => Some(1.0),
            (_, 95) => Some(0.0),
            _ => None,
        }),
    );
    // ld25: biased everywhere, never below the diagonal above tau = 0.9.
    add_an_map(&mut t, "ld25", biased(|_, _| None));
    let (section, verdict) = finding(&summary::render(&t), 3);
    assert_eq!(
        verdict, "**does not hold** (5 of 6 comparisons hold)",
        "{section}"
    );
    let row = |s: &str| {
        section
            .lines()
            .find(|l| l.starts_with(&format!("| {s} |")))
            .unwrap()
            .to_string()
    };
    assert!(
        row("hd25").contains("| 1 of 5 (0.99) | 1 | 0 | - | yes | yes |"),
        "{}",
        row("hd25")
    );
    assert!(
        row("hd100").contains("| 1 of 5 (0.95) | 0 | 1 | (0.92, 0.95, 0.85) | yes | yes |"),
        "{}",
        row("hd100")
    );
    assert!(
        row("ld25").contains("| 0 of 4 (none) | 0 | 0 | - | yes | NO |"),
        "{}",
        row("ld25")
    );
    assert!(
        section.contains("- hd25: the isoline's dip below the diagonal comes only from interpolating across the 0.96 -> 1.00 gap"),
        "{section}"
    );
    assert!(
        !section.contains("- hd100:"),
        "hd100's dip is backed by a sampled cell"
    );
}

#[test]
fn isoline_point_classification() {
    let g = paper::G_PERCENTS;
    let iso = [
        (99, Some(0.98), None),
        (95, Some(0.914), None),
        (93, Some(0.95), None),
        (97, None, None),
        (90, Some(0.85), None),
    ];
    let points = summary::isoline_points_above_90(&g, &iso);
    // tau = 0.90 is not above 0.9; tau = 0.97 has no isoline.
    assert_eq!(points.len(), 3);
    let (p99, p95, p93) = (points[0], points[1], points[2]);
    assert_eq!((p99.g_below_pct, p99.g_above_pct), (96, 100));
    assert!(p99.below_diagonal() && p99.interpolated_only());
    assert_eq!((p95.g_below_pct, p95.g_above_pct), (88, 92));
    assert!(p95.below_diagonal() && !p95.interpolated_only());
    assert!(!p93.below_diagonal() && !p93.interpolated_only());
}
