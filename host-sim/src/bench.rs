//! `host-sim bench`: simulated robot-seconds per wall-second, and the full grid extrapolated.
//!
//! Times `runs` runs of each paper scenario (all 21 configurations, 13 G, 51 tau, observed
//! every second, as in the sweep), on `jobs` threads, without writing files, and extrapolates
//! the grid (3 scenarios x 100 runs x 900 s) from the per-run wall times.

use std::time::Instant;

use rayon::prelude::*;

use crate::experiment::{ExperimentFile, PAPER_SCENARIOS};
use crate::sim::simulate;

/// Runs the benchmark and prints its figures.
pub fn run(runs: u32, duration: u32, jobs: usize, only: &[String]) -> anyhow::Result<()> {
    let jobs = if jobs == 0 { std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1) } else { jobs };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs).build()?;
    let mut grid_core_s = 0.0;
    println!("host-sim bench: {runs} runs x {duration} s per scenario, {jobs} threads, 21 configurations x 13 G x 51 tau");
    for name in PAPER_SCENARIOS {
        if !only.is_empty() && !only.iter().any(|o| o == name) {
            continue;
        }
        let mut f = ExperimentFile::paper(&[name.to_string()])?;
        f.runs = runs;
        f.duration_s = duration;
        let exp = f.resolve()?;
        let sc = &exp.scenarios[0];
        let t0 = Instant::now();
        let per_run: Vec<anyhow::Result<(f64, crate::sim::RunStats)>> = pool.install(|| {
            (0..runs)
                .into_par_iter()
                .map(|r| {
                    let t = Instant::now();
                    let (_, stats) = simulate(&exp, sc, r)?;
                    Ok((t.elapsed().as_secs_f64(), stats))
                })
                .collect()
        });
        let wall = t0.elapsed().as_secs_f64();
        let mut core_s = 0.0;
        let mut receptions = 0;
        let mut driven_mm = 0;
        for p in per_run {
            let (s, st) = p?;
            core_s += s;
            receptions += st.receptions;
            driven_mm += st.driven_mm;
        }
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
    }
    println!(
        "full grid (3 x 100 runs x 900 s, all configurations, G, tau): {:.0} core-s, extrapolated wall time on {jobs} threads {:.0} s ({:.1} min), simulation only",
        grid_core_s,
        grid_core_s / jobs as f64,
        grid_core_s / jobs as f64 / 60.0
    );
    Ok(())
}
