//! The experiment runner: every (scenario, run) in parallel, each finished run written
//! atomically, then the runs merged in run order into the tables and figures.
//!
//! Layout of an output directory:
//! - `experiment.toml`: the experiment, every default filled in; `--resume` refuses a
//!   directory holding another experiment.
//! - `runs/<scenario>/run-NNNNN.qsrun`: one file per finished run ([`crate::runfile`]).
//! - the tables, figures, summary and `manifest.json` the metrics module writes. The manifest
//!   records the wall time, so it is the one output that differs between two sweeps.
//!
//! A run's content depends on (experiment, scenario, run index) only, and the merge reads
//! runs in index order, so the output bytes are the same for any `--jobs` and for an
//! interrupted-and-resumed sweep.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;

use crate::experiment::{Experiment, ExperimentFile};
use crate::metrics::{tables, Aggregate, Tables};
use crate::runfile;
use crate::sim::{simulate_traced, RunStats};
use crate::trace::TraceRecorder;

/// How to run a sweep.
#[derive(Clone, Debug)]
pub struct SweepOptions {
    /// Output directory.
    pub out: PathBuf,
    /// Worker threads (0 = one per core).
    pub jobs: usize,
    /// Keep finished runs in `out` and simulate only the missing ones.
    pub resume: bool,
    /// Draw a progress bar on stderr.
    pub progress: bool,
    /// Stop after this many newly simulated runs, without merging (tests of interruption).
    pub stop_after: Option<usize>,
    /// Skip the figures (tables and summary are still written).
    pub skip_figures: bool,
    /// Robots whose behaviour inputs are recorded in every simulated run, into
    /// `OUT/traces/<scenario>/run-NNNNN/robot-<i>.qst` (see [`crate::trace`]).
    pub trace: Vec<u16>,
}

/// What a sweep did.
#[derive(Clone, Debug, Default)]
pub struct SweepReport {
    /// Runs simulated by this call.
    pub simulated: usize,
    /// Runs found finished in the directory.
    pub reused: usize,
    /// Whether every run is finished and the outputs were written.
    pub complete: bool,
    /// Wall time of the simulation phase, seconds.
    pub simulate_s: f64,
    /// Wall time of merging and writing outputs, seconds.
    pub merge_s: f64,
    /// Channel counters summed over the simulated runs.
    pub stats: RunStats,
}

/// How the run's random streams are derived, for the manifest.
#[derive(serde::Serialize)]
struct SeedDerivation {
    master: u64,
    stream: &'static str,
}

/// Path of one run's file.
pub fn run_path(out: &Path, scenario: &str, run: u32) -> PathBuf {
    out.join("runs").join(scenario).join(format!("run-{run:05}.qsrun"))
}

fn manifest(file: &ExperimentFile) -> Result<String> {
    toml::to_string(file).context("serialising the experiment")
}

/// Runs (or resumes) the experiment into `opts.out`.
pub fn sweep(exp: &Experiment, opts: &SweepOptions) -> Result<SweepReport> {
    let out = &opts.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let manifest_path = out.join("experiment.toml");
    let text = manifest(&exp.file)?;
    if manifest_path.exists() {
        let old = std::fs::read_to_string(&manifest_path)?;
        if old != text {
            bail!("{} holds a different experiment ({}); choose another --out", out.display(), manifest_path.display());
        }
        if !opts.resume {
            bail!("{} already holds this experiment; pass --resume to continue it or choose another --out", out.display());
        }
    } else {
        runfile::write_atomic(&manifest_path, text.as_bytes())?;
    }
    for s in &exp.scenarios {
        std::fs::create_dir_all(out.join("runs").join(&s.shape.scenario))?;
    }

    // Every (scenario, run), the largest swarms first so the longest runs start early.
    let mut tasks: Vec<(usize, u32)> = Vec::new();
    let mut order: Vec<usize> = (0..exp.scenarios.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(exp.scenarios[i].shape.n));
    for &si in &order {
        for run in 0..exp.file.runs {
            tasks.push((si, run));
        }
    }
    let jobs = if opts.jobs == 0 { std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1) } else { opts.jobs };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs).build()?;
    // A finished run is one whose file reads back intact.
    let done: Vec<bool> = pool.install(|| {
        tasks
            .par_iter()
            .map(|&(si, run)| {
                let p = run_path(out, &exp.scenarios[si].shape.scenario, run);
                p.exists() && runfile::read(&p).is_ok()
            })
            .collect()
    });
    let todo: Vec<(usize, u32)> = tasks.iter().zip(&done).filter(|(_, &d)| !d).map(|(t, _)| *t).collect();
    let mut report = SweepReport { reused: tasks.len() - todo.len(), ..Default::default() };

    let bar = if opts.progress { ProgressBar::new(todo.len() as u64) } else { ProgressBar::with_draw_target(Some(todo.len() as u64), ProgressDrawTarget::hidden()) };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} runs  ETA {eta_precise}  {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let started = AtomicUsize::new(0);
    let t0 = Instant::now();
    let results: Vec<Result<Option<RunStats>>> = pool.install(|| {
        todo.par_iter()
            .map(|&(si, run)| {
                if let Some(limit) = opts.stop_after {
                    if started.fetch_add(1, Ordering::SeqCst) >= limit {
                        return Ok(None);
                    }
                }
                let sc = &exp.scenarios[si];
                let mut traces = TraceRecorder::new(sc.shape.n as usize, &opts.trace);
                let (result, stats) =
                    simulate_traced(exp, sc, run, &mut traces).with_context(|| format!("{} run {run}", sc.shape.scenario))?;
                if !traces.is_empty() {
                    // Before the run file: a finished run always has its traces.
                    let dir = out.join("traces").join(&sc.shape.scenario).join(format!("run-{run:05}"));
                    traces.write(&dir).with_context(|| format!("writing traces into {}", dir.display()))?;
                }
                let path = run_path(out, &sc.shape.scenario, run);
                runfile::write_atomic(&path, &runfile::encode(&result)).with_context(|| format!("writing {}", path.display()))?;
                bar.inc(1);
                Ok(Some(stats))
            })
            .collect()
    });
    bar.finish_and_clear();
    report.simulate_s = t0.elapsed().as_secs_f64();
    for r in results {
        if let Some(s) = r? {
            report.simulated += 1;
            report.stats.frames_sent += s.frames_sent;
            report.stats.receptions += s.receptions;
            report.stats.busy += s.busy;
            report.stats.fixes += s.fixes;
        }
    }
    if report.simulated + report.reused < tasks.len() {
        return Ok(report);
    }
    let t1 = Instant::now();
    let tables = merge(exp, out)?;
    tables::write_csv(out, &tables)?;
    crate::metrics::summary::write(out, &tables)?;
    if !opts.skip_figures {
        crate::figures::draw_all(out, &tables)?;
    }
    report.merge_s = t1.elapsed().as_secs_f64();
    let seeds = SeedDerivation {
        master: exp.file.seed,
        stream: "SplitMix64 chain over (master, FNV-1a-64(scenario name), run, robot, purpose); \
                 purposes: placement 1, ranks 2, behaviour 3, actuators 4, channel 5, ARK 6, \
                 protocol timeout family f 1000 + f",
    };
    crate::metrics::manifest::write(out, &tables, &exp.file, &seeds, report.simulate_s + report.merge_s)?;
    report.complete = true;
    Ok(report)
}

/// Merges every scenario's runs, in run order, into the tables.
pub fn merge(exp: &Experiment, out: &Path) -> Result<Tables> {
    let mut all = Tables::default();
    for sc in &exp.scenarios {
        let mut agg = Aggregate::new(&sc.shape);
        for run in 0..exp.file.runs {
            let path = run_path(out, &sc.shape.scenario, run);
            let r = runfile::read(&path)?;
            agg.add_run(&r).with_context(|| format!("merging {}", path.display()))?;
        }
        all.extend(agg.tables());
    }
    Ok(all)
}
