//! `host-sim scale`: how the cost of one run grows with the swarm, at constant density.
//!
//! Each N gets the HD100 density (100 robots in 1.1 m x 1.1 m walls, so the side is
//! 1.1 m x sqrt(N / 100)), HD100's buffer (B_M = 99) and its 21 configurations, and is observed
//! by the bank at every (configuration, G, tau), as in the sweep. Each N runs in a child process
//! of its own on one thread, so its peak memory (the kernel's `VmHWM`) is that N's alone, and
//! its cost is the child's CPU time (user + system), not the wall time a loaded machine stretches.
//! ARK fixes every robot as often as in HD100 whatever N is (see [`experiment`]), so every N
//! walks and talks for the same share of the run.
//! Robots from id 1023 on take ARK's wide frames (`qs_core::ark::wide_frame`, 16-bit ids and
//! 12-bit cells), so N goes to [`crate::experiment::MAX_ROBOTS`] (10,000: an 11 m arena).

use std::path::Path;
use std::process::Command;

use anyhow::{bail, Context, Result};
use plotters::prelude::*;

use crate::experiment::{paper_scenario, ExperimentFile};
use crate::sim::simulate;

/// One N's measurement.
#[derive(Clone, Copy, Debug)]
pub struct ScalePoint {
    pub robots: u16,
    pub duration_s: u32,
    /// CPU seconds of the run (user + system).
    pub cpu_s: f64,
    /// Peak resident memory of the process that ran it, MB.
    pub peak_mb: f64,
}

impl ScalePoint {
    /// Simulated robot-seconds per CPU second.
    pub fn robot_s_per_core_s(&self) -> f64 {
        f64::from(self.robots) * f64::from(self.duration_s) / self.cpu_s
    }
}

/// The experiment of one N (see the module doc).
pub fn experiment(robots: u16, duration_s: u32) -> Result<ExperimentFile> {
    let mut f = ExperimentFile::paper(&["hd100".to_string()])?;
    let mut s = paper_scenario("hd100").context("hd100")?;
    s.name = format!("n{robots}");
    s.robots = robots;
    s.width_m *= (f64::from(robots) / 100.0).sqrt();
    s.buffer_max = Some(99);
    s.protocols = Some(crate::experiment::paper_protocols(100));
    f.scenarios = vec![s];
    f.runs = 1;
    f.duration_s = duration_s;
    // ARK's period stays HD100's (max(1 s, 100 x 0.05 / 3 s) = 1.67 s) at every N: with the
    // authors' N x 0.05 / 3 s a 10,000-robot swarm would get its first fix after 500 s and
    // spend a 300 s run standing still, which measures nothing.
    f.ark_slot_s = 0.05 / 3.0 * 100.0 / f64::from(robots);
    Ok(f)
}

fn cpu_seconds() -> f64 {
    // SAFETY: getrusage writes one rusage struct into the zeroed value it is given.
    let usage = unsafe {
        let mut u: libc::rusage = std::mem::zeroed();
        libc::getrusage(libc::RUSAGE_SELF, &mut u);
        u
    };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(usage.ru_utime) + tv(usage.ru_stime)
}

fn peak_mb() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// Runs one N in this process (the child's side) and prints `robots duration cpu_s peak_mb`.
pub fn run_one(robots: u16, duration_s: u32) -> Result<()> {
    let exp = experiment(robots, duration_s)?.resolve()?;
    let before = cpu_seconds();
    simulate(&exp, &exp.scenarios[0], 0)?;
    let cpu = cpu_seconds() - before;
    println!("{robots} {duration_s} {cpu:.4} {:.1}", peak_mb());
    Ok(())
}

/// Runs every N in a child process of `exe`, writes `scale.csv` and `fig_scale.png|svg` into
/// `out`, and returns the points.
pub fn run(exe: &Path, robots: &[u16], duration_s: u32, out: &Path) -> Result<Vec<ScalePoint>> {
    std::fs::create_dir_all(out)?;
    let mut points = Vec::new();
    for &n in robots {
        let o = Command::new(exe)
            .args([
                "scale",
                "--one",
                &n.to_string(),
                "--duration",
                &duration_s.to_string(),
            ])
            .output()
            .with_context(|| format!("starting {}", exe.display()))?;
        let text = String::from_utf8_lossy(&o.stdout);
        let fields: Vec<f64> = text
            .split_whitespace()
            .filter_map(|v| v.parse().ok())
            .collect();
        if !o.status.success() || fields.len() != 4 {
            bail!("N = {n}: {}{}", text, String::from_utf8_lossy(&o.stderr));
        }
        let p = ScalePoint {
            robots: n,
            duration_s,
            cpu_s: fields[2],
            peak_mb: fields[3],
        };
        eprintln!(
            "N = {n:5}: {:.0} robot-s per core-s ({:.2} CPU s for {duration_s} s), peak {:.1} MB",
            p.robot_s_per_core_s(),
            p.cpu_s,
            p.peak_mb
        );
        points.push(p);
    }
    let mut csv = String::from("robots,duration_s,cpu_s,robot_s_per_core_s,peak_mb\n");
    for p in &points {
        csv += &format!(
            "{},{},{:.4},{:.0},{:.1}\n",
            p.robots,
            p.duration_s,
            p.cpu_s,
            p.robot_s_per_core_s(),
            p.peak_mb
        );
    }
    std::fs::write(out.join("scale.csv"), csv)?;
    draw(out, &points)?;
    Ok(points)
}

fn draw(out: &Path, points: &[ScalePoint]) -> Result<()> {
    crate::figures::register_font().map_err(|e| anyhow::anyhow!("{e}"))?;
    let size = (900, 380);
    let png = out.join("fig_scale.png");
    let svg = out.join("fig_scale.svg");
    draw_on(BitMapBackend::new(&png, size).into_drawing_area(), points)?;
    draw_on(SVGBackend::new(&svg, size).into_drawing_area(), points)?;
    Ok(())
}

/// A panel's title and the value it draws.
type Panel = (&'static str, fn(&ScalePoint) -> f64);

fn draw_on<DB: DrawingBackend>(
    area: DrawingArea<DB, plotters::coord::Shift>,
    points: &[ScalePoint],
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("drawing: {e:?}");
    area.fill(&WHITE).map_err(e)?;
    let panels = area.split_evenly((1, 2));
    let n_max = points
        .iter()
        .map(|p| f64::from(p.robots))
        .fold(100.0, f64::max)
        * 1.5;
    let series: [Panel; 2] = [
        (
            "robot-seconds per core-second",
            ScalePoint::robot_s_per_core_s,
        ),
        ("peak memory of the run, MB", |p| p.peak_mb),
    ];
    for (panel, (title, value)) in panels.iter().zip(series.iter()) {
        let y_max = points.iter().map(value).fold(1.0, f64::max) * 1.15;
        let mut chart = ChartBuilder::on(panel)
            .caption(*title, (crate::figures::FONT, 16))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d((15.0..n_max).log_scale(), 0.0..y_max)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("robots N (constant density)")
            .label_style((crate::figures::FONT, 12))
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.0}"))
            .draw()
            .map_err(e)?;
        let pts: Vec<(f64, f64)> = points
            .iter()
            .map(|p| (f64::from(p.robots), value(p)))
            .collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), &BLUE))
            .map_err(e)?;
        chart
            .draw_series(
                pts.iter()
                    .map(|&(x, y)| Circle::new((x, y), 4, BLUE.filled())),
            )
            .map_err(e)?;
    }
    area.present().map_err(e)?;
    Ok(())
}
