//! Accumulation, episode extraction, isolines, latency selection and the CSV contract, on hand-made inputs.
// The reference sums index the tables by (run, G, tau) as the definitions write them.
#![allow(clippy::needless_range_loop)]

use host_sim::metrics::resilience::ResilienceRow;
use host_sim::metrics::tables::csv_files;
use host_sim::metrics::{
    isolines, latency, resilience, Aggregate, ConfigId, EpisodeBin, EpisodeSums, ProtocolName,
    QuorumSums, RunAccumulator, ScenarioShape, Tables,
};

const AN: ConfigId = ConfigId {
    protocol: ProtocolName::An,
    t_m_s: 0,
    k: 0,
};

/// 5 robots, AN only, G in {50, 60} %, tau in {50, 55, 60} %, 6 seconds.
fn tiny_shape() -> ScenarioShape {
    ScenarioShape {
        scenario: "tiny".into(),
        n: 5,
        min_messages: 5,
        configs: vec![AN],
        g_percents: vec![50, 60],
        tau_percents: vec![50, 55, 60],
        duration_s: 6,
    }
}

/// Robot 0 under G = 60: not ready at t=1, then max_percent 50, 50, 70, 50, 50. Everyone else at G = 60 is
/// at 100 (correct for every tau <= G); at G = 50 everyone sits at 52 (b_q(0.50) = 1, b_q(0.55) = 0: correct).
fn tiny_run(shape: &ScenarioShape, run_index: u32) -> RunAccumulator {
    let robot0 = [None, Some(50), Some(50), Some(70), Some(50), Some(50)];
    let mut acc = RunAccumulator::new(shape, run_index);
    for t in 1..=6u32 {
        for robot in 0..5u16 {
            acc.observe_second(t, robot, 0, 0, Some(52), true);
            let (m, ready) = if robot == 0 {
                (robot0[t as usize - 1], t > 1)
            } else {
                (Some(100), true)
            };
            acc.observe_second(t, robot, 0, 1, m, ready);
        }
        acc.observe_diversity(t, 0, 4 * u64::from(t));
    }
    acc
}

#[test]
fn run_counts_latency_and_episodes() {
    let shape = tiny_shape();
    let run = tiny_run(&shape, 0).finish();
    let counts = run.quorum_levels.counts();
    let count = |g: usize, tau: usize, t: usize| counts[((g * 3) + tau) * 6 + t - 1];
    // G = 50: all five at 52 -> tau 50 yes, 55 and 60 no.
    assert_eq!(
        (1..=6).map(|t| count(0, 0, t)).collect::<Vec<_>>(),
        vec![5; 6]
    );
    assert_eq!(
        (1..=6).map(|t| count(0, 1, t)).collect::<Vec<_>>(),
        vec![0; 6]
    );
    // G = 60, tau = 55: robot 0 counts only at t = 4 (max 70).
    assert_eq!(
        (1..=6).map(|t| count(1, 1, t)).collect::<Vec<_>>(),
        vec![4, 4, 4, 5, 4, 4]
    );
    // Latency: >= 4 of 5 robots. G=50,tau=50 at t=1; G=50,tau=55 never (-> 6 s); G=60,tau=60 at t=1.
    assert_eq!(run.latency_s[0], 1);
    assert_eq!(run.latency_s[1], 6);
    assert_eq!(run.latency_s[3 + 2], 1);
    // Episodes of robot 0 at G=60 for tau 55 and 60 (both G >= tau, so b_q = 0 is the error): t=2..3 closed
    // (2 s), t=5..6 still open at the end (censored, observed 2 s). t=1 is not an error: buffer not ready.
    // G = 60, tau = 65 is outside the tau grid; G = 50 pairs (tau 50, 55) are always right.
    // Pairs in order: (50, 50), (50, 55), (60, 55), (60, 60); cells 2 and 3 hold the episodes.
    let bin = |cell| EpisodeBin {
        cell,
        length_s: 2,
        closed: 1,
        censored: 1,
    };
    assert_eq!(run.episodes, vec![bin(2), bin(3)]);
    assert_eq!(run.diversity_sum, vec![4, 8, 12, 16, 20, 24]);
}

/// An aggregate sized for its runs keeps 16-bit sums while runs x N fits them, widens them
/// when more runs come than it was sized for (the same tables as 32-bit sums from the start),
/// and refuses runs whose sums the caller added past its size (they would have wrapped).
#[test]
fn aggregate_sums_are_as_narrow_as_the_runs_allow() {
    let tiny = tiny_shape();
    let most = u32::from(u16::MAX) / u32::from(tiny.n);
    let width = |runs| match Aggregate::for_runs(&tiny, runs).quorum_sum {
        QuorumSums::Narrow(_) => 16,
        QuorumSums::Wide(_) => 32,
    };
    assert_eq!((width(most), width(most + 1)), (16, 32));
    assert!(matches!(
        Aggregate::new(&tiny).quorum_sum,
        QuorumSums::Wide(_)
    ));
    // Any number of runs of the most robots for long: wide, the bound not overflowing.
    let long_and_large = ScenarioShape {
        n: u16::MAX,
        duration_s: 70_000,
        g_percents: vec![50],
        tau_percents: vec![50],
        ..tiny_shape()
    };
    let any = Aggregate::new(&long_and_large);
    assert!(matches!(any.episodes, EpisodeSums::Wide { .. }));
    assert!(matches!(any.quorum_sum, QuorumSums::Wide(_)));

    // 40,000 robots: one run fits 16 bits, two do not.
    let shape = ScenarioShape { n: 40_000, ..tiny };
    let runs: Vec<_> = (0..2).map(|k| tiny_run(&shape, k).finish()).collect();
    let wide = Aggregate::merge(&shape, &runs).unwrap();
    let mut sized = Aggregate::for_runs(&shape, 1);
    assert!(matches!(sized.quorum_sum, QuorumSums::Narrow(_)));
    sized.add_run(&runs[0]).unwrap();
    assert!(matches!(sized.quorum_sum, QuorumSums::Narrow(_)));
    sized.add_run(&runs[1]).unwrap();
    assert!(matches!(sized.quorum_sum, QuorumSums::Wide(_)));
    assert_eq!(sized.quorum_sum, wide.quorum_sum);
    assert_eq!(sized.tables(), wide.tables());

    let mut counted = Aggregate::for_runs(&shape, 1);
    counted.add_run_counted(&runs[0]).unwrap();
    assert!(counted.add_run_counted(&runs[1]).is_err());

    // Episode sums: 32 bits while runs x N x duration fits them (40,000 x 6 s a run here).
    let episodes = |runs| match Aggregate::for_runs(&shape, runs).episodes {
        EpisodeSums::Narrow { .. } => 32,
        EpisodeSums::Wide { .. } => 64,
    };
    assert_eq!((episodes(17_895), episodes(17_896)), (32, 64));
    assert!(matches!(wide.episodes, EpisodeSums::Wide { .. }));
    // 60,000 robots for 40,000 s: one run fits 32 bits, two do not, and the sums widen.
    let long = ScenarioShape {
        n: 60_000,
        duration_s: 40_000,
        ..tiny_shape()
    };
    let runs: Vec<_> = (0..2).map(|k| tiny_run(&long, k).finish()).collect();
    assert!(runs[0].episodes.iter().any(|b| b.closed + b.censored > 0));
    let mut sized = Aggregate::for_runs(&long, 1);
    sized.add_run(&runs[0]).unwrap();
    assert!(matches!(sized.episodes, EpisodeSums::Narrow { .. }));
    sized.add_run(&runs[1]).unwrap();
    assert!(matches!(sized.episodes, EpisodeSums::Wide { .. }));
    let wide = Aggregate::merge(&long, &runs).unwrap();
    assert_eq!(sized, wide);
    assert_eq!(sized.tables(), wide.tables());

    // A run's bin holds at most N x duration episodes: more is a damaged run.
    let mut damaged = tiny_run(&tiny_shape(), 0).finish();
    damaged.episodes[0].closed = 5 * 6 + 1;
    assert!(Aggregate::new(&tiny_shape()).add_run(&damaged).is_err());
}

#[test]
fn aggregate_requires_run_order_and_builds_tables() {
    let shape = tiny_shape();
    let (r0, r1) = (tiny_run(&shape, 0).finish(), tiny_run(&shape, 1).finish());
    let mut agg = Aggregate::new(&shape);
    agg.add_run(&r1).unwrap();
    assert!(
        agg.add_run(&r0).is_err(),
        "a run merged out of order is refused"
    );
    let mut other = tiny_shape();
    other.n = 6;
    assert!(
        Aggregate::new(&other).add_run(&r0).is_err(),
        "a run of another shape is refused"
    );

    let agg = Aggregate::merge(&shape, [&r0, &r1]).unwrap();
    let t = agg.tables();
    assert_eq!(t.scenarios[0].runs, 2);
    // Median over 6 s of (4,4,4,5,4,4)/5 is 0.8.
    assert_eq!(t.q("tiny", AN, 60, 55), Some(0.8));
    assert_eq!(t.q("tiny", AN, 50, 50), Some(1.0));
    assert_eq!(t.q("tiny", AN, 50, 60), Some(0.0));
    // m_frac = sum / (R N (N - 1)) = 2 * 4 t / (2 * 5 * 4).
    let d: Vec<f64> = t.diversity.iter().map(|r| r.m_frac).collect();
    assert_eq!(d, vec![0.2, 0.4, 0.6, 0.8, 1.0, 1.2]);
    // Resilience, one row per pair: (60, 55) and (60, 60) have 2 episodes per run, 2 runs: E_r = 4 / (2 * 5);
    // too few to fit. The G = 50 pairs have none.
    let pairs: Vec<(u8, u8)> = t.resilience.iter().map(|r| (r.g_pct, r.tau_pct)).collect();
    assert_eq!(pairs, vec![(50, 50), (50, 55), (60, 55), (60, 60)]);
    let res: &ResilienceRow = &t.resilience[2];
    assert_eq!(
        (res.episodes, res.censored, res.e_r, res.t_r),
        (4, 2, 0.4, None)
    );
    assert_eq!((t.resilience[0].episodes, t.resilience[0].e_r), (0, 0.0));
    // Latency at tau = 50: G = 60 is the only G with G - tau >= 0.1, map 1.0 there; T_c median 1 s.
    let lat = t.latency.iter().find(|r| r.tau_pct == 50).unwrap();
    assert_eq!((lat.g_pct, lat.t_c), (Some(60), Some(1.0)));
    let lat55 = t.latency.iter().find(|r| r.tau_pct == 55).unwrap();
    assert_eq!(
        (lat55.g_pct, lat55.t_c),
        (None, None),
        "no G with G - tau >= 0.1"
    );
}

#[test]
fn isoline_interpolates_linearly_on_a_hand_made_map() {
    let g = [52, 56, 60, 64];
    // Crosses 0.8 between 56 (0.6) and 60 (1.0): 0.56 + 0.2/0.4 * 0.04 = 0.58.
    let q = [0.1, 0.6, 1.0, 1.0];
    let got = isolines::crossing(&g, &q, 0.8).unwrap();
    assert!((got - 0.58).abs() < 1e-12, "{got}");
    // 0.2 between 52 (0.1) and 56 (0.6): 0.52 + 0.1/0.5 * 0.04 = 0.528.
    assert!((isolines::crossing(&g, &q, 0.2).unwrap() - 0.528).abs() < 1e-12);
    // Reaching the level exactly at a sampled G gives that G.
    assert!((isolines::crossing(&g, &[0.0, 0.5, 0.8, 0.9], 0.8).unwrap() - 0.60).abs() < 1e-12);
    // Already above at the smallest G, never reaching it, mismatched lengths: no isoline.
    assert_eq!(isolines::crossing(&g, &[0.9, 1.0, 1.0, 1.0], 0.8), None);
    assert_eq!(isolines::crossing(&g, &[0.0, 0.1, 0.2, 0.3], 0.8), None);
    assert_eq!(isolines::crossing(&g, &[0.0, 0.1], 0.8), None);
    // A dip after the first crossing does not move it.
    assert!((isolines::crossing(&g, &[0.0, 1.0, 0.5, 1.0], 0.8).unwrap() - 0.552).abs() < 1e-12);
}

#[test]
fn latency_selects_smallest_g_at_least_ten_points_above_tau_with_detection() {
    let g = [52, 56, 60, 64, 68, 72];
    let q = [1.0, 1.0, 0.79, 0.85, 1.0, 1.0];
    // tau = 0.50: G >= 0.60 needed; 60 has 0.79 < 0.8, so 64.
    assert_eq!(latency::select_g(&g, 50, &q), Some(3));
    // tau = 0.54: G = 0.64 is exactly 0.1 above (must count despite floating point), map 0.85.
    assert_eq!(latency::select_g(&g, 54, &q), Some(3));
    // tau = 0.55: 0.64 is 0.09 above: next is 68.
    assert_eq!(latency::select_g(&g, 55, &q), Some(4));
    // The map value exactly 0.8 counts, computed as a ratio that lands a hair below.
    let ratio = 4.0 / 5.0 * (1.0 - 1e-15);
    assert_eq!(
        latency::select_g(&g, 50, &[0.0, 0.0, ratio, 0.0, 0.0, 0.0]),
        Some(2)
    );
    // tau = 0.63: G >= 0.73 needed, none sampled.
    assert_eq!(latency::select_g(&g, 63, &q), None);
}

#[test]
fn csv_headers_are_exact_and_missing_values_are_empty_cells() {
    let shape = tiny_shape();
    let agg = Aggregate::merge(&shape, [&tiny_run(&shape, 0).finish()]).unwrap();
    let mut tables = Tables::default();
    tables.extend(agg.tables());
    let files = csv_files(&tables);
    let header = |name: &str| {
        let text = &files.iter().find(|(n, _)| *n == name).unwrap().1;
        (text.lines().next().unwrap().to_string(), text.clone())
    };
    let expect = [
        ("diversity.csv", "scenario,protocol,t_m,k,time_s,m_frac"),
        ("quorum_map.csv", "scenario,protocol,t_m,k,g,tau,q"),
        (
            "isolines.csv",
            "scenario,protocol,t_m,k,tau,g_detect,g_reject",
        ),
        ("latency.csv", "scenario,protocol,t_m,k,tau,g,t_c"),
        (
            "resilience.csv",
            "scenario,protocol,t_m,k,g,tau,episodes,censored,e_r,t_r",
        ),
    ];
    for (name, h) in expect {
        assert_eq!(header(name).0, h, "{name}");
    }
    let (_, lat) = header("latency.csv");
    assert!(lat.contains("\ntiny,an,0,0,0.55,,\n"), "{lat}");
    assert!(lat.contains("\ntiny,an,0,0,0.50,0.60,1\n"), "{lat}");
    let (_, res) = header("resilience.csv");
    assert_eq!(res.lines().count(), 1 + 4, "one row per pair");
    assert_eq!(res.lines().nth(1), Some("tiny,an,0,0,0.50,0.50,0,0,0,"));
    assert_eq!(res.lines().nth(3), Some("tiny,an,0,0,0.60,0.55,2,1,0.4,"));
    let (_, map) = header("quorum_map.csv");
    assert_eq!(map.lines().count(), 1 + 2 * 3);
    assert!(map.contains("\ntiny,an,0,0,0.60,0.55,0.8\n"));
    // Every row has as many cells as its header.
    for (name, text) in &files {
        let cols = text.lines().next().unwrap().split(',').count();
        assert!(text.lines().all(|l| l.split(',').count() == cols), "{name}");
    }
}

#[test]
fn paper_shape_has_the_21_configurations() {
    let s = ScenarioShape::paper("hd100", 100, 900);
    s.validate().unwrap();
    assert_eq!(s.configs.len(), 21);
    assert_eq!(s.g_percents.len(), 13);
    assert_eq!(s.tau_percents, (50..=100).collect::<Vec<u8>>());
    let ks: Vec<u16> = s
        .configs
        .iter()
        .filter(|c| c.protocol == ProtocolName::AnTk)
        .map(|c| c.k)
        .collect();
    assert_eq!(ks.iter().filter(|&&k| k == 20).count(), 5);
    assert_eq!(ks.iter().filter(|&&k| k == 40).count(), 5);
    let mut bad = s.clone();
    bad.tau_percents = vec![60, 50];
    assert!(bad.validate().is_err());
}

#[test]
fn summary_judges_all_seven_findings() {
    use host_sim::metrics::summary;
    let shape = ScenarioShape::paper("hd25", 5, 4);
    let mut acc = RunAccumulator::new(&shape, 0);
    for t in 1..=4u32 {
        for robot in 0..5u16 {
            for c in 0..shape.configs.len() {
                for (gi, &g) in shape.g_percents.iter().enumerate() {
                    acc.observe_second(
                        t,
                        robot,
                        c,
                        gi,
                        Some(g.saturating_sub(5 * (c as u8 % 3))),
                        true,
                    );
                }
            }
        }
        for c in 0..shape.configs.len() {
            acc.observe_diversity(t, c, 5 * c as u64);
        }
    }
    let mut tables = Tables::default();
    tables.extend(Aggregate::merge(&shape, [&acc.finish()]).unwrap().tables());
    let text = summary::render(&tables);
    let sections: Vec<&str> = text.split("\n## ").skip(1).collect();
    assert_eq!(sections.len(), 7, "{text}");
    for (i, s) in sections.iter().enumerate() {
        assert!(s.starts_with(&format!("{}. ", i + 1)), "{s}");
        let verdict = s.lines().nth(2).unwrap();
        assert!(
            verdict.starts_with("**holds**")
                || verdict.starts_with("**does not hold**")
                || verdict.starts_with("**not decided**"),
            "finding {}: {verdict}",
            i + 1
        );
    }
    // One scenario: the cross-scenario finding cannot be judged.
    assert!(sections[1]
        .lines()
        .nth(2)
        .unwrap()
        .starts_with("**not decided**"));
    // The deciding numbers are there: one table row per T_m.
    for t_m in [60, 120, 180, 300, 600] {
        assert!(
            sections[0].contains(&format!("| hd25 | {t_m} |")),
            "{}",
            sections[0]
        );
    }
}

#[test]
fn spearman_rank_correlation() {
    use host_sim::metrics::stats::spearman;
    assert_eq!(spearman(&[(1.0, 3.0), (2.0, 2.0), (3.0, 1.0)]), Some(-1.0));
    assert_eq!(
        spearman(&[(1.0, 1.0), (2.0, 4.0), (3.0, 9.0), (4.0, 16.0)]),
        Some(1.0)
    );
    assert_eq!(
        spearman(&[(1.0, 5.0), (2.0, 5.0), (3.0, 5.0)]),
        None,
        "no variation"
    );
    assert_eq!(spearman(&[(1.0, 5.0), (2.0, 6.0)]), None, "too few points");
    // Ties get average ranks: x ranks 1,2,3,4; y ranks 1.5,1.5,3,4 -> rho = 0.9487 (hand computed).
    let r = spearman(&[(1.0, 1.0), (2.0, 1.0), (3.0, 2.0), (4.0, 3.0)]).unwrap();
    assert!((r - 0.948_683_298_050_513_8).abs() < 1e-12, "{r}");
}

#[test]
#[allow(clippy::needless_range_loop)] // the index is the episode length
fn weibull_is_fitted_from_100_episodes() {
    let pair = resilience::ResiliencePair {
        g_index: 0,
        g_pct: 60,
        tau_pct: 60,
    };
    // Durations 1..=10 s: 10 each of 1..=9 and the rest at 10, plus one censored episode.
    let hist = |total_closed: u64| {
        let mut closed = vec![0u64; 12];
        for d in 1..=9 {
            closed[d] = 10;
        }
        closed[10] = total_closed - 90;
        let mut censored = vec![0u64; 12];
        censored[11] = 1;
        (closed, censored)
    };
    // The authors fit when len(durations) > 100 after prepending one padding entry: from 100 episodes on.
    let (c, z) = hist(98); // 98 + 1 censored = 99 episodes: not fitted
    let row = resilience::row("s", AN, pair, &c, &z, 10.0);
    assert_eq!((row.episodes, row.censored, row.t_r), (99, 1, None));
    assert!(!row.km.is_empty(), "the Kaplan-Meier curve is still given");
    let (c, z) = hist(99); // 100 episodes: fitted
    let row = resilience::row("s", AN, pair, &c, &z, 10.0);
    assert_eq!((row.episodes, row.g_pct, row.tau_pct), (100, 60, 60));
    let t_r = row.t_r.expect("fitted");
    assert!(
        (3.0..9.0).contains(&t_r),
        "mean of durations near 5.5 s, got {t_r}"
    );
    assert!((row.e_r - 10.0).abs() < 1e-12);
}

/// The accumulator's episode histograms equal a direct per-(robot, G, tau) scan of the same random inputs.
#[test]
fn episodes_match_a_direct_scan_of_random_inputs() {
    // Inputs that change every 4 s or so (many short episodes), and every 60 s or so (episodes
    // that outlast the accumulator's short bins, up to 128 s, closed and censored).
    episodes_match_a_direct_scan(200, 4, 0);
    let bins = episodes_match_a_direct_scan(1000, 60, 1);
    for (range, what) in [(64..=128, "64-128 s"), (129..=1000, "over 128 s")] {
        let of = bins.iter().filter(|b| range.contains(&b.length_s));
        assert!(
            of.map(|b| b.closed).sum::<u32>() > 10,
            "too few closed episodes of {what}"
        );
    }
    assert!(bins.iter().any(|b| b.censored > 0 && b.length_s > 128));
}

/// Random inputs, each (config, G, robot)'s changing with probability 1/`change_one_in` each
/// second, for `nt` seconds: the run's episode bins against a direct scan of each pair's
/// error states. Returns the run's episode bins.
fn episodes_match_a_direct_scan(nt: usize, change_one_in: u64, seed: u64) -> Vec<EpisodeBin> {
    let shape = ScenarioShape {
        scenario: "rand".into(),
        n: 4,
        min_messages: 5,
        configs: vec![
            AN,
            ConfigId {
                protocol: ProtocolName::AnT,
                t_m_s: 60,
                k: 0,
            },
        ],
        g_percents: vec![52, 56, 60, 96, 100],
        tau_percents: (50..=100).collect(),
        duration_s: nt as u32,
    };
    let mut x: u64 = 0x1234_5678 + seed;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    // inputs[config][g][robot][t - 1] = (max_percent, ready), sticky so that episodes of many lengths occur.
    let (nc, ng, nr) = (2, 5, 4);
    let mut inputs = vec![vec![vec![vec![(None, false); nt]; nr]; ng]; nc];
    for c in 0..nc {
        for g in 0..ng {
            for r in 0..nr {
                let mut cur: (Option<u8>, bool) = (None, false);
                for t in 0..nt {
                    if next() % change_one_in == 0 {
                        let v = next();
                        let ready = v % 7 != 0;
                        let m = ready
                            .then(|| (40 + (v >> 8) % 66) as u8)
                            .filter(|_| v % 11 != 0);
                        cur = (m, ready);
                    }
                    inputs[c][g][r][t] = cur;
                }
            }
        }
    }
    let mut acc = RunAccumulator::new(&shape, 0);
    for t in 0..nt {
        for r in 0..nr {
            for c in 0..nc {
                for g in 0..ng {
                    let (m, ready) = inputs[c][g][r][t];
                    acc.observe_second(t as u32 + 1, r as u16, c, g, m, ready);
                }
            }
        }
    }
    let run = acc.finish();
    // Expected per (config, pair) histograms, pairs G-major as the accumulator orders them.
    let n_pairs = resilience::pairs(&shape).len();
    let mut closed = vec![0u32; nc * n_pairs * (nt + 1)];
    let mut censored = vec![0u32; nc * n_pairs * (nt + 1)];
    for c in 0..nc {
        let mut pair = 0;
        for (g, &gp) in shape.g_percents.iter().enumerate() {
            for &tau in shape
                .tau_percents
                .iter()
                .filter(|&&tau| gp.abs_diff(tau) <= 5)
            {
                let cell = c * n_pairs + pair;
                pair += 1;
                for r in 0..nr {
                    let wrong: Vec<bool> = inputs[c][g][r]
                        .iter()
                        .map(|&(m, ready)| ready && (m.is_some_and(|m| tau <= m) == (gp < tau)))
                        .collect();
                    let mut t = 0;
                    while t < nt {
                        if wrong[t] {
                            let start = t;
                            while t < nt && wrong[t] {
                                t += 1;
                            }
                            let hist = if t == nt { &mut censored } else { &mut closed };
                            hist[cell * (nt + 1) + (t - start)] += 1;
                        } else {
                            t += 1;
                        }
                    }
                }
            }
        }
    }
    assert!(
        closed.iter().sum::<u32>() > 100,
        "the inputs make many episodes"
    );
    assert!(censored.iter().sum::<u32>() > 5);
    let expected: Vec<EpisodeBin> = (0..nc * n_pairs * (nt + 1))
        .filter(|&i| closed[i] + censored[i] > 0)
        .map(|i| EpisodeBin {
            cell: (i / (nt + 1)) as u32,
            length_s: (i % (nt + 1)) as u32,
            closed: closed[i],
            censored: censored[i],
        })
        .collect();
    assert_eq!(run.episodes, expected);
    // Merged, each pair's row counts exactly its own episodes.
    let t = Aggregate::merge(&shape, [&run]).unwrap().tables();
    assert_eq!(t.resilience.len(), nc * n_pairs);
    for (i, row) in t.resilience.iter().enumerate() {
        let sum = |h: &[u32]| -> u64 {
            h[i * (nt + 1)..(i + 1) * (nt + 1)]
                .iter()
                .map(|&x| u64::from(x))
                .sum()
        };
        assert_eq!(row.episodes, sum(&closed) + sum(&censored), "row {i}");
        assert_eq!(row.censored, sum(&censored), "row {i}");
    }
    run.episodes
}

#[test]
fn manifest_records_parameters_seeds_versions_and_scenarios() {
    use host_sim::metrics::manifest;
    let shape = tiny_shape();
    let mut tables = Tables::default();
    tables.extend(
        Aggregate::merge(&shape, [&tiny_run(&shape, 0).finish()])
            .unwrap()
            .tables(),
    );
    let dir = std::env::temp_dir().join(format!("metrics-manifest-{}", std::process::id()));
    #[derive(serde::Serialize)]
    struct Params {
        steps_per_second: u32,
    }
    manifest::write(
        &dir,
        &tables,
        &Params {
            steps_per_second: 10,
        },
        &vec![11u64, 12],
        1.5,
    )
    .unwrap();
    let text = std::fs::read_to_string(dir.join("manifest.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["parameters"]["steps_per_second"], 10);
    assert_eq!(v["seeds"][1], 12);
    assert_eq!(v["wall_time_s"], 1.5);
    assert_eq!(v["scenarios"][0]["scenario"], "tiny");
    assert_eq!(v["scenarios"][0]["configs"][0]["protocol"], "an");
    let versions = v["crate_versions"].as_object().unwrap();
    assert_eq!(versions["host-sim"], env!("CARGO_PKG_VERSION"));
    assert!(
        versions["plotters"].as_str().unwrap().starts_with("0.3."),
        "{versions:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Per-pair E_r and T_r on a hand-built case with a censored episode. 5 robots, one run, G = 0.60 and
/// tau in {0.58, 0.60, 0.62}. Robot r's inputs: 1 s not ready; 1 s right; (5 - r) times 2 s of max_percent 63
/// (wrong only for tau = 0.62: G < tau, b_q = 1) each followed by 1 s right; then 21 times L(r, j) =
/// 1 + (3 j + r) mod 7 seconds of max_percent 59 (wrong only for tau = 0.60: G >= tau, b_q = 0) each followed by
/// 1 s right, except robot 0's last, which runs to the end of the run (censored, observed 5 s). "Right" is 61.
/// Known answers: pair (0.60, 0.60) has 105 episodes, 1 censored, E_r = 105 / 5 = 21, and its censored Weibull
/// MLE has mean 4.016063954599 s, computed independently in Python (Nelder-Mead on the full two-parameter
/// log-likelihood, not host-sim's profile-score bisection; sketch below); pair (0.60, 0.62) has 15 episodes of
/// 2 s, E_r = 3, too few to fit; (0.60, 0.58) none.
///
/// ```text
/// obs = [(1 + (3*j + r) % 7, not (r == 0 and j == 20)) for r in range(5) for j in range(21)]
/// maximise sum_events [ln rho - ln lam + (rho - 1)(ln t - ln lam)] - sum_all (t / lam)^rho
/// -> rho = 2.105283626628, lambda = 4.534444327681, mean = lambda Gamma(1 + 1/rho) = 4.016063954599
/// ```
#[test]
fn per_pair_resilience_on_a_hand_built_case_with_censoring() {
    const RIGHT: Option<u8> = Some(61);
    let length = |r: usize, j: usize| 1 + (3 * j + r) % 7;
    let mut timelines: Vec<Vec<(Option<u8>, bool)>> = Vec::new();
    for r in 0..5usize {
        let mut t = vec![(None, false), (RIGHT, true)];
        for _ in 0..5 - r {
            t.extend([(Some(63), true); 2]);
            t.push((RIGHT, true));
        }
        for j in 0..21 {
            t.extend(std::iter::repeat_n((Some(59), true), length(r, j)));
            if !(r == 0 && j == 20) {
                t.push((RIGHT, true));
            }
        }
        timelines.push(t);
    }
    let duration = timelines[0].len();
    assert_eq!(duration, 121, "robot 0's censored episode ends the run");
    for t in &mut timelines {
        assert!(t.len() <= duration);
        t.resize(duration, (RIGHT, true));
    }
    let shape = ScenarioShape {
        scenario: "hand".into(),
        n: 5,
        min_messages: 5,
        configs: vec![AN],
        g_percents: vec![60],
        tau_percents: vec![58, 60, 62],
        duration_s: duration as u32,
    };
    let mut acc = RunAccumulator::new(&shape, 0);
    for t in 0..duration {
        for (r, line) in timelines.iter().enumerate() {
            let (m, ready) = line[t];
            acc.observe_second(t as u32 + 1, r as u16, 0, 0, m, ready);
        }
    }
    let tables = Aggregate::merge(&shape, [&acc.finish()]).unwrap().tables();
    let row = |tau: u8| {
        tables
            .resilience
            .iter()
            .find(|r| r.g_pct == 60 && r.tau_pct == tau)
            .unwrap()
    };
    let (r58, r60, r62) = (row(58), row(60), row(62));
    assert_eq!((r58.episodes, r58.e_r, r58.t_r), (0, 0.0, None));
    assert_eq!(
        (r62.episodes, r62.censored, r62.e_r, r62.t_r),
        (15, 0, 3.0, None)
    );
    assert_eq!((r60.episodes, r60.censored, r60.e_r), (105, 1, 21.0));
    let t_r = r60.t_r.expect("105 episodes are fitted");
    assert!((t_r - 4.016_063_954_599).abs() < 1e-6, "T_r = {t_r}");
    let w = r60.weibull.unwrap();
    assert!(
        (w.shape - 2.105_283_626_628).abs() < 1e-6,
        "rho = {}",
        w.shape
    );
    assert!(
        (w.scale - 4.534_444_327_681).abs() < 1e-6,
        "lambda = {}",
        w.scale
    );
    // Ignoring the censoring (counting robot 0's last episode as a recovery) would give another answer.
    let mut closed = vec![0u64; duration + 1];
    for r in 0..5 {
        for j in 0..21 {
            closed[length(r, j)] += 1;
        }
    }
    let pair = resilience::pairs(&shape)[1];
    let naive = resilience::row("hand", AN, pair, &closed, &vec![0; duration + 1], 5.0);
    assert!((naive.t_r.unwrap() - t_r).abs() > 1e-3);
}

#[test]
fn the_paper_grid_has_134_resilience_pairs() {
    let shape = ScenarioShape::paper("hd25", 25, 900);
    let pairs = resilience::pairs(&shape);
    assert_eq!(pairs.len(), 134);
    assert!(pairs.iter().all(|p| p.g_pct.abs_diff(p.tau_pct) <= 5));
    assert!(pairs.contains(&resilience::ResiliencePair {
        g_index: 2,
        g_pct: 60,
        tau_pct: 65
    }));
    assert_eq!(pairs.iter().filter(|p| p.g_pct == 100).count(), 6);
}
