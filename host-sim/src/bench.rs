//! `host-sim bench`: simulated robot-seconds per wall-second, and the full grid extrapolated.
//!
//! Times `runs` runs of each paper scenario (all 21 configurations, 13 G, 51 tau, observed
//! every second, as in the sweep), on `jobs` threads, without writing files, and extrapolates
//! the grid (3 scenarios x 100 runs x 900 s) from the per-run CPU times. `--single` times
//! one configuration (AN, G = 0.76, tau = 0.70) instead: the cost of a researcher's own small
//! experiment, which is the world, channel, ARK and behaviour step with one sensor.
//!
//! "per core-s" divides by the CPU time of the threads that ran the runs (not their wall
//! time), so it holds on a machine other jobs are loading; the header line gives the load
//! average the figures were taken at.

use std::time::Instant;

use rayon::prelude::*;

use crate::experiment::{ExperimentFile, ProtocolEntry, PAPER_SCENARIOS};
use crate::sim::simulate;

/// Which configurations, G and tau each timed run evaluates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Configurations {
    /// The paper's bank: 21 configurations x 13 G x 51 tau.
    PaperBank,
    /// One configuration: AN, G = 0.76, tau = 0.70 (`bench --single`).
    Single,
}

/// The experiment `bench` times for `scenario` (the calibration test runs the same one).
pub fn timed_experiment(
    scenario: &str,
    runs: u32,
    duration: u32,
    what: Configurations,
) -> anyhow::Result<ExperimentFile> {
    let mut f = ExperimentFile::paper(&[scenario.to_string()])?;
    f.runs = runs;
    f.duration_s = duration;
    if what == Configurations::Single {
        f.g_percents = vec![76];
        f.tau_percents = vec![70];
        f.scenarios[0].protocols = Some(vec![ProtocolEntry {
            protocol: "an".into(),
            t_m_s: 0,
            k: 0,
            mask_when_above_k: false,
        }]);
    }
    Ok(f)
}

/// CPU seconds the calling thread has used.
fn thread_cpu_s() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid, writable timespec for the call's duration, and
    // CLOCK_THREAD_CPUTIME_ID is supported by Linux; on failure `t` is not read.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    if rc != 0 {
        return f64::NAN;
    }
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// The 1-minute load average, if /proc/loadavg can be read.
fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// Runs the benchmark and prints its figures.
pub fn run(
    runs: u32,
    duration: u32,
    jobs: usize,
    only: &[String],
    what: Configurations,
) -> anyhow::Result<()> {
    let jobs = if jobs == 0 {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    } else {
        jobs
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs).build()?;
    let mut grid_core_s = 0.0;
    let shape = match what {
        Configurations::PaperBank => "21 configurations x 13 G x 51 tau",
        Configurations::Single => "1 configuration (AN, G = 0.76, tau = 0.70)",
    };
    let load = load_average().map_or_else(|| "unknown".to_string(), |l| format!("{l:.2}"));
    println!("host-sim bench: {runs} runs x {duration} s per scenario, {jobs} threads, {shape}, load average {load}");
    for name in PAPER_SCENARIOS {
        if !only.is_empty() && !only.iter().any(|o| o == name) {
            continue;
        }
        let exp = timed_experiment(name, runs, duration, what)?.resolve()?;
        let sc = &exp.scenarios[0];
        let t0 = Instant::now();
        let per_run: Vec<anyhow::Result<(f64, crate::sim::RunStats)>> = pool.install(|| {
            (0..runs)
                .into_par_iter()
                .map(|r| {
                    let cpu = thread_cpu_s();
                    let (result, stats) = simulate(&exp, sc, r)?;
                    crate::metrics::recycle(result);
                    Ok((thread_cpu_s() - cpu, stats))
                })
                .collect()
        });
        let wall = t0.elapsed().as_secs_f64();
        let mut core_s = 0.0;
        let mut receptions = 0;
        let mut driven_mm = 0;
        let (mut late_rx, mut late_tx, mut late_s) = (0u64, 0u64, 0u64);
        let mut work = crate::dynamics::SolverWork::default();
        for p in per_run {
            let (s, st) = p?;
            core_s += s;
            receptions += st.receptions;
            driven_mm += st.driven_mm;
            late_rx += st.late_receptions;
            late_tx += st.late_frames_sent;
            late_s += st.late_robot_s;
            work.steps += st.solver.steps;
            work.active_robot_steps += st.solver.active_robot_steps;
            work.contact_substeps += st.solver.contact_substeps;
            work.islands += st.solver.islands;
            work.iterations += st.solver.iterations;
            work.drive_solves += st.solver.drive_solves;
            work.contact_solves += st.solver.contact_solves;
        }
        let per_late = |v: u64| {
            if late_s == 0 {
                f64::NAN
            } else {
                v as f64 / late_s as f64
            }
        };
        let robot_s = sc.shape.n as f64 * duration as f64 * runs as f64;
        let per_run_core = core_s / runs as f64 * (900.0 / duration as f64);
        grid_core_s += per_run_core * 100.0;
        println!(
            "{name:>6}: N = {:3}, {:.0} robot-s per wall-s ({:.0} per core-s), {:.3} core-s per 900 s run, {:.1} receptions per robot-s, driven {:.2} mm per robot-s",
            sc.shape.n,
            robot_s / wall,
            robot_s / core_s,
            per_run_core,
            receptions as f64 / robot_s,
            driven_mm as f64 / robot_s
        );
        println!(
            "{name:>6}: calibration (t >= {} s): {:.2} robot frames received per robot-s, {:.2} own successful transmissions per robot-s",
            crate::sim::CALIBRATION_FROM_S,
            per_late(late_rx),
            per_late(late_tx)
        );
        if work.steps > 0 {
            // The contact solver's own work, whatever its implementation: what an estimate of
            // the fastest possible run starts from (host-sim/README.md, "Speed floor").
            let per = |v: u64| v as f64 / robot_s;
            println!(
                "{name:>6}: contact solver per robot-s: {:.1} robot sub-steps within reach, {:.1} contact geometries, {:.1} islands, {:.1} drive solves, {:.1} contact solves ({:.2} iterations per island)",
                per(work.active_robot_steps * u64::from(crate::dynamics::SUBSTEPS)),
                per(work.contact_substeps),
                per(work.islands),
                per(work.drive_solves),
                per(work.contact_solves),
                work.iterations as f64 / work.islands.max(1) as f64
            );
        }
    }
    if what == Configurations::Single {
        return Ok(());
    }
    println!(
        "full grid (3 x 100 runs x 900 s, all configurations, G, tau): {:.0} core-s, extrapolated wall time on {jobs} threads {:.0} s ({:.1} min), simulation only",
        grid_core_s,
        grid_core_s / jobs as f64,
        grid_core_s / jobs as f64 / 60.0
    );
    Ok(())
}
