//! Statistics written here (no statistics crate): mean, median, paired differences, Spearman rank
//! correlation, gamma function, Kaplan-Meier with right censoring, and the Weibull maximum-likelihood fit with
//! right censoring.
//!
//! Observations are weighted: `Observation { time, events, censored }` says how many episodes ended (recovered)
//! after `time` seconds and how many were still open when the run ended after being observed `time` seconds.

use std::collections::HashMap;
use std::hash::Hash;

use super::exp_lanes::exp_of_products;

/// Arithmetic mean; None for no values.
pub fn mean(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    let (mut s, mut n) = (0.0, 0usize);
    for x in values {
        s += x;
        n += 1;
    }
    (n > 0).then(|| s / n as f64)
}

/// Median of the values (mean of the two middle ones for an even count); None for no values or a NaN.
pub fn median(values: &[f64]) -> Option<f64> {
    if values.is_empty() || values.iter().any(|v| v.is_nan()) {
        return None;
    }
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mid = sorted.len() / 2;
    Some(if sorted.len() % 2 == 1 {
        sorted[mid]
    } else {
        0.5 * (sorted[mid - 1] + sorted[mid])
    })
}

/// Median of integers of up to 32 bits, exact: the two middle values are added as integers
/// before halving. The middle values are selected, not sorted for (the merge takes the median
/// of every cell's seconds).
pub fn median_of<T: Copy + Ord + Into<u32>>(values: &[T]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut order = values.to_vec();
    let mid = order.len() / 2;
    let (below, &mut upper, _) = order.select_nth_unstable(mid);
    let upper = u64::from(upper.into());
    Some(if values.len() % 2 == 1 {
        upper as f64
    } else {
        // The lower middle value: the largest of those at or below the upper one.
        let lower = below.iter().max().map_or(upper, |&v| u64::from(v.into()));
        (lower + upper) as f64 / 2.0
    })
}

/// `b[key] - a[key]` for every key of `a` that `b` has too, in `a`'s order (paired differences: the same
/// unit measured under two conditions).
pub fn paired_differences<K: Eq + Hash + Copy>(a: &[(K, f64)], b: &[(K, f64)]) -> Vec<f64> {
    let b: HashMap<K, f64> = b.iter().copied().collect();
    a.iter().filter_map(|(k, x)| Some(b.get(k)? - x)).collect()
}

/// Ranks 1..=n, ties given the average of their ranks.
fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            r[k] = avg;
        }
        i = j + 1;
    }
    r
}

/// Spearman correlation (Pearson on ranks); None for fewer than 3 points or no variation.
pub fn spearman(points: &[(f64, f64)]) -> Option<f64> {
    if points.len() < 3 {
        return None;
    }
    let rx = ranks(&points.iter().map(|p| p.0).collect::<Vec<_>>());
    let ry = ranks(&points.iter().map(|p| p.1).collect::<Vec<_>>());
    let (mx, my) = (mean(rx.iter().copied())?, mean(ry.iter().copied())?);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (x, y) in rx.iter().zip(&ry) {
        sxy += (x - mx) * (y - my);
        sxx += (x - mx) * (x - mx);
        syy += (y - my) * (y - my);
    }
    (sxx > 0.0 && syy > 0.0).then(|| sxy / (sxx * syy).sqrt())
}

/// Lanczos coefficients (g = 7, 9 terms): about 15 significant digits for positive arguments.
const LANCZOS_G: f64 = 7.0;
const LANCZOS: [f64; 9] = [
    0.999_999_999_999_809_9,
    676.520_368_121_885_1,
    -1_259.139_216_722_402_8,
    771.323_428_777_653_1,
    -176.615_029_162_140_6,
    12.507_343_278_686_905,
    -0.138_571_095_265_720_12,
    9.984_369_578_019_572e-6,
    1.505_632_735_149_311_6e-7,
];

/// Gamma function for real x (reflection below 0.5); NaN at the poles 0, -1, -2, ...
pub fn gamma(x: f64) -> f64 {
    if x <= 0.0 && x == x.floor() {
        return f64::NAN;
    }
    if x < 0.5 {
        return std::f64::consts::PI / (libm::sin(std::f64::consts::PI * x) * gamma(1.0 - x));
    }
    let x = x - 1.0;
    let mut a = LANCZOS[0];
    let t = x + LANCZOS_G + 0.5;
    for (i, &c) in LANCZOS.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    (2.0 * std::f64::consts::PI).sqrt() * libm::pow(t, x + 0.5) * libm::exp(-t) * a
}

/// Episodes of one duration: how many recovered, how many were right-censored.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    pub time: f64,
    pub events: u64,
    pub censored: u64,
}

/// One step of the Kaplan-Meier survival curve: S(t) just after `time`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurvivalStep {
    pub time: f64,
    pub at_risk: u64,
    pub events: u64,
    pub survival: f64,
}

/// Sorts by time and merges equal times.
fn normalised(observations: &[Observation]) -> Vec<Observation> {
    let mut obs: Vec<Observation> = observations
        .iter()
        .copied()
        .filter(|o| o.events + o.censored > 0 && o.time.is_finite())
        .collect();
    obs.sort_by(|a, b| a.time.total_cmp(&b.time));
    let mut merged: Vec<Observation> = Vec::with_capacity(obs.len());
    for o in obs {
        match merged.last_mut() {
            Some(last) if last.time == o.time => {
                last.events += o.events;
                last.censored += o.censored;
            }
            _ => merged.push(o),
        }
    }
    merged
}

/// Kaplan-Meier estimate of the survival function (probability an error episode lasts longer than t).
/// At a tied time, recoveries count before censorings (the usual convention). One step per time with events.
pub fn kaplan_meier(observations: &[Observation]) -> Vec<SurvivalStep> {
    let obs = normalised(observations);
    let mut at_risk: u64 = obs.iter().map(|o| o.events + o.censored).sum();
    let mut survival = 1.0;
    let mut steps = Vec::new();
    for o in obs {
        if o.events > 0 {
            survival *= 1.0 - o.events as f64 / at_risk as f64;
            steps.push(SurvivalStep {
                time: o.time,
                at_risk,
                events: o.events,
                survival,
            });
        }
        at_risk -= o.events + o.censored;
    }
    steps
}

/// A Weibull distribution, S(t) = exp(-(t / scale)^shape).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weibull {
    /// rho
    pub shape: f64,
    /// lambda
    pub scale: f64,
}

impl Weibull {
    /// lambda Gamma(1 + 1/rho)
    pub fn mean(&self) -> f64 {
        self.scale * gamma(1.0 + 1.0 / self.shape)
    }

    pub fn survival(&self, t: f64) -> f64 {
        libm::exp(-libm::pow(t / self.scale, self.shape))
    }
}

/// Maximum-likelihood Weibull fit with right censoring.
///
/// For a fixed shape rho the likelihood is maximised by lambda^rho = sum_all t^rho / D (D = recoveries), which
/// leaves the profile score 1/rho + mean_events(ln t) - sum_all t^rho ln t / sum_all t^rho = 0, strictly
/// decreasing in rho; it is solved by bisection on ln rho. Times are scaled by the largest one first, so no
/// power overflows. None when there are no recoveries, a non-positive time, or no spread in the times to fit
/// a shape to (the score stays positive up to rho = 1e4).
pub fn fit_weibull_censored(observations: &[Observation]) -> Option<Weibull> {
    let obs = normalised(observations);
    let events: u64 = obs.iter().map(|o| o.events).sum();
    if events == 0 || obs.iter().any(|o| o.time <= 0.0) {
        return None;
    }
    let t_max = obs.last()?.time;
    let scaled: Vec<(f64, f64, f64)> = obs
        .iter()
        .map(|o| {
            (
                libm::log(o.time / t_max),
                o.events as f64,
                (o.events + o.censored) as f64,
            )
        })
        .collect();
    let d = events as f64;
    let mean_log_event: f64 = scaled.iter().map(|&(l, e, _)| e * l).sum::<f64>() / d;
    let logs: Vec<f64> = scaled.iter().map(|&(l, _, _)| l).collect();
    let mut powers = Vec::with_capacity(logs.len());
    let mut score = |rho: f64| {
        // (t / t_max)^rho, libm's bits, several at a time.
        exp_of_products(rho, &logs, &mut powers);
        let (mut s0, mut s1) = (0.0, 0.0);
        for (&(l, _, w), &power) in scaled.iter().zip(&powers) {
            let p = w * power;
            s0 += p;
            s1 += p * l;
        }
        1.0 / rho + mean_log_event - s1 / s0
    };
    let (mut lo, mut hi) = (libm::log(1e-4), libm::log(1e4));
    if score(libm::exp(hi)) > 0.0 || score(libm::exp(lo)) < 0.0 {
        return None;
    }
    // Bisection until the interval cannot shrink any more (about 60 halvings of the 18.4-wide start).
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if score(libm::exp(mid)) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let rho = libm::exp(0.5 * (lo + hi));
    let s0: f64 = scaled.iter().map(|&(l, _, w)| w * libm::exp(rho * l)).sum();
    let scale = t_max * libm::pow(s0 / d, 1.0 / rho);
    Some(Weibull { shape: rho, scale })
}

/// Largest gap between the Kaplan-Meier curve and a fitted survival function, checked on both sides of
/// every KM step (the empirical check of the fit).
pub fn km_sup_distance(steps: &[SurvivalStep], fit: &Weibull) -> f64 {
    let mut before = 1.0;
    let mut worst: f64 = 0.0;
    for s in steps {
        let model = fit.survival(s.time);
        worst = worst
            .max((before - model).abs())
            .max((s.survival - model).abs());
        before = s.survival;
    }
    worst
}
