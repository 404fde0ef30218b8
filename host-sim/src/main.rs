//! `host-sim`: the paper's experiments on simulated Kilobots.
//!
//! With no arguments it runs the main job: the paper's whole grid, with tables and figures,
//! into ./results (resuming whatever is already there).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use host_sim::experiment::ExperimentFile;
use host_sim::sweep::{sweep, SweepOptions};

#[derive(Parser)]
#[command(name = "host-sim", version, about = "Anonymous quorum sensing on simulated Kilobots: the paper's experiment grid")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(clap::Args, Clone)]
struct Common {
    /// Output directory.
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    jobs: usize,
    /// Continue a sweep in --out: finished runs are kept, only missing ones are simulated.
    #[arg(long)]
    resume: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Write tables and summary but no figures.
    #[arg(long)]
    no_figures: bool,
    /// Record every behaviour input of these robots (comma-separated indices) in each simulated
    /// run, as qs-core traces under OUT/traces/ (replayable into the firmware and qs-core).
    #[arg(long, value_name = "ROBOT_IDS", value_delimiter = ',')]
    trace: Vec<u16>,
    /// Stop after simulating this many runs, leaving the sweep for --resume (testing).
    #[arg(long, hide = true)]
    stop_after: Option<usize>,
}

#[derive(Subcommand)]
enum Command {
    /// Run the paper's grid (all scenarios unless named).
    Reproduce {
        /// Runs per scenario (the paper: 100).
        #[arg(long, default_value_t = 100)]
        runs: u32,
        /// Scenario to run (hd25, ld25, hd100); repeat for several.
        #[arg(long = "scenario")]
        scenarios: Vec<String>,
        /// Simulated seconds per run (the paper: 900).
        #[arg(long, default_value_t = 900)]
        duration: u32,
        /// Master seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[command(flatten)]
        common: Common,
    },
    /// Run a custom experiment from a TOML file.
    Run {
        /// The experiment file.
        #[arg(long)]
        config: PathBuf,
        #[command(flatten)]
        common: Common,
    },
    /// Measure simulation speed and extrapolate the full grid's wall time.
    Bench {
        /// Runs per scenario to time.
        #[arg(long, default_value_t = 2)]
        runs: u32,
        /// Simulated seconds per timed run.
        #[arg(long, default_value_t = 900)]
        duration: u32,
        /// Worker threads (0 = one per core).
        #[arg(long, default_value_t = 0)]
        jobs: usize,
        /// Scenario to time (default: all three); repeat for several.
        #[arg(long = "scenario")]
        scenarios: Vec<String>,
    },
}

fn run_sweep(file: ExperimentFile, c: &Common) -> anyhow::Result<()> {
    let exp = file.resolve()?;
    let opts = SweepOptions {
        out: c.out.clone(),
        jobs: c.jobs,
        resume: c.resume,
        progress: !c.quiet,
        stop_after: c.stop_after,
        skip_figures: c.no_figures,
        trace: c.trace.clone(),
    };
    let r = sweep(&exp, &opts)?;
    let robot_s: f64 = exp.scenarios.iter().map(|s| s.shape.n as f64).sum::<f64>() * exp.file.runs as f64 * exp.file.duration_s as f64;
    eprintln!(
        "{} runs simulated, {} reused, simulation {:.1} s, merge and outputs {:.1} s{}",
        r.simulated,
        r.reused,
        r.simulate_s,
        r.merge_s,
        if r.complete { String::new() } else { " (incomplete: run again with --resume)".into() }
    );
    if r.complete && r.reused == 0 {
        eprintln!("{:.0} simulated robot-seconds per wall-second", robot_s / r.simulate_s.max(1e-9));
    }
    if r.complete {
        eprintln!("outputs in {}", c.out.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        None => {
            let common = Common { out: "results".into(), jobs: 0, resume: true, quiet: false, no_figures: false, trace: Vec::new(), stop_after: None };
            ExperimentFile::paper(&[]).map_err(anyhow::Error::from).and_then(|f| run_sweep(f, &common))
        }
        Some(Command::Reproduce { runs, scenarios, duration, seed, common }) => ExperimentFile::paper(&scenarios)
            .map_err(anyhow::Error::from)
            .and_then(|mut f| {
                f.runs = runs;
                f.duration_s = duration;
                f.seed = seed;
                run_sweep(f, &common)
            }),
        Some(Command::Run { config, common }) => std::fs::read_to_string(&config)
            .map_err(|e| anyhow::anyhow!("{}: {e}", config.display()))
            .and_then(|t| ExperimentFile::from_toml(&t).map_err(|e| anyhow::anyhow!("{}: {e}", config.display())))
            .and_then(|f| run_sweep(f, &common)),
        Some(Command::Bench { runs, duration, jobs, scenarios }) => host_sim::bench::run(runs, duration, jobs, &scenarios),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
