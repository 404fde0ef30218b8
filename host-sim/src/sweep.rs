//! The experiment runner: every (scenario, run) in parallel, each finished run written
//! atomically, then the runs merged in run order into the tables and figures
//! ([`crate::merge`]). With a [`Shard`] it simulates only that shard's units and leaves the
//! merge to `host-sim merge`, so many machines can share one output directory.
//!
//! Layout of an output directory:
//! - `experiment.toml`: the experiment, every default filled in, written once
//!   ([`runfile::write_once`]); `--resume` and every shard refuse a directory holding another
//!   experiment.
//! - `shards.toml`: how many shards the directory is split into, written by the first shard;
//!   a shard of another count is refused, since its units would overlap others'.
//! - `runs/<scenario>/run-NNNNN.qsrun`: one file per finished run ([`crate::runfile`]).
//! - the tables, figures, summary and `manifest.json` the metrics module writes. The manifest
//!   records the wall time, so it is the one output that differs between two sweeps.
//!
//! A run's content depends on (experiment, scenario, run index) only, and the merge reads
//! runs in index order, so the output bytes are the same for any `--jobs`, for an
//! interrupted-and-resumed sweep and for any split into shards.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;

use crate::experiment::{Experiment, ExperimentFile};
use crate::metrics;
use crate::runfile;
use crate::shard::{self, Shard};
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
    /// Simulate only this shard's units, keeping its finished ones, and merge nothing.
    pub shard: Option<Shard>,
}

/// What a sweep did.
#[derive(Clone, Debug, Default)]
pub struct SweepReport {
    /// Runs simulated by this call.
    pub simulated: usize,
    /// Runs found finished in the directory (of this call's units).
    pub reused: usize,
    /// Run files found intact but made by another build or experiment, simulated again.
    pub stale: usize,
    /// Units this call is responsible for: the whole experiment, or one shard's share.
    pub units: usize,
    /// Whether every run is finished and the outputs were written (never for a shard).
    pub complete: bool,
    /// Wall time of the simulation phase, seconds.
    pub simulate_s: f64,
    /// Wall time of merging and writing outputs, seconds.
    pub merge_s: f64,
    /// Channel counters summed over the simulated runs.
    pub stats: RunStats,
}

/// What a run's file holds when a sweep starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum RunFileState {
    /// Intact, of this build and experiment: kept.
    Finished,
    /// Intact, of another build or experiment: simulated again.
    Stale,
    /// Absent or damaged: simulated.
    Missing,
}

/// Path of one run's file.
pub fn run_path(out: &Path, scenario: &str, run: u32) -> PathBuf {
    out.join("runs")
        .join(scenario)
        .join(format!("run-{run:05}.qsrun"))
}

/// The experiment as `experiment.toml` holds it.
pub fn experiment_text(file: &ExperimentFile) -> Result<String> {
    toml::to_string(file).context("serialising the experiment")
}

/// Path of the file naming the shard count of a sharded directory.
pub fn shards_path(out: &Path) -> PathBuf {
    out.join("shards.toml")
}

/// The shard count `shards.toml` records, if the directory is sharded.
pub fn recorded_shard_count(out: &Path) -> Result<Option<u32>> {
    let path = shards_path(out);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let count = text
        .trim()
        .strip_prefix("count = ")
        .and_then(|n| n.parse::<u32>().ok());
    count
        .map(Some)
        .with_context(|| format!("{}: expected `count = N`, found {text:?}", path.display()))
}

/// Writes `experiment.toml` (or checks the one there) and, for a shard, `shards.toml`.
fn claim_directory(exp: &Experiment, opts: &SweepOptions) -> Result<()> {
    let out = &opts.out;
    let manifest_path = out.join("experiment.toml");
    let text = experiment_text(&exp.file)?;
    if !runfile::write_once(&manifest_path, text.as_bytes())
        .with_context(|| format!("writing {}", manifest_path.display()))?
    {
        let old = std::fs::read_to_string(&manifest_path)?;
        if old != text {
            let who = opts
                .shard
                .map(|s| format!(" than this shard {s}"))
                .unwrap_or_default();
            bail!(
                "{} holds a different experiment{who} ({}); choose another --out",
                out.display(),
                manifest_path.display()
            );
        }
        if !opts.resume && opts.shard.is_none() {
            bail!("{} already holds this experiment; pass --resume to continue it or choose another --out", out.display());
        }
    }
    if let Some(s) = opts.shard {
        let path = shards_path(out);
        runfile::write_once(&path, format!("count = {}\n", s.count).as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        let recorded = recorded_shard_count(out)?;
        if recorded != Some(s.count) {
            let n = recorded.map_or("?".into(), |c| c.to_string());
            bail!(
                "{} is split into {n} shards ({}), this process is shard {s}: pass --shard I/{n} \
                 (a single resubmitted array task needs its --shard), or remove shards.toml to split it anew",
                out.display(),
                path.display(),
            );
        }
    }
    Ok(())
}

/// `f` of every task, on every thread of `pool`, each thread taking the next task in `tasks`
/// order: the sweep's tasks come costliest first, so the cheapest end the sweep and no thread
/// idles long while the last run finishes (rayon's splitting of the list could leave one
/// thread a run of the largest swarm at the end). The results in task order.
fn in_task_order<T: Sync, R: Send>(
    pool: &rayon::ThreadPool,
    tasks: &[T],
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let mut done: Vec<(usize, R)> = pool
        .broadcast(|_| {
            let mut mine = Vec::new();
            loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some(task) = tasks.get(i) else { break };
                mine.push((i, f(task)));
            }
            mine
        })
        .into_iter()
        .flatten()
        .collect();
    done.sort_unstable_by_key(|&(i, _)| i);
    done.into_iter().map(|(_, r)| r).collect()
}

/// Runs (or resumes) the experiment into `opts.out`.
pub fn sweep(exp: &Experiment, opts: &SweepOptions) -> Result<SweepReport> {
    let out = &opts.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    claim_directory(exp, opts)?;
    for s in &exp.scenarios {
        std::fs::create_dir_all(out.join("runs").join(&s.shape.scenario))?;
    }

    // Every (scenario, run) of this shard, the largest swarms first so the longest runs start early.
    let mut tasks: Vec<(usize, u32)> = Vec::new();
    let mut order: Vec<usize> = (0..exp.scenarios.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(exp.scenarios[i].shape.n));
    for &si in &order {
        for run in 0..exp.file.runs {
            if opts
                .shard
                .is_none_or(|s| s.owns(shard::unit(si, exp.file.runs, run)))
            {
                tasks.push((si, run));
            }
        }
    }
    let jobs = if opts.jobs == 0 {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    } else {
        opts.jobs
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs).build()?;
    // A finished run is one whose file reads back intact and was made by this build and
    // experiment; an intact file of another is stale.
    let fingerprint = runfile::ModelFingerprint::current(&experiment_text(&exp.file)?);
    let found: Vec<RunFileState> = pool.install(|| {
        tasks
            .par_iter()
            .map(|&(si, run)| {
                let p = run_path(out, &exp.scenarios[si].shape.scenario, run);
                // The checksum and fingerprint only, without decompressing the body: the merge
                // decodes every run in full anyway.
                match std::fs::read(&p).map(|b| runfile::fingerprint(&b)) {
                    Ok(Ok(f)) if f == fingerprint => RunFileState::Finished,
                    Ok(Ok(_)) => RunFileState::Stale,
                    _ => RunFileState::Missing,
                }
            })
            .collect()
    });
    let todo: Vec<(usize, u32)> = tasks
        .iter()
        .zip(&found)
        .filter(|(_, &f)| f != RunFileState::Finished)
        .map(|(t, _)| *t)
        .collect();
    let mut report = SweepReport {
        reused: tasks.len() - todo.len(),
        stale: found.iter().filter(|&&f| f == RunFileState::Stale).count(),
        units: tasks.len(),
        ..Default::default()
    };

    let bar = if opts.progress {
        ProgressBar::new(todo.len() as u64)
    } else {
        ProgressBar::with_draw_target(Some(todo.len() as u64), ProgressDrawTarget::hidden())
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} runs  ETA {eta_precise}  {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let started = AtomicUsize::new(0);
    let t0 = Instant::now();
    let results: Vec<Result<Option<RunStats>>> = in_task_order(&pool, &todo, |&(si, run)| {
        if let Some(limit) = opts.stop_after {
            if started.fetch_add(1, Ordering::SeqCst) >= limit {
                return Ok(None);
            }
        }
        let sc = &exp.scenarios[si];
        let mut traces = TraceRecorder::new(sc.shape.n as usize, &opts.trace);
        let (result, stats) = simulate_traced(exp, sc, run, &mut traces)
            .with_context(|| format!("{} run {run}", sc.shape.scenario))?;
        if !traces.is_empty() {
            // Before the run file: a finished run always has its traces.
            let dir = out
                .join("traces")
                .join(&sc.shape.scenario)
                .join(format!("run-{run:05}"));
            traces
                .write(&dir)
                .with_context(|| format!("writing traces into {}", dir.display()))?;
        }
        let path = run_path(out, &sc.shape.scenario, run);
        let mut file = crate::spare::RUN_FILES.take(0, true);
        runfile::encode_into(&result, &fingerprint, &mut file);
        let written = runfile::write_atomic(&path, &file);
        crate::spare::RUN_FILES.give(file);
        written.with_context(|| format!("writing {}", path.display()))?;
        metrics::recycle(result);
        bar.inc(1);
        Ok(Some(stats))
    });
    bar.finish_and_clear();
    // The merge needs the memory the runs' buffers took.
    crate::spare::release_all();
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
    if report.simulated + report.reused < tasks.len() || opts.shard.is_some() {
        return Ok(report);
    }
    let t1 = Instant::now();
    let tables = crate::merge::merge_with_workers(exp, out, jobs)?;
    crate::merge::write_outputs(exp, out, &tables, opts.skip_figures, report.simulate_s, t1)?;
    report.merge_s = t1.elapsed().as_secs_f64();
    report.complete = true;
    Ok(report)
}
