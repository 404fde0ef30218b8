//! The statistics written in metrics::stats, against hand-computed cases and synthetic samples.

use host_sim::metrics::stats::{
    fit_weibull_censored, gamma, kaplan_meier, km_sup_distance, median, median_of, Observation,
    Weibull,
};

fn obs(time: f64, events: u64, censored: u64) -> Observation {
    Observation {
        time,
        events,
        censored,
    }
}

#[test]
fn kaplan_meier_matches_hand_computed_censored_case() {
    // Recoveries at 1, 3, 3, 5; censored at 2, 3, 4 (one censoring tied with recoveries at 3).
    // t=1: 7 at risk, S = 6/7. t=3: 5 at risk (2 recover, the tied censoring still at risk), S = 6/7 * 3/5.
    // t=5: 1 at risk, S = 0.
    let data = [
        obs(5.0, 1, 0),
        obs(1.0, 1, 0),
        obs(2.0, 0, 1),
        obs(3.0, 2, 0),
        obs(3.0, 0, 1),
        obs(4.0, 0, 1),
    ];
    let km = kaplan_meier(&data);
    let got: Vec<(f64, u64, u64)> = km.iter().map(|s| (s.time, s.at_risk, s.events)).collect();
    assert_eq!(got, vec![(1.0, 7, 1), (3.0, 5, 2), (5.0, 1, 1)]);
    let expect = [6.0 / 7.0, 18.0 / 35.0, 0.0];
    for (s, e) in km.iter().zip(expect) {
        assert!((s.survival - e).abs() < 1e-12, "{} vs {e}", s.survival);
    }
}

#[test]
fn kaplan_meier_without_censoring_is_the_empirical_survival() {
    let data = [obs(2.0, 1, 0), obs(4.0, 2, 0), obs(7.0, 1, 0)];
    let s: Vec<f64> = kaplan_meier(&data).iter().map(|s| s.survival).collect();
    assert_eq!(s.len(), 3);
    for (a, b) in s.iter().zip([0.75, 0.25, 0.0]) {
        assert!((a - b).abs() < 1e-12);
    }
}

#[test]
fn gamma_matches_known_values() {
    let pi = std::f64::consts::PI;
    let cases = [
        (1.0, 1.0),
        (2.0, 1.0),
        (5.0, 24.0),
        (0.5, pi.sqrt()),
        (1.5, pi.sqrt() / 2.0),
        (10.0, 362_880.0),
    ];
    for (x, g) in cases {
        assert!(
            (gamma(x) - g).abs() / g < 1e-12,
            "gamma({x}) = {} not {g}",
            gamma(x)
        );
    }
    // Reflection below 0.5: Gamma(-0.5) = -2 sqrt(pi).
    assert!((gamma(-0.5) + 2.0 * pi.sqrt()).abs() < 1e-11);
    assert!(gamma(0.0).is_nan() && gamma(-2.0).is_nan());
}

#[test]
fn weibull_mean_is_scale_times_gamma() {
    let cases = [
        (
            Weibull {
                shape: 1.0,
                scale: 10.0,
            },
            10.0,
        ), // exponential
        (
            Weibull {
                shape: 2.0,
                scale: 1.0,
            },
            std::f64::consts::PI.sqrt() / 2.0,
        ), // Rayleigh
        (
            Weibull {
                shape: 0.5,
                scale: 2.0,
            },
            4.0,
        ), // 2 Gamma(3)
        (
            Weibull {
                shape: 3.0,
                scale: 5.0,
            },
            5.0 * 0.892_979_511_569_249_2,
        ), // Gamma(4/3)
    ];
    for (w, mean) in cases {
        assert!(
            (w.mean() - mean).abs() < 1e-10,
            "{w:?}: {} vs {mean}",
            w.mean()
        );
    }
}

/// splitmix64, so the synthetic samples are fixed by a seed without a dependency.
struct SplitMix(u64);
impl SplitMix {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
}

/// n Weibull(shape, scale) durations, each censored at an independent uniform time in (0, max_censor).
fn censored_sample(
    seed: u64,
    n: usize,
    shape: f64,
    scale: f64,
    max_censor: f64,
) -> (Vec<Observation>, usize) {
    let mut rng = SplitMix(seed);
    let mut n_censored = 0;
    let data = (0..n)
        .map(|_| {
            let t = scale * (-rng.uniform().ln()).powf(1.0 / shape);
            let c = max_censor * rng.uniform();
            if t <= c {
                obs(t, 1, 0)
            } else {
                n_censored += 1;
                obs(c, 0, 1)
            }
        })
        .collect();
    (data, n_censored)
}

#[test]
fn censored_weibull_mle_recovers_shape_and_scale() {
    for (seed, shape, scale, max_censor) in [
        (1, 1.5, 100.0, 300.0),
        (2, 0.7, 30.0, 80.0),
        (3, 3.0, 12.0, 20.0),
    ] {
        let (data, n_censored) = censored_sample(seed, 20_000, shape, scale, max_censor);
        assert!(
            n_censored > 2_000,
            "the sample must really be censored ({n_censored})"
        );
        let fit = fit_weibull_censored(&data).expect("fit");
        assert!(
            (fit.shape / shape - 1.0).abs() < 0.03,
            "shape {} vs {shape}",
            fit.shape
        );
        assert!(
            (fit.scale / scale - 1.0).abs() < 0.03,
            "scale {} vs {scale}",
            fit.scale
        );
        // The KM curve of the same data stays close to the fitted survival.
        assert!(km_sup_distance(&kaplan_meier(&data), &fit) < 0.02);
    }
}

#[test]
fn ignoring_censoring_would_bias_the_scale() {
    // The same sample with censored durations treated as recoveries gives a clearly smaller scale: the fit
    // really uses the censoring flags.
    let (data, _) = censored_sample(7, 20_000, 1.5, 100.0, 150.0);
    let naive: Vec<Observation> = data
        .iter()
        .map(|o| obs(o.time, o.events + o.censored, 0))
        .collect();
    let fit = fit_weibull_censored(&data).unwrap();
    let naive_fit = fit_weibull_censored(&naive).unwrap();
    assert!((fit.scale / 100.0 - 1.0).abs() < 0.05);
    assert!(
        naive_fit.scale < 0.8 * fit.scale,
        "naive {} vs {}",
        naive_fit.scale,
        fit.scale
    );
}

#[test]
fn weibull_fit_refuses_degenerate_data() {
    assert_eq!(fit_weibull_censored(&[]), None);
    assert_eq!(
        fit_weibull_censored(&[obs(3.0, 0, 10)]),
        None,
        "no recovery"
    );
    assert_eq!(
        fit_weibull_censored(&[obs(3.0, 10, 0)]),
        None,
        "no spread: shape unbounded"
    );
    assert_eq!(
        fit_weibull_censored(&[obs(0.0, 1, 0), obs(2.0, 1, 0)]),
        None,
        "zero duration"
    );
}

#[test]
fn medians() {
    assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
    assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), Some(2.5));
    assert_eq!(median(&[]), None);
    assert_eq!(median_of(&[900u32, 1, 900]), Some(900.0));
    assert_eq!(median_of(&[900u16, 1, 7, 2]), Some(4.5));
    assert_eq!(median_of(&[u32::MAX, u32::MAX]), Some(f64::from(u32::MAX)));
    assert_eq!(median_of(&[10u32, 3, 4, 1]), Some(3.5));
    assert_eq!(median_of::<u16>(&[]), None);
}

/// `median_of` selects the middle values: for any count, odd or even, with many ties or
/// none, it gives the median of the sorted values.
#[test]
fn median_of_is_the_sorted_median() {
    let mut x = 0x853c_49e6_748f_ea9bu64;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    for round in 0..3_000u64 {
        let len = (next() % 40) as usize + 1 + if round % 100 == 0 { 900 } else { 0 };
        // Values from a narrow range (ties) or a wide one.
        let span = if round % 2 == 0 {
            5
        } else {
            u64::from(u32::MAX)
        };
        let values: Vec<u32> = (0..len).map(|_| (next() % span) as u32).collect();
        let mut sorted = values.clone();
        sorted.sort_unstable();
        let mid = len / 2;
        let want = if len % 2 == 1 {
            f64::from(sorted[mid])
        } else {
            (u64::from(sorted[mid - 1]) + u64::from(sorted[mid])) as f64 / 2.0
        };
        assert_eq!(median_of(&values), Some(want), "{values:?}");
        let narrow: Vec<u16> = values.iter().map(|&v| v as u16).collect();
        let mut sorted: Vec<u16> = narrow.clone();
        sorted.sort_unstable();
        let want = if len % 2 == 1 {
            f64::from(sorted[mid])
        } else {
            (f64::from(sorted[mid - 1]) + f64::from(sorted[mid])) / 2.0
        };
        assert_eq!(median_of(&narrow), Some(want), "{narrow:?}");
    }
}
