//! What each figure draws in one panel.

use std::collections::HashMap;
use std::ops::Range;

use plotters::coord::combinators::BindKeyPoints;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::{plot_err, series_name, LegendMark, Panel, PanelPainter, Spacing, FONT};
use crate::metrics::{resilience, MetricsError, Tables};

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

const GREY: RGBColor = RGBColor(120, 120, 120);

/// Tick label formats.
type Fmt = fn(&f64) -> String;
fn whole(v: &f64) -> String {
    format!("{v:.0}")
}
fn two(v: &f64) -> String {
    format!("{v:.2}")
}
fn one(v: &f64) -> String {
    format!("{v:.1}")
}
/// For E_r, whose scale depends on the data: as many decimals as the magnitude needs.
fn adaptive(v: &f64) -> String {
    let a = v.abs();
    if a == 0.0 || a >= 10.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.1}")
    } else if a >= 0.01 {
        format!("{v:.2}")
    } else {
        format!("{v:.1e}")
    }
}

/// The 1-2-5 values of each decade within [lo, hi]: tick labels for a log axis (plotters' own labels only the
/// powers of ten on a short range).
fn one_two_five(lo: f64, hi: f64) -> Vec<f64> {
    let mut out = Vec::new();
    let mut decade = 10f64.powi(libm::floor(libm::log10(lo.max(1e-9))) as i32);
    while decade <= hi {
        for m in [1.0, 2.0, 5.0] {
            let v = m * decade;
            if v >= lo && v <= hi {
                out.push(v);
            }
        }
        decade *= 10.0;
    }
    out
}

/// A panel's axes: caption, ranges, labelled axes with units, light grid.
fn chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    spacing: Spacing,
    caption: &str,
    x: Range<f64>,
    y: Range<f64>,
    (x_desc, x_fmt): (&str, Fmt),
    (y_desc, y_fmt): (&str, Fmt),
) -> Result<Chart<'a, DB>, MetricsError> {
    let mut c = ChartBuilder::on(area)
        .caption(caption, (FONT, 17))
        .margin_top(4)
        .margin_left(6)
        .margin_right(14)
        .margin_bottom(4)
        .x_label_area_size(42)
        .y_label_area_size(58)
        .build_cartesian_2d(x, y)
        .map_err(plot_err)?;
    c.configure_mesh()
        .x_desc(spacing.set(x_desc))
        .y_desc(spacing.set(y_desc))
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
        .map_err(plot_err)?;
    Ok(c)
}

/// Splits optional points into runs of consecutive present values (a missing value breaks the line).
fn segments(points: impl IntoIterator<Item = (f64, Option<f64>)>) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for (x, y) in points {
        match y {
            Some(y) => out.last_mut().unwrap().push((x, y)),
            None if !out.last().unwrap().is_empty() => out.push(Vec::new()),
            None => {}
        }
    }
    out.retain(|s| !s.is_empty());
    out
}

fn solid<DB: DrawingBackend>(
    c: &mut Chart<DB>,
    pts: Vec<(f64, f64)>,
    colour: RGBColor,
    width: u32,
) -> Result<(), MetricsError> {
    if pts.len() == 1 {
        c.draw_series(std::iter::once(Circle::new(pts[0], 3, colour.filled())))
            .map_err(plot_err)?;
    } else {
        c.draw_series(LineSeries::new(pts, colour.stroke_width(width)))
            .map_err(plot_err)?;
    }
    Ok(())
}

fn dashed<DB: DrawingBackend>(
    c: &mut Chart<DB>,
    pts: Vec<(f64, f64)>,
    colour: RGBColor,
    dash: i32,
    gap: i32,
    width: u32,
) -> Result<(), MetricsError> {
    if pts.len() == 1 {
        c.draw_series(std::iter::once(Circle::new(
            pts[0],
            3,
            colour.stroke_width(1),
        )))
        .map_err(plot_err)?;
    } else {
        c.draw_series(DashedLineSeries::new(
            pts,
            dash,
            gap,
            colour.stroke_width(width),
        ))
        .map_err(plot_err)?;
    }
    Ok(())
}

/// Largest value per scenario, for axis ranges shared down a column.
fn max_per_scenario<'a>(values: impl Iterator<Item = (&'a str, f64)>) -> HashMap<String, f64> {
    let mut m: HashMap<String, f64> = HashMap::new();
    for (s, v) in values.filter(|(_, v)| v.is_finite()) {
        let e = m.entry(s.to_string()).or_insert(0.0);
        *e = e.max(v);
    }
    m
}

/// Fig. 1: M / (N - 1) against time, with the reference B_m / (N - 1).
pub(crate) struct Diversity<'t> {
    tables: &'t Tables,
    y_max: HashMap<String, f64>,
}

impl<'t> Diversity<'t> {
    pub fn new(t: &'t Tables) -> Self {
        let mut y_max =
            max_per_scenario(t.diversity.iter().map(|r| (r.scenario.as_str(), r.m_frac)));
        for s in &t.scenarios {
            let reference = f64::from(s.min_messages) / (f64::from(s.n) - 1.0);
            let e = y_max.entry(s.scenario.clone()).or_insert(0.0);
            *e = (e.max(reference) * 1.12).clamp(0.05, 1.05);
        }
        Diversity { tables: t, y_max }
    }
}

impl PanelPainter for Diversity<'_> {
    fn name(&self) -> &'static str {
        "fig_diversity"
    }
    fn title(&self) -> &'static str {
        "Message diversity M / (N - 1): distinct senders among unmasked buffer entries, mean over robots and runs"
    }
    fn legend_extra(&self) -> Vec<(&'static str, LegendMark)> {
        vec![("B_m / (N - 1)", LegendMark::Dashed(GREY))]
    }
    fn paint<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        p: &Panel,
        caption: &str,
    ) -> Result<(), MetricsError> {
        let m = p.meta;
        let y_max = self.y_max.get(&m.scenario).copied().unwrap_or(1.0);
        let mut c = chart(
            area,
            p.spacing,
            caption,
            0.0..f64::from(m.duration_s),
            0.0..y_max,
            ("time [s]", whole),
            ("M / (N - 1)", one),
        )?;
        let reference = f64::from(m.min_messages) / (f64::from(m.n) - 1.0);
        dashed(
            &mut c,
            vec![(0.0, reference), (f64::from(m.duration_s), reference)],
            GREY,
            8,
            6,
            2,
        )?;
        for s in &p.series {
            let pts: Vec<(f64, f64)> = self
                .tables
                .diversity
                .iter()
                .filter(|r| r.scenario == m.scenario && r.config == s.config)
                .map(|r| (f64::from(r.time_s), r.m_frac))
                .collect();
            solid(&mut c, pts, s.colour, 2)?;
        }
        Ok(())
    }
}

/// Fig. 2: isolines Q = 0.8 (solid) and Q = 0.2 (dashed) in the (tau, G) plane, with the diagonal.
pub(crate) struct Isolines<'t> {
    pub tables: &'t Tables,
}

impl PanelPainter for Isolines<'_> {
    fn name(&self) -> &'static str {
        "fig_isolines"
    }
    fn title(&self) -> &'static str {
        "Isolines of the quorum map: Q = 0.8 (detection) and Q = 0.2 (rejection); ideal is G = tau"
    }
    fn legend_extra(&self) -> Vec<(&'static str, LegendMark)> {
        vec![
            ("Q = 0.8", LegendMark::Solid(GREY)),
            ("Q = 0.2", LegendMark::Dashed(GREY)),
            ("G = tau", LegendMark::Dotted(GREY)),
        ]
    }
    fn paint<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        p: &Panel,
        caption: &str,
    ) -> Result<(), MetricsError> {
        let mut c = chart(
            area,
            p.spacing,
            caption,
            0.5..1.0,
            0.5..1.0,
            ("tau", two),
            ("G", two),
        )?;
        dashed(&mut c, vec![(0.5, 0.5), (1.0, 1.0)], GREY, 3, 4, 1)?;
        for s in &p.series {
            let rows: Vec<_> = self
                .tables
                .isolines
                .iter()
                .filter(|r| r.scenario == p.meta.scenario && r.config == s.config)
                .collect();
            for seg in segments(
                rows.iter()
                    .map(|r| (f64::from(r.tau_pct) / 100.0, r.g_detect)),
            ) {
                solid(&mut c, seg, s.colour, 2)?;
            }
            for seg in segments(
                rows.iter()
                    .map(|r| (f64::from(r.tau_pct) / 100.0, r.g_reject)),
            ) {
                dashed(&mut c, seg, s.colour, 7, 5, 2)?;
            }
        }
        Ok(())
    }
}

/// Fig. 3: median latency T_c against tau (at the G chosen per tau).
pub(crate) struct Latency<'t> {
    tables: &'t Tables,
    y_max: HashMap<String, f64>,
}

impl<'t> Latency<'t> {
    pub fn new(tables: &'t Tables) -> Self {
        let mut y_max = max_per_scenario(
            tables
                .latency
                .iter()
                .filter_map(|r| Some((r.scenario.as_str(), r.t_c?))),
        );
        for s in &tables.scenarios {
            let e = y_max.entry(s.scenario.clone()).or_insert(0.0);
            *e = (*e * 1.1).max(10.0).min(f64::from(s.duration_s) * 1.05);
        }
        Latency { tables, y_max }
    }
}

impl PanelPainter for Latency<'_> {
    fn name(&self) -> &'static str {
        "fig_latency"
    }
    fn title(&self) -> &'static str {
        "Median latency T_c (first second with >= 0.8 N robots detecting), smallest G with G - tau >= 0.1 and Q >= 0.8"
    }
    fn legend_extra(&self) -> Vec<(&'static str, LegendMark)> {
        Vec::new()
    }
    fn paint<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        p: &Panel,
        caption: &str,
    ) -> Result<(), MetricsError> {
        let y_max = self.y_max.get(&p.meta.scenario).copied().unwrap_or(900.0);
        let mut c = chart(
            area,
            p.spacing,
            caption,
            0.5..0.9,
            0.0..y_max,
            ("tau", two),
            ("T_c [s]", whole),
        )?;
        for s in &p.series {
            let pts = self
                .tables
                .latency
                .iter()
                .filter(|r| r.scenario == p.meta.scenario && r.config == s.config)
                .map(|r| (f64::from(r.tau_pct) / 100.0, r.t_c));
            for seg in segments(pts) {
                c.draw_series(seg.iter().map(|&pt| Circle::new(pt, 2, s.colour.filled())))
                    .map_err(plot_err)?;
                solid(&mut c, seg, s.colour, 2)?;
            }
        }
        Ok(())
    }
}

/// Fig. 4: error rate E_r against recovery time T_r (log scale, as the paper's scatter): each configuration is
/// the cloud of its fitted (G, tau) pairs, with a large marker at the cloud's median (median E_r, median T_r).
pub(crate) struct Resilience<'t> {
    tables: &'t Tables,
    x_max: HashMap<String, f64>,
    /// Smallest and largest fitted T_r per scenario.
    y_range: HashMap<String, (f64, f64)>,
}

impl<'t> Resilience<'t> {
    pub fn new(tables: &'t Tables) -> Self {
        let fitted = || {
            tables
                .resilience
                .iter()
                .filter_map(|r| Some((r.scenario.as_str(), r.e_r, r.t_r?)))
                .filter(|&(_, _, t)| t.is_finite() && t > 0.0)
        };
        let x_max = max_per_scenario(fitted().map(|(s, e, _)| (s, e)))
            .into_iter()
            .map(|(k, v)| (k, (v * 1.1).max(1e-3)))
            .collect();
        let mut y_range: HashMap<String, (f64, f64)> = HashMap::new();
        for (s, _, t) in fitted() {
            let e = y_range.entry(s.to_string()).or_insert((t, t));
            *e = (e.0.min(t), e.1.max(t));
        }
        for e in y_range.values_mut() {
            // At least a factor 10 shown, padded on both sides of the log axis.
            let mid = (e.0 * e.1).sqrt();
            let half = (e.1 / e.0).sqrt().max(10f64.sqrt()) * 1.3;
            *e = (mid / half, mid * half);
        }
        Resilience {
            tables,
            x_max,
            y_range,
        }
    }
}

impl PanelPainter for Resilience<'_> {
    fn name(&self) -> &'static str {
        "fig_resilience"
    }
    fn title(&self) -> &'static str {
        "Resilience on |G - tau| <= 0.05: error rate E_r against mean recovery time T_r (censored Weibull fit), one point per fitted (G, tau) pair, large marker at the median"
    }
    fn legend_extra(&self) -> Vec<(&'static str, LegendMark)> {
        vec![
            ("one (G, tau) pair", LegendMark::Dot(GREY)),
            ("median of the pairs", LegendMark::Marker(GREY)),
        ]
    }
    fn paint<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        p: &Panel,
        caption: &str,
    ) -> Result<(), MetricsError> {
        let sc = &p.meta.scenario;
        let x_max = self.x_max.get(sc).copied().unwrap_or(1.0);
        let (y_lo, y_hi) = self.y_range.get(sc).copied().unwrap_or((1.0, 100.0));
        let mut c = ChartBuilder::on(area)
            .caption(caption, (FONT, 17))
            .margin_top(4)
            .margin_left(6)
            .margin_right(14)
            .margin_bottom(4)
            .x_label_area_size(42)
            .y_label_area_size(58)
            .build_cartesian_2d(
                0.0..x_max,
                (y_lo..y_hi)
                    .log_scale()
                    .with_key_points(one_two_five(y_lo, y_hi)),
            )
            .map_err(plot_err)?;
        c.configure_mesh()
            .x_desc(p.spacing.set("E_r [episodes per robot and run, per pair]"))
            .y_desc(p.spacing.set("T_r [s]"))
            .x_labels(6)
            .y_labels(12)
            .x_label_formatter(&adaptive)
            .y_label_formatter(&adaptive)
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()
            .map_err(plot_err)?;
        let mut unfitted = Vec::new();
        let mut medians = Vec::new();
        for s in &p.series {
            let rows: Vec<_> = self.tables.resilience_of(sc, s.config).collect();
            let points: Vec<(f64, f64)> = rows
                .iter()
                .filter_map(|r| Some((r.e_r, r.t_r?)))
                .filter(|&(_, t)| t > 0.0)
                .collect();
            if points.is_empty() {
                unfitted.push(series_name(p, s.config));
                continue;
            }
            c.draw_series(
                points
                    .iter()
                    .map(|&pt| Circle::new(pt, 3, s.colour.mix(0.45).filled())),
            )
            .map_err(plot_err)?;
            let cloud = resilience::cloud(rows.iter().copied());
            if let (Some(e), Some(t)) = (cloud.e_r_fitted, cloud.t_r_fitted) {
                medians.push(((e, t), s.colour));
            }
        }
        // Medians last, so no cloud hides them.
        for (pt, colour) in medians {
            c.draw_series([
                Circle::new(pt, 8, colour.filled()),
                Circle::new(pt, 8, BLACK.stroke_width(2)),
            ])
            .map_err(plot_err)?;
        }
        if !unfitted.is_empty() {
            let note = p.spacing.set(&format!(
                "no pair fitted (< {} episodes): {}",
                resilience::MIN_EPISODES_FOR_FIT,
                unfitted.join(", ")
            ));
            let style = TextStyle::from((FONT, 13).into_font()).color(&GREY);
            let (w, _) = area.dim_in_pixel();
            let (tw, _) = area.estimate_text_size(&note, &style).map_err(plot_err)?;
            area.draw_text(&note, &style, ((w as i32 - tw as i32 - 16).max(60), 28))
                .map_err(plot_err)?;
        }
        Ok(())
    }
}

/// The empirical check of T_r: for each configuration's check pair (its fitted (G, tau) pair with most
/// episodes), the Kaplan-Meier survival of the error episodes (solid steps) against the fitted Weibull (dashed).
pub(crate) struct RecoveryKm<'t> {
    tables: &'t Tables,
    x_max: HashMap<String, f64>,
}

impl<'t> RecoveryKm<'t> {
    pub fn new(tables: &'t Tables) -> Self {
        // Show durations up to where every curve of the scenario has fallen below 2 %.
        let mut x_max = max_per_scenario(tables.km_check_pairs().into_iter().filter_map(|r| {
            let last = r.km.iter().find(|s| s.survival < 0.02).or(r.km.last())?;
            Some((r.scenario.as_str(), last.time))
        }));
        for s in &tables.scenarios {
            let e = x_max.entry(s.scenario.clone()).or_insert(1.0);
            *e = e.clamp(5.0, f64::from(s.duration_s) + 1.0);
        }
        RecoveryKm { tables, x_max }
    }
}

impl PanelPainter for RecoveryKm<'_> {
    fn name(&self) -> &'static str {
        "fig_recovery_km"
    }
    fn title(&self) -> &'static str {
        "Error episodes of each configuration's check pair (its fitted (G, tau) with most episodes): Kaplan-Meier survival (solid) against the fitted Weibull (dashed)"
    }
    fn legend_extra(&self) -> Vec<(&'static str, LegendMark)> {
        vec![
            ("Kaplan-Meier", LegendMark::Solid(GREY)),
            ("Weibull fit", LegendMark::Dashed(GREY)),
        ]
    }
    fn paint<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        p: &Panel,
        caption: &str,
    ) -> Result<(), MetricsError> {
        let sc = &p.meta.scenario;
        let x_max = self
            .x_max
            .get(sc)
            .copied()
            .unwrap_or(f64::from(p.meta.duration_s));
        let mut c = chart(
            area,
            p.spacing,
            caption,
            0.0..x_max,
            0.0..1.0,
            ("episode duration [s]", whole),
            ("P(episode longer)", one),
        )?;
        for s in &p.series {
            let Some(row) = resilience::check_pair(self.tables.resilience_of(sc, s.config)) else {
                continue;
            };
            let mut steps = vec![(0.0, 1.0)];
            let mut before = 1.0;
            for st in row.km.iter().take_while(|st| st.time <= x_max) {
                steps.push((st.time, before));
                steps.push((st.time, st.survival));
                before = st.survival;
            }
            steps.push((x_max, before));
            solid(&mut c, steps, s.colour, 2)?;
            if let Some(w) = row.weibull {
                let curve: Vec<(f64, f64)> = (0..=200)
                    .map(|i| {
                        let t = x_max * f64::from(i) / 200.0;
                        (t, w.survival(t))
                    })
                    .collect();
                dashed(&mut c, curve, s.colour, 6, 4, 2)?;
            }
        }
        Ok(())
    }
}
