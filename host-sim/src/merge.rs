//! The merge: an output directory's runs, added in run order (each scenario's decoded by
//! several threads, [`merge_with_workers`]), into the tables, summary, figures and manifest. A
//! sweep on one machine ends with it; `host-sim merge OUT` runs it on a directory that shards
//! filled, and writes nothing unless every run is there and intact.

use std::fmt;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Condvar, Mutex, PoisonError};
use std::time::Instant;

use anyhow::{Context, Result};

use crate::experiment::{Experiment, ExperimentFile, Scenario};
use crate::metrics::quorum_levels::counts_of_level_changes;
use crate::metrics::{tables, Aggregate, LevelShape, QuorumSums, SumWord, Tables};
use crate::runfile;
use crate::shard;
use crate::sweep::{recorded_shard_count, run_path};

/// How the run's random streams are derived, for the manifest.
#[derive(serde::Serialize)]
struct SeedDerivation {
    master: u64,
    stream: &'static str,
}

/// A run the merge needs but cannot read.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MissingRun {
    /// Scenario name.
    pub scenario: String,
    /// Run index.
    pub run: u32,
    /// Its unit number in experiment order ([`shard::unit`]).
    pub unit: u64,
    /// `None`: no file; otherwise why the file does not read back.
    pub damage: Option<String>,
}

/// The merge found runs missing or damaged, so it wrote nothing.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Incomplete {
    /// The unreadable runs, in experiment order.
    pub missing: Vec<MissingRun>,
    /// Runs the experiment has.
    pub total: u64,
    /// Shard count recorded in the directory, to name the shards to rerun.
    pub shards: Option<u32>,
}

impl fmt::Display for Incomplete {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} of {} runs are missing or damaged, so no table was written:",
            self.missing.len(),
            self.total
        )?;
        let mut i = 0;
        while i < self.missing.len() {
            let m = &self.missing[i];
            if let Some(why) = &m.damage {
                writeln!(f, "  {} run {} (damaged: {why})", m.scenario, m.run)?;
                i += 1;
                continue;
            }
            // A range of consecutive absent runs of one scenario on one line.
            let mut j = i;
            while j + 1 < self.missing.len() {
                let n = &self.missing[j + 1];
                if n.damage.is_some()
                    || n.scenario != m.scenario
                    || n.run != self.missing[j].run + 1
                {
                    break;
                }
                j += 1;
            }
            let last = self.missing[j].run;
            if j == i {
                writeln!(f, "  {} run {} (absent)", m.scenario, m.run)?;
            } else {
                writeln!(f, "  {} runs {}-{last} (absent)", m.scenario, m.run)?;
            }
            i = j + 1;
        }
        if let Some(count) = self.shards {
            let mut owners: Vec<u64> = self
                .missing
                .iter()
                .map(|m| m.unit % u64::from(count) + 1)
                .collect();
            owners.dedup();
            owners.sort_unstable();
            owners.dedup();
            let list: Vec<String> = owners.iter().map(|s| format!("{s}/{count}")).collect();
            write!(
                f,
                "they belong to shard {}; run those again (--shard I/N), then merge",
                list.join(", ")
            )
        } else {
            write!(f, "run the sweep again with --resume, then merge")
        }
    }
}

impl std::error::Error for Incomplete {}

/// Bands the summed changes of a scenario are split into for a parallel merge
/// ([`runfile::SharedChanges`]): bands of whole seconds, 4 s (about 110 KB of u16 sums) each
/// at the paper's grid, so the threads seldom wait for one another.
const MERGE_BANDS: usize = 256;

/// Merges every scenario's runs, in run order, into the tables, decoding with one thread per
/// core. Fails with [`Incomplete`] (listing every unreadable run) if any run is absent or
/// damaged.
pub fn merge(exp: &Experiment, out: &Path) -> Result<Tables> {
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
    merge_with_workers(exp, out, workers)
}

/// [`merge`] with `workers` threads decoding each scenario's runs (the same bytes for any
/// number).
pub fn merge_with_workers(exp: &Experiment, out: &Path, workers: usize) -> Result<Tables> {
    let mut all = Tables::default();
    let mut missing = Vec::new();
    let fingerprint =
        runfile::ModelFingerprint::current(&crate::sweep::experiment_text(&exp.file)?);
    for (si, sc) in exp.scenarios.iter().enumerate() {
        if missing.is_empty() && workers > 1 {
            if let Some(mut agg) =
                merge_scenario_parallel(sc, exp.file.runs, out, &fingerprint, workers)
            {
                integrate(&mut agg.quorum_sum, sc.shape.level_shape());
                all.extend(agg.tables());
                continue;
            }
        }
        // One thread, and every unreadable run named (after a parallel merge found one).
        let mut agg = Aggregate::for_runs(&sc.shape, exp.file.runs);
        for run in 0..exp.file.runs {
            let path = run_path(out, &sc.shape.scenario, run);
            let damage = match std::fs::read(&path) {
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => Some(None),
                Err(e) => Some(Some(e.to_string())),
                Ok(bytes) => match runfile::fingerprint(&bytes) {
                    Err(e) => Some(Some(e.to_string())),
                    Ok(f) if f != fingerprint => {
                        Some(Some(format!("stale: made by {f}, this is {fingerprint}")))
                    }
                    // Once a run is missing nothing is written; the rest are only checked.
                    Ok(_) if missing.is_empty() => {
                        let decoded = match &mut agg.quorum_sum {
                            QuorumSums::Narrow(s) => runfile::decode_adding_changes(&bytes, s),
                            QuorumSums::Wide(s) => runfile::decode_adding_changes(&bytes, s),
                        };
                        match decoded {
                            Err(e) => Some(Some(e.to_string())),
                            Ok((_, r)) => {
                                agg.add_run_counted(&r)
                                    .with_context(|| format!("merging {}", path.display()))?;
                                None
                            }
                        }
                    }
                    Ok(_) => None,
                },
            };
            if let Some(damage) = damage {
                missing.push(MissingRun {
                    scenario: sc.shape.scenario.clone(),
                    run,
                    unit: shard::unit(si, exp.file.runs, run),
                    damage,
                });
            }
        }
        if missing.is_empty() {
            // `quorum_sum` holds the runs' summed changes until here.
            integrate(&mut agg.quorum_sum, sc.shape.level_shape());
            all.extend(agg.tables());
        }
    }
    if !missing.is_empty() {
        let total = exp.scenarios.len() as u64 * u64::from(exp.file.runs);
        return Err(Incomplete {
            missing,
            total,
            shards: recorded_shard_count(out)?,
        }
        .into());
    }
    Ok(all)
}

/// One scenario's runs merged by `workers` threads: each takes the next run, decodes it adding
/// its quorum changes into the shared sums, then adds the rest of it to the aggregate when every
/// earlier run is in, so the aggregate is the same bits as a one-thread merge's. `None` if any
/// run is absent, damaged, stale or does not fit the scenario: the caller merges the scenario
/// again on one thread, which names the runs or the error exactly as it always did.
fn merge_scenario_parallel(
    sc: &Scenario,
    runs: u32,
    out: &Path,
    fingerprint: &runfile::ModelFingerprint,
    workers: usize,
) -> Option<Aggregate> {
    let mut agg = Aggregate::for_runs(&sc.shape, runs);
    let mut sums = std::mem::take(&mut agg.quorum_sum);
    let agg = match &mut sums {
        QuorumSums::Narrow(s) => add_runs_parallel(agg, s, sc, runs, out, fingerprint, workers),
        QuorumSums::Wide(s) => add_runs_parallel(agg, s, sc, runs, out, fingerprint, workers),
    };
    agg.map(|mut agg| {
        agg.quorum_sum = sums;
        agg
    })
}

/// [`merge_scenario_parallel`]'s decoding, into `sums` of either width (lent out of `agg`).
fn add_runs_parallel<W: SumWord>(
    agg: Aggregate,
    sums: &mut [W],
    sc: &Scenario,
    runs: u32,
    out: &Path,
    fingerprint: &runfile::ModelFingerprint,
    workers: usize,
) -> Option<Aggregate> {
    let rows = sc.shape.level_shape().rows as usize;
    let shared = runfile::SharedChanges::new(sums, rows, MERGE_BANDS);
    let next_run = AtomicU32::new(0);
    let failed = AtomicBool::new(false);
    // The aggregate and the run whose turn it is to be added to it.
    let turn = Mutex::new((0u32, agg));
    let turn_changed = Condvar::new();
    let decode = |run: u32| -> Option<crate::metrics::RunResult> {
        // Into a kept buffer: a fresh one would fault in each file's pages.
        let mut bytes = crate::spare::RUN_FILES.take(0, true);
        let decoded = runfile::read_into(&run_path(out, &sc.shape.scenario, run), &mut bytes)
            .ok()
            .filter(|()| runfile::fingerprint(&bytes).is_ok_and(|f| f == *fingerprint))
            .and_then(|()| runfile::decode_adding_changes_shared(&bytes, &shared).ok())
            .map(|(_, r)| r);
        crate::spare::RUN_FILES.give(bytes);
        decoded
    };
    std::thread::scope(|s| {
        for _ in 0..workers.min(runs as usize) {
            s.spawn(|| loop {
                let run = next_run.fetch_add(1, Ordering::SeqCst);
                if run >= runs || failed.load(Ordering::SeqCst) {
                    break;
                }
                let decoded = decode(run);
                let mut t = turn.lock().unwrap_or_else(PoisonError::into_inner);
                while t.0 != run && !failed.load(Ordering::SeqCst) {
                    t = turn_changed.wait(t).unwrap_or_else(PoisonError::into_inner);
                }
                let added = !failed.load(Ordering::SeqCst)
                    && decoded.is_some_and(|r| {
                        let added = t.1.add_run_counted(&r).is_ok();
                        crate::metrics::recycle(r);
                        added
                    });
                if added {
                    t.0 += 1;
                } else {
                    failed.store(true, Ordering::SeqCst);
                }
                turn_changed.notify_all();
            });
        }
    });
    drop(shared);
    // The files' buffers and contexts were for the decoding; the tables need the memory.
    crate::spare::release_all();
    if failed.load(Ordering::SeqCst) {
        return None;
    }
    let (_, agg) = turn.into_inner().unwrap_or_else(PoisonError::into_inner);
    Some(agg)
}

/// Summed level changes ([`runfile::decode_adding_changes`], second-major) into summed counts
/// (row-major), in either width.
fn integrate(sums: &mut QuorumSums, shape: LevelShape) {
    match sums {
        QuorumSums::Narrow(s) => *s = counts_of_level_changes(s, shape),
        QuorumSums::Wide(s) => *s = counts_of_level_changes(s, shape),
    }
}

/// Writes the tables, summary, figures (unless `skip_figures`) and manifest into `out`. The
/// manifest's wall time is `earlier_s` plus the time since `started`.
pub fn write_outputs(
    exp: &Experiment,
    out: &Path,
    tables: &Tables,
    skip_figures: bool,
    earlier_s: f64,
    started: Instant,
) -> Result<()> {
    tables::write_csv(out, tables)?;
    crate::metrics::summary::write(out, tables)?;
    if !skip_figures {
        crate::figures::draw_all(out, tables)?;
    }
    let seeds = SeedDerivation {
        master: exp.file.seed,
        stream: "SplitMix64 chain over (master, FNV-1a-64(scenario name), run, robot, purpose); \
                 purposes: placement 1, ranks 2, behaviour 3, actuators 4, channel 5, ARK 6, \
                 protocol timeout family f 1000 + f",
    };
    crate::metrics::manifest::write(
        out,
        tables,
        &exp.file,
        &seeds,
        earlier_s + started.elapsed().as_secs_f64(),
    )?;
    Ok(())
}

/// What `host-sim merge` did.
#[derive(Clone, Debug)]
pub struct MergeReport {
    /// Runs merged.
    pub runs: u64,
    /// Wall time, seconds.
    pub merge_s: f64,
}

/// `host-sim merge OUT`: the experiment in `out/experiment.toml`, every one of its runs, merged
/// into the outputs. Nothing is written unless every run reads back intact.
pub fn merge_directory(out: &Path, skip_figures: bool) -> Result<MergeReport> {
    let started = Instant::now();
    let path = out.join("experiment.toml");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("{}: no experiment to merge here", path.display()))?;
    let file =
        ExperimentFile::from_toml(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let exp = file
        .resolve()
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let tables = merge(&exp, out)?;
    write_outputs(&exp, out, &tables, skip_figures, 0.0, started)?;
    Ok(MergeReport {
        runs: exp.scenarios.len() as u64 * u64::from(exp.file.runs),
        merge_s: started.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::{ConfigId, EpisodeSums, ProtocolName, RunAccumulator, ScenarioShape};

    /// Two runs of a 6-second scenario whose robots 0..5 read changing percents (the rest of
    /// its N never observed), written as run files under `out`.
    fn write_runs(shape: &ScenarioShape, out: &Path, fp: &runfile::ModelFingerprint) {
        for run in 0..2u32 {
            let mut acc = RunAccumulator::new(shape, run);
            for t in 1..=6u32 {
                for robot in 0..5u16 {
                    let pct = ((u32::from(robot) * 17 + t * 13 + run * 7) % 101) as u8;
                    for g in 0..shape.g_percents.len() {
                        acc.observe_second(t, robot, 0, g, Some(pct), t > 1);
                    }
                }
            }
            let path = run_path(out, &shape.scenario, run);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, runfile::encode(&acc.finish(), fp)).unwrap();
        }
    }

    /// The parallel merge adds run files into 16-bit sums when runs x N fits them and 32-bit
    /// ones when it does not (30,000 and 40,000 robots, two runs), and both give the tables of
    /// the same runs merged in memory.
    #[test]
    fn parallel_merges_of_either_width_give_the_runs_tables() {
        for (n, narrow) in [(30_000u16, true), (40_000, false)] {
            let shape = ScenarioShape {
                scenario: "tiny".into(),
                n,
                min_messages: 5,
                configs: vec![ConfigId {
                    protocol: ProtocolName::An,
                    t_m_s: 0,
                    k: 0,
                }],
                g_percents: vec![50, 60],
                tau_percents: vec![50, 55, 60],
                duration_s: 6,
            };
            let sc = Scenario {
                shape: shape.clone(),
                width_m: 1.0,
                height_m: 1.0,
                buffer_max: 10,
                protocols: Vec::new(),
            };
            let out = tempfile::tempdir().unwrap();
            let fp = runfile::ModelFingerprint::current("merge test");
            write_runs(&shape, out.path(), &fp);
            let runs: Vec<_> = (0..2)
                .map(|run| {
                    let bytes = std::fs::read(run_path(out.path(), "tiny", run)).unwrap();
                    runfile::decode(&bytes).unwrap().1
                })
                .collect();
            let mut merged = merge_scenario_parallel(&sc, 2, out.path(), &fp, 2).unwrap();
            assert_eq!(matches!(merged.quorum_sum, QuorumSums::Narrow(_)), narrow);
            assert!(matches!(merged.episodes, EpisodeSums::Narrow { .. }));
            integrate(&mut merged.quorum_sum, shape.level_shape());
            let in_memory = Aggregate::merge(&shape, &runs).unwrap();
            assert_eq!(merged.tables(), in_memory.tables(), "N = {n}");
        }
    }
}
