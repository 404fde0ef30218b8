//! Every figure renders from a small synthetic reproduction (fed through the real accumulators), as valid PNG
//! and SVG with its axis labels. Set METRICS_FIGURES_DIR to keep the files for looking at them.

use std::path::PathBuf;

use host_sim::metrics::{
    summary, tables, Aggregate, ProtocolName, RunAccumulator, ScenarioShape, Tables,
};

struct SplitMix(u64);
impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        ((self.next() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
}

/// A made-up swarm: each robot's estimate is G plus a protocol-dependent bias plus noise that is redrawn with a
/// protocol-dependent probability each second (slower turnover for long T_m). Not a simulation: only there to
/// give the figures something shaped like data.
fn synthetic_tables(duration_s: u32, runs: u32) -> Tables {
    let mut all = Tables::default();
    for (si, (name, n)) in [("ld25", 25u16), ("hd25", 25), ("hd100", 100)]
        .into_iter()
        .enumerate()
    {
        let shape = ScenarioShape::paper(name, n, duration_s);
        let mut agg = Aggregate::new(&shape);
        for run in 0..runs {
            let mut rng = SplitMix(1000 * si as u64 + u64::from(run));
            let mut acc = RunAccumulator::new(&shape, run);
            let cells = shape.configs.len() * shape.g_percents.len() * usize::from(n);
            let mut noise = vec![0.0f64; cells];
            for t in 1..=duration_s {
                for (ci, c) in shape.configs.iter().enumerate() {
                    let (bias, spread, turnover) = match c.protocol {
                        ProtocolName::An => (0.06, 0.20, 0.5),
                        ProtocolName::AnT => (0.02, 0.12, 30.0 / f64::from(c.t_m_s)),
                        ProtocolName::AnTk => (
                            0.02 + 0.01 * f64::from(c.k) / f64::from(n),
                            0.12,
                            20.0 / f64::from(c.t_m_s),
                        ),
                    };
                    for (gi, &g) in shape.g_percents.iter().enumerate() {
                        let mut bq_sum = 0u64;
                        for robot in 0..n {
                            let slot = (ci * shape.g_percents.len() + gi) * usize::from(n)
                                + usize::from(robot);
                            if t == 1 || rng.uniform() < turnover {
                                noise[slot] = spread * (rng.uniform() + rng.uniform() - 1.0);
                            }
                            let ready = t > 3;
                            let estimate =
                                (f64::from(g) / 100.0 - bias + noise[slot]).clamp(0.0, 1.0);
                            let max_percent = ready.then_some((estimate * 100.0).floor() as u8);
                            acc.observe_second(t, robot, ci, gi, max_percent, ready);
                            bq_sum += u64::from(ready);
                        }
                        let _ = bq_sum;
                    }
                    let fill = 1.0 - (-f64::from(t) / 30.0).exp();
                    let level = match c.protocol {
                        ProtocolName::An => 0.15,
                        ProtocolName::AnT => 0.2 + 0.4 * f64::from(c.t_m_s) / 600.0,
                        ProtocolName::AnTk => {
                            0.18 + 0.35 * f64::from(c.t_m_s) / 600.0
                                - 0.1 * f64::from(c.k) / f64::from(n)
                        }
                    } * if name == "hd25" { 1.5 } else { 1.0 };
                    let distinct = f64::from(n) * (f64::from(n) - 1.0) * level * fill;
                    acc.observe_diversity(t, ci, distinct as u64);
                }
            }
            agg.add_run(&acc.finish()).unwrap();
        }
        all.extend(agg.tables());
    }
    all
}

fn out_dir() -> PathBuf {
    match std::env::var_os("METRICS_FIGURES_DIR") {
        Some(d) => PathBuf::from(d),
        None => std::env::temp_dir().join(format!("metrics-figures-{}", std::process::id())),
    }
}

#[test]
fn every_figure_renders_as_png_and_svg() {
    let t = synthetic_tables(60, 2);
    let dir = out_dir();
    host_sim::figures::draw_all(&dir, &t).unwrap();
    tables::write_csv(&dir, &t).unwrap();
    summary::write(&dir, &t).unwrap();
    let labels = [
        ("fig_diversity", "time [s]"),
        ("fig_isolines", "tau"),
        ("fig_latency", "T_c [s]"),
        ("fig_resilience", "T_r [s]"),
        ("fig_recovery_km", "episode duration [s]"),
    ];
    for (name, axis) in labels {
        let png = std::fs::read(dir.join(format!("{name}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{name}.png signature");
        assert_eq!(&png[12..16], b"IHDR");
        let width = u32::from_be_bytes(png[16..20].try_into().unwrap());
        let height = u32::from_be_bytes(png[20..24].try_into().unwrap());
        assert_eq!(width, 3 * 440, "{name}: three columns");
        assert!(height > 5 * 300, "{name}: five rows");
        assert!(
            png.len() > 20_000,
            "{name}.png is {} bytes: nearly blank",
            png.len()
        );
        let svg = std::fs::read_to_string(dir.join(format!("{name}.svg"))).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{name}.svg"
        );
        assert!(svg.contains(axis), "{name}.svg lacks the axis label {axis}");
        assert!(
            svg.contains("HD100, T_m = 600 s"),
            "{name}.svg lacks a panel caption"
        );
        assert!(svg.contains("AN_t^k k3"), "{name}.svg lacks the legend");
    }
    // The resilience scatter draws every fitted pair (a cloud per configuration), not one point each.
    let fitted = t.resilience.iter().filter(|r| r.t_r.is_some()).count();
    let configs: usize = t.scenarios.iter().map(|s| s.configs.len()).sum();
    assert!(
        fitted > 10 * configs,
        "the synthetic data fits {fitted} pairs"
    );
    let svg = std::fs::read_to_string(dir.join("fig_resilience.svg")).unwrap();
    assert!(
        svg.matches("<circle").count() >= fitted,
        "one circle per fitted pair at least"
    );
    assert!(svg.contains("median of the pairs"), "fig_resilience legend");
    if std::env::var_os("METRICS_FIGURES_DIR").is_none() {
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[test]
fn drawing_nothing_is_an_error_not_a_panic() {
    assert!(host_sim::figures::draw_all(&out_dir().join("empty"), &Tables::default()).is_err());
}
