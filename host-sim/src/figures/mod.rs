//! The paper's four figures from the tables, as PNG and SVG, laid out as in the paper: one column per scenario
//! (LD25, HD25, HD100, then any custom scenario), one row per T_m ascending. AN is T_m independent and appears
//! in every row; AN_t and AN_t^k (k1 < k2 < k3 by rank of k) keep one colour each across all figures.
//!
//! Text uses a font compiled into the binary (Ubuntu Light from the `epaint_default_fonts` crate), so the figures
//! render the same on a machine without system fonts.

mod panels;

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::metrics::tables::ScenarioMeta;
use crate::metrics::{paper, ConfigId, MetricsError, ProtocolName, Tables};

/// The family name the figures ask plotters for; registered from the embedded font.
pub(crate) const FONT: &str = "sans-serif";

/// Panel size in pixels (panels widen when there are fewer columns than the minimum width needs).
const PANEL_W: u32 = 440;
const PANEL_H: u32 = 300;
/// A single-scenario figure is widened to this, so the header stays readable.
const MIN_WIDTH: u32 = 760;
const LEFT_PAD: i32 = 12;

/// Colour per series kind: AN, AN_t, AN_t^k k1, k2, k3 (colour-blind friendly, distinct in grey scale too).
const PALETTE: [RGBColor; 5] = [
    RGBColor(20, 20, 20),
    RGBColor(0, 114, 178),
    RGBColor(230, 159, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
];

pub(crate) fn register_font() -> Result<(), MetricsError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT)
            .is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(MetricsError::Plot(
            "the embedded font could not be loaded".into(),
        ))
    }
}

fn plot_err<E: std::fmt::Display>(e: E) -> MetricsError {
    MetricsError::Plot(e.to_string())
}

/// One series of a panel: which configuration, its colour and its legend name.
#[derive(Clone, Debug)]
pub(crate) struct SeriesKey {
    pub config: ConfigId,
    pub colour: RGBColor,
}

/// One panel: a scenario (column) at one T_m (row) with the configurations shown there.
pub(crate) struct Panel<'a> {
    pub meta: &'a ScenarioMeta,
    pub series: Vec<SeriesKey>,
    pub spacing: Spacing,
}

/// plotters' bitmap text rendering drops each glyph's left side bearing, so word gaps nearly vanish in PNGs;
/// bitmap text gets its spaces doubled. SVG text is laid out by the viewer and stays as written.
#[derive(Clone, Copy)]
pub(crate) struct Spacing {
    pub bitmap: bool,
}

impl Spacing {
    pub fn set(self, text: &str) -> String {
        if self.bitmap {
            text.replace(' ', "  ")
        } else {
            text.to_string()
        }
    }
}

/// The distinct k of a scenario's AN_t^k configurations, ascending (k1, k2, k3).
fn tk_ks(meta: &ScenarioMeta) -> Vec<u16> {
    let mut ks: Vec<u16> = meta
        .configs
        .iter()
        .filter(|c| c.protocol == ProtocolName::AnTk)
        .map(|c| c.k)
        .collect();
    ks.sort_unstable();
    ks.dedup();
    ks
}

/// Colour index of a configuration within its scenario: AN 0, AN_t 1, AN_t^k 2 + rank of k among the scenario's ks.
fn colour_index(meta: &ScenarioMeta, config: ConfigId) -> usize {
    match config.protocol {
        ProtocolName::An => 0,
        ProtocolName::AnT => 1,
        ProtocolName::AnTk => {
            2 + tk_ks(meta)
                .iter()
                .position(|&k| k == config.k)
                .unwrap_or(0)
                .min(2)
        }
    }
}

/// Columns in the paper's order (LD25, HD25, HD100), then custom scenarios in table order.
fn columns(tables: &Tables) -> Vec<&ScenarioMeta> {
    let mut cols: Vec<&ScenarioMeta> = tables.scenarios.iter().collect();
    cols.sort_by_key(|s| paper::figure_rank(&s.scenario));
    cols
}

/// Rows: every T_m > 0 of any scenario, ascending; a single row 0 if there is only AN.
fn rows(tables: &Tables) -> Vec<u32> {
    let mut t: Vec<u32> = tables
        .scenarios
        .iter()
        .flat_map(|s| s.configs.iter().map(|c| c.t_m_s))
        .filter(|&t| t > 0)
        .collect();
    t.sort_unstable();
    t.dedup();
    if t.is_empty() {
        t.push(0);
    }
    t
}

fn panel(meta: &ScenarioMeta, t_m_s: u32, spacing: Spacing) -> Panel<'_> {
    let mut series: Vec<(usize, SeriesKey)> = meta
        .configs
        .iter()
        .filter(|c| c.protocol == ProtocolName::An || c.t_m_s == t_m_s)
        .map(|&config| {
            let i = colour_index(meta, config);
            (
                i,
                SeriesKey {
                    config,
                    colour: PALETTE[i],
                },
            )
        })
        .collect();
    series.sort_by_key(|(i, s)| (*i, s.config.k));
    Panel {
        meta,
        series: series.into_iter().map(|(_, s)| s).collect(),
        spacing,
    }
}

/// Short name of a configuration inside a panel: AN, AN_t, k1, k2, k3.
pub(crate) fn series_name(panel: &Panel, config: ConfigId) -> String {
    match colour_index(panel.meta, config) {
        0 => "AN".into(),
        1 => "AN_t".into(),
        i => format!("k{}", i - 1),
    }
}

/// What a figure draws in one panel, for any backend.
pub(crate) trait PanelPainter {
    /// File name without extension.
    fn name(&self) -> &'static str;
    /// Title line of the figure.
    fn title(&self) -> &'static str;
    /// Extra legend entries after the protocol colours: (text, line style).
    fn legend_extra(&self) -> Vec<(&'static str, LegendMark)>;
    fn paint<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        panel: &Panel,
        caption: &str,
    ) -> Result<(), MetricsError>;
}

/// How a legend entry is drawn.
#[derive(Clone, Copy)]
pub(crate) enum LegendMark {
    Solid(RGBColor),
    Dashed(RGBColor),
    Dotted(RGBColor),
    /// A small translucent point (one data point of a cloud).
    Dot(RGBColor),
    /// A large outlined marker (a cloud's median).
    Marker(RGBColor),
}

/// Protocol legend entries; the k labels say what k1..k3 are for each N present.
fn protocol_legend(tables: &Tables) -> Vec<(String, RGBColor)> {
    let ks_text = |rank: usize| {
        let mut parts: Vec<String> = Vec::new();
        for meta in columns(tables) {
            if let Some(k) = tk_ks(meta).get(rank) {
                let s = format!("N={}: {k}", meta.n);
                if !parts.contains(&s) {
                    parts.push(s);
                }
            }
        }
        parts.join(", ")
    };
    let mut entries = vec![
        ("AN".to_string(), PALETTE[0]),
        ("AN_t".to_string(), PALETTE[1]),
    ];
    for rank in 0..3 {
        let ks = ks_text(rank);
        if !ks.is_empty() {
            entries.push((format!("AN_t^k k{} ({ks})", rank + 1), PALETTE[2 + rank]));
        }
    }
    entries
}

fn draw_mark<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    x: i32,
    y: i32,
    mark: LegendMark,
) -> Result<(), MetricsError> {
    let w = 34;
    match mark {
        LegendMark::Solid(c) => area.draw(&PathElement::new(
            vec![(x, y), (x + w, y)],
            c.stroke_width(3),
        )),
        LegendMark::Dashed(c) => {
            for s in (0..w).step_by(10) {
                area.draw(&PathElement::new(
                    vec![(x + s, y), (x + (s + 6).min(w), y)],
                    c.stroke_width(3),
                ))
                .map_err(plot_err)?;
            }
            Ok(())
        }
        LegendMark::Dot(c) => area.draw(&Circle::new((x + w / 2, y), 3, c.mix(0.45).filled())),
        LegendMark::Marker(c) => area
            .draw(&Circle::new((x + w / 2, y), 8, c.filled()))
            .and_then(|_| area.draw(&Circle::new((x + w / 2, y), 8, BLACK.stroke_width(2)))),
        LegendMark::Dotted(c) => {
            for s in (0..w).step_by(6) {
                area.draw(&PathElement::new(
                    vec![(x + s, y), (x + s + 2, y)],
                    c.stroke_width(2),
                ))
                .map_err(plot_err)?;
            }
            Ok(())
        }
    }
    .map_err(plot_err)
}

/// Where the header's text goes: the title wrapped to the width, then the legend entries, wrapped too.
struct HeaderLayout {
    title_lines: Vec<(String, i32)>,
    entries: Vec<(String, LegendMark, i32, i32)>,
    height: u32,
}

const TITLE_SIZE: u32 = 22;
const LEGEND_SIZE: u32 = 16;

fn text_width(text: &str, size: u32) -> Result<i32, MetricsError> {
    let (w, _) = (FONT, size).into_font().box_size(text).map_err(plot_err)?;
    Ok(w as i32)
}

fn header_layout<P: PanelPainter>(
    width: u32,
    tables: &Tables,
    painter: &P,
    spacing: Spacing,
) -> Result<HeaderLayout, MetricsError> {
    let usable = width as i32 - 2 * LEFT_PAD;
    let mut title_lines = Vec::new();
    let mut line = String::new();
    for word in painter.title().split(' ') {
        let candidate = if line.is_empty() {
            word.to_string()
        } else {
            format!("{line} {word}")
        };
        if text_width(&spacing.set(&candidate), TITLE_SIZE)? > usable && !line.is_empty() {
            title_lines.push(std::mem::replace(&mut line, word.to_string()));
        } else {
            line = candidate;
        }
    }
    title_lines.push(line);
    let title_lines: Vec<(String, i32)> = title_lines
        .into_iter()
        .enumerate()
        .map(|(i, l)| (spacing.set(&l), 6 + 28 * i as i32))
        .collect();

    let mut entries: Vec<(String, LegendMark)> = protocol_legend(tables)
        .into_iter()
        .map(|(s, c)| (s, LegendMark::Solid(c)))
        .collect();
    entries.extend(
        painter
            .legend_extra()
            .into_iter()
            .map(|(s, m)| (s.to_string(), m)),
    );
    let (mut x, mut y) = (LEFT_PAD, 6 + 28 * title_lines.len() as i32 + 14);
    let mut placed = Vec::new();
    for (label, mark) in entries {
        let label = spacing.set(&label);
        let needed = 34 + 6 + text_width(&label, LEGEND_SIZE)? + 22;
        if x + needed > width as i32 && x > LEFT_PAD {
            x = LEFT_PAD;
            y += 24;
        }
        placed.push((label, mark, x, y));
        x += needed;
    }
    Ok(HeaderLayout {
        title_lines,
        entries: placed,
        height: (y + 24) as u32,
    })
}

fn draw_header<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    layout: &HeaderLayout,
) -> Result<(), MetricsError> {
    let title = TextStyle::from((FONT, TITLE_SIZE).into_font()).color(&BLACK);
    let text = TextStyle::from((FONT, LEGEND_SIZE).into_font()).color(&BLACK);
    for (line, y) in &layout.title_lines {
        area.draw_text(line, &title, (LEFT_PAD, *y))
            .map_err(plot_err)?;
    }
    for (label, mark, x, y) in &layout.entries {
        draw_mark(area, *x, *y, *mark)?;
        area.draw_text(label, &text, (x + 40, y - 9))
            .map_err(plot_err)?;
    }
    Ok(())
}

fn draw_figure<DB: DrawingBackend, P: PanelPainter>(
    root: DrawingArea<DB, Shift>,
    tables: &Tables,
    painter: &P,
    header_layout: &HeaderLayout,
    spacing: Spacing,
) -> Result<(), MetricsError> {
    let cols = columns(tables);
    let rows = rows(tables);
    root.fill(&WHITE).map_err(plot_err)?;
    let (header, body) = root.split_vertically(header_layout.height);
    draw_header(&header, header_layout)?;
    // Each panel's caption names its scenario (column) and T_m (row).
    let cells = body.split_evenly((rows.len(), cols.len()));
    for (ri, &t_m) in rows.iter().enumerate() {
        for (ci, meta) in cols.iter().enumerate() {
            let p = panel(meta, t_m, spacing);
            let caption = if t_m == 0 {
                meta.scenario.to_uppercase()
            } else {
                format!("{}, T_m = {t_m} s", meta.scenario.to_uppercase())
            };
            painter.paint(&cells[ri * cols.len() + ci], &p, &spacing.set(&caption))?;
        }
    }
    root.present().map_err(plot_err)
}

fn render<P: PanelPainter>(dir: &Path, tables: &Tables, painter: &P) -> Result<(), MetricsError> {
    let cols = columns(tables).len().max(1) as u32;
    let rows = rows(tables).len() as u32;
    let width = (cols * PANEL_W).max(MIN_WIDTH);
    let png = dir.join(format!("{}.png", painter.name()));
    let svg = dir.join(format!("{}.svg", painter.name()));
    for bitmap in [true, false] {
        let spacing = Spacing { bitmap };
        let layout = header_layout(width, tables, painter, spacing)?;
        let size = (width, layout.height + rows * PANEL_H);
        if bitmap {
            let area = BitMapBackend::new(&png, size).into_drawing_area();
            draw_figure(area, tables, painter, &layout, spacing)?;
        } else {
            let area = SVGBackend::new(&svg, size).into_drawing_area();
            draw_figure(area, tables, painter, &layout, spacing)?;
        }
    }
    Ok(())
}

/// Draws fig_diversity, fig_isolines, fig_latency, fig_resilience and the check fig_recovery_km (.png and .svg)
/// into `dir`.
pub fn draw_all(dir: &Path, tables: &Tables) -> Result<(), MetricsError> {
    if tables.scenarios.is_empty() {
        return Err(MetricsError::Plot("no scenario to draw".into()));
    }
    register_font()?;
    std::fs::create_dir_all(dir)?;
    render(dir, tables, &panels::Diversity::new(tables))?;
    render(dir, tables, &panels::Isolines { tables })?;
    render(dir, tables, &panels::Latency::new(tables))?;
    render(dir, tables, &panels::Resilience::new(tables))?;
    render(dir, tables, &panels::RecoveryKm::new(tables))?;
    Ok(())
}
