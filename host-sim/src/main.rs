//! `host-sim`: the paper's experiments on simulated Kilobots.
//!
//! With no arguments it runs the main job: the paper's whole grid, with tables and figures,
//! into ./results (resuming whatever is already there).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use host_sim::experiment::ExperimentFile;
use host_sim::replay::ReplayChoice;
use host_sim::shard::Shard;
use host_sim::sweep::{sweep, SweepOptions};

#[derive(Parser)]
#[command(
    name = "host-sim",
    version,
    about = "Anonymous quorum sensing on simulated Kilobots: the paper's experiment grid"
)]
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
    /// Simulate only shard I of N of the (scenario, run) units into a shared --out (keeping its
    /// finished runs), and merge nothing: `host-sim merge OUT` does, once every shard is done.
    /// Default under a Slurm array job: the task's position in the array.
    #[arg(long, value_name = "I/N")]
    shard: Option<Shard>,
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
    /// Write one run as a self-contained HTML page (re-simulated: the sweep's run, bit for bit).
    Replay {
        /// Scenario (hd25, ld25, hd100, or one of --config's); may be left out if --config has one.
        #[arg(long)]
        scenario: Option<String>,
        /// Run index.
        #[arg(long, default_value_t = 0)]
        run: u32,
        /// A TOML experiment instead of the paper's.
        #[arg(long)]
        config: Option<PathBuf>,
        /// The HTML file to write.
        #[arg(long)]
        out: PathBuf,
        /// Protocol shown: an, an-t or an-tk.
        #[arg(long, default_value = "an-t")]
        protocol: String,
        /// T_m in seconds (default: the scenario's first).
        #[arg(long)]
        t_m: Option<u32>,
        /// k for an-tk (default: the scenario's first).
        #[arg(long)]
        k: Option<u16>,
        /// Ground truth G (one of the experiment's).
        #[arg(long, default_value_t = 0.76)]
        g: f64,
        /// Threshold tau.
        #[arg(long, default_value_t = 0.70)]
        tau: f64,
        /// Simulated seconds (paper scenarios; a --config sets its own).
        #[arg(long, default_value_t = 900, conflicts_with = "config")]
        duration: u32,
        /// Master seed (paper scenarios; a --config sets its own).
        #[arg(long, default_value_t = 1, conflicts_with = "config")]
        seed: u64,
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
        /// Time one configuration per scenario (AN, G = 0.76, tau = 0.70), as a custom
        /// experiment asking for only that would run, instead of the paper's whole bank.
        #[arg(long)]
        single: bool,
    },
    /// Cost of one run against the swarm size at constant density (HD100's), each N in a child
    /// process: robot-seconds per core-second and peak memory; writes scale.csv and fig_scale.
    Scale {
        /// Swarm sizes (comma-separated; at most 10,000, experiment::MAX_ROBOTS).
        #[arg(long, value_delimiter = ',', default_values_t = [25u16, 100, 1000, 10_000])]
        robots: Vec<u16>,
        /// Simulated seconds per run.
        #[arg(long, default_value_t = 120)]
        duration: u32,
        /// Directory for scale.csv and fig_scale.png|svg.
        #[arg(long, default_value = "scale")]
        out: PathBuf,
        /// Run only this N in this process and print its figures (the children's side).
        #[arg(long, hide = true)]
        one: Option<u16>,
    },
    /// Merge the runs that shards wrote into OUT: tables, summary, figures, manifest. Lists the
    /// missing runs and fails, writing nothing, unless every run is there.
    Merge {
        /// The shards' shared output directory.
        out: PathBuf,
        /// Write tables and summary but no figures.
        #[arg(long)]
        no_figures: bool,
    },
}

/// ", N stale run files redone" when a sweep found run files of another build or experiment.
fn stale_note(stale: usize) -> String {
    if stale == 0 {
        String::new()
    } else {
        format!(" ({stale} of the simulated were stale run files of another build or experiment, redone)")
    }
}

fn run_sweep(file: ExperimentFile, c: &Common) -> anyhow::Result<()> {
    let exp = file.resolve()?;
    let shard = match c.shard {
        Some(s) => Some(s),
        None => Shard::from_slurm(|k| std::env::var(k).ok())?,
    };
    let opts = SweepOptions {
        out: c.out.clone(),
        jobs: c.jobs,
        resume: c.resume,
        progress: !c.quiet,
        stop_after: c.stop_after,
        skip_figures: c.no_figures,
        trace: c.trace.clone(),
        shard,
    };
    let r = sweep(&exp, &opts)?;
    if let Some(s) = shard {
        let done = r.simulated + r.reused == r.units;
        eprintln!(
            "shard {s}: {} of its {} runs simulated, {} reused{}, {:.1} s",
            r.simulated,
            r.units,
            r.reused,
            stale_note(r.stale),
            r.simulate_s
        );
        eprintln!(
            "{}",
            if done {
                format!(
                    "shard done; `host-sim merge {}` once every shard is",
                    c.out.display()
                )
            } else {
                "incomplete: run this shard again".into()
            }
        );
        return Ok(());
    }
    let robot_s: f64 = exp.scenarios.iter().map(|s| s.shape.n as f64).sum::<f64>()
        * exp.file.runs as f64
        * exp.file.duration_s as f64;
    eprintln!(
        "{} runs simulated, {} reused{}, simulation {:.1} s, merge and outputs {:.1} s{}",
        r.simulated,
        r.reused,
        stale_note(r.stale),
        r.simulate_s,
        r.merge_s,
        if r.complete {
            String::new()
        } else {
            " (incomplete: run again with --resume)".into()
        }
    );
    if r.complete && r.reused == 0 {
        eprintln!(
            "{:.0} simulated robot-seconds per wall-second",
            robot_s / r.simulate_s.max(1e-9)
        );
    }
    if r.complete {
        eprintln!("outputs in {}", c.out.display());
    }
    Ok(())
}

/// `host-sim replay`: the experiment, then the page.
fn replay(
    scenario: Option<String>,
    run: u32,
    config: Option<PathBuf>,
    out: &std::path::Path,
    choice: ReplayChoice,
    duration: u32,
    seed: u64,
) -> anyhow::Result<()> {
    let file = match &config {
        Some(path) => std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
            .and_then(|t| {
                ExperimentFile::from_toml(&t)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
            })?,
        None => {
            let name = scenario
                .clone()
                .ok_or_else(|| anyhow::anyhow!("--scenario is required without --config"))?;
            ExperimentFile {
                duration_s: duration,
                seed,
                ..ExperimentFile::paper(&[name])?
            }
        }
    };
    let scenario = match (scenario, file.scenarios.as_slice()) {
        (Some(s), _) => s,
        (None, [only]) => only.name.clone(),
        (None, _) => anyhow::bail!("--scenario: the experiment has several scenarios, name one"),
    };
    let exp = file.resolve()?;
    let bytes = host_sim::replay::write_page(&exp, &scenario, run, &choice, out)?;
    eprintln!(
        "{}: {scenario} run {run}, {:.2} MB",
        out.display(),
        bytes as f64 / 1e6
    );
    Ok(())
}

/// Large buffers (a run's accumulator, about 45 MB at the paper's grid) are mapped and unmapped
/// one by one instead of staying in a worker thread's malloc arena after the run: glibc's
/// adaptive threshold would otherwise keep every thread's last run resident through the merge.
/// Measured on `reproduce --runs 1` (3 runs, 2 threads): peak RSS 186 MB without, 110 MB with.
fn return_large_buffers_to_the_system() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets a tuning parameter of glibc's allocator; it is called before any
    // other thread exists, and 256 KiB is a valid M_MMAP_THRESHOLD (at most 32 MiB).
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 256 * 1024);
    }
}

fn main() -> ExitCode {
    return_large_buffers_to_the_system();
    let cli = Cli::parse();
    let result = match cli.command {
        None => {
            let common = Common {
                out: "results".into(),
                jobs: 0,
                resume: true,
                quiet: false,
                no_figures: false,
                trace: Vec::new(),
                stop_after: None,
                shard: None,
            };
            ExperimentFile::paper(&[])
                .map_err(anyhow::Error::from)
                .and_then(|f| run_sweep(f, &common))
        }
        Some(Command::Reproduce {
            runs,
            scenarios,
            duration,
            seed,
            common,
        }) => ExperimentFile::paper(&scenarios)
            .map_err(anyhow::Error::from)
            .and_then(|mut f| {
                f.runs = runs;
                f.duration_s = duration;
                f.seed = seed;
                run_sweep(f, &common)
            }),
        Some(Command::Run { config, common }) => std::fs::read_to_string(&config)
            .map_err(|e| anyhow::anyhow!("{}: {e}", config.display()))
            .and_then(|t| {
                ExperimentFile::from_toml(&t)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", config.display()))
            })
            .and_then(|f| run_sweep(f, &common)),
        Some(Command::Replay {
            scenario,
            run,
            config,
            out,
            protocol,
            t_m,
            k,
            g,
            tau,
            duration,
            seed,
        }) => replay(
            scenario,
            run,
            config,
            &out,
            ReplayChoice {
                protocol,
                t_m_s: t_m,
                k,
                g,
                tau,
            },
            duration,
            seed,
        ),
        Some(Command::Bench {
            runs,
            duration,
            jobs,
            scenarios,
            single,
        }) => {
            let what = if single {
                host_sim::bench::Configurations::Single
            } else {
                host_sim::bench::Configurations::PaperBank
            };
            host_sim::bench::run(runs, duration, jobs, &scenarios, what)
        }
        Some(Command::Scale {
            robots,
            duration,
            out,
            one,
        }) => match one {
            Some(n) => host_sim::scale::run_one(n, duration),
            None => std::env::current_exe()
                .map_err(anyhow::Error::from)
                .and_then(|exe| host_sim::scale::run(&exe, &robots, duration, &out))
                .map(|points| {
                    println!("| N | robot-s per core-s | CPU s per {duration} s | peak MB |");
                    println!("| --- | --- | --- | --- |");
                    for p in points {
                        println!(
                            "| {} | {:.0} | {:.2} | {:.1} |",
                            p.robots,
                            p.robot_s_per_core_s(),
                            p.cpu_s,
                            p.peak_mb
                        );
                    }
                }),
        },
        Some(Command::Merge { out, no_figures }) => {
            host_sim::merge::merge_directory(&out, no_figures).map(|r| {
                eprintln!(
                    "{} runs merged in {:.1} s, outputs in {}",
                    r.runs,
                    r.merge_s,
                    out.display()
                );
            })
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
