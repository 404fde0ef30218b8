//! `memory-budget FIRMWARE.elf`: flash, static RAM, largest RAM symbols, protocol buffer and
//! peak stack of a Kilobot firmware, checked against the budget. Exit status: 0 when the budget
//! holds, 1 when it breaks (each broken limit is named), 2 when the image cannot be analysed.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use memory_budget::{
    measure_cycles_per_reception, measure_peak_stack, Budget, BufferShape, Options, Report,
    Scenario,
};

#[derive(Parser, Debug)]
#[command(
    version,
    about = "Check a Kilobot firmware ELF against the robot's flash and RAM budget"
)]
struct Cli {
    /// The firmware ELF (as built by scripts/build-firmware.sh).
    elf: PathBuf,
    /// Print the report as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Bytes allowed for static RAM plus peak stack.
    #[arg(long, default_value_t = Budget::KILOBOT_RAM)]
    ram_budget: u64,
    /// Bytes allowed for flash (.text + .data).
    #[arg(long, default_value_t = Budget::KILOBOT_FLASH)]
    flash_budget: u64,
    /// How many of the largest RAM symbols to list.
    #[arg(long, default_value_t = 8)]
    symbols: usize,
    /// Substring of the name of the static that holds the protocol buffer.
    #[arg(long, default_value = "ROBOT")]
    buffer_symbol: String,
    /// B_M the firmware was built with: the simulated run fills a buffer this large (255
    /// without it).
    #[arg(long)]
    buffer_capacity: Option<u16>,
    /// B_t the firmware was built with (0 for AN): compares the buffer static with the paper's
    /// B_M (B_t + 1) bits.
    #[arg(long, requires = "buffer_capacity")]
    timeout_bits: Option<u8>,
    /// Check static RAM + (main program's deepest stack + largest interrupt frame) instead of
    /// the deepest stack the run reached.
    #[arg(long, conflicts_with = "no_stack")]
    interrupt_bound: bool,
    /// Skip the simavr run: the RAM check then covers static RAM only.
    #[arg(long)]
    no_stack: bool,
    /// Quorum frames to time the main loop's reception with in simavr (0: none).
    #[arg(long, default_value_t = 1000)]
    reception_frames: u32,
}

/// Without B_M, the scenario fills the largest buffer qs-core allows.
const LARGEST_BUFFER: u16 = 255;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let options = Options {
        budget: Budget {
            ram_bytes: cli.ram_budget,
            flash_bytes: cli.flash_budget,
        },
        largest_symbols: cli.symbols,
        interrupt_bound: cli.interrupt_bound,
        buffer: cli
            .buffer_capacity
            .zip(cli.timeout_bits)
            .map(|(capacity, timeout_bits)| {
                (
                    cli.buffer_symbol.clone(),
                    BufferShape {
                        capacity,
                        timeout_bits,
                    },
                )
            }),
    };
    let stack = if cli.no_stack {
        None
    } else {
        let scenario = Scenario::worst_case(cli.buffer_capacity.unwrap_or(LARGEST_BUFFER));
        match measure_peak_stack(&cli.elf, &scenario) {
            Ok(stack) => Some(stack),
            Err(e) => {
                eprintln!("memory-budget: {e}");
                return ExitCode::from(2);
            }
        }
    };
    let mut report = match Report::build(&cli.elf, &options, stack) {
        Ok(report) => report,
        Err(e) => {
            eprintln!("memory-budget: {e}");
            return ExitCode::from(2);
        }
    };
    if cli.reception_frames > 0 && !cli.no_stack {
        match measure_cycles_per_reception(&cli.elf, 7, cli.reception_frames, 0x5EED) {
            Ok(r) => report = report.with_reception(r),
            Err(e) => {
                eprintln!("memory-budget: {e}");
                return ExitCode::from(2);
            }
        }
    }
    if cli.json {
        match serde_json::to_string_pretty(&report) {
            Ok(json) => println!("{json}"),
            Err(e) => {
                eprintln!("memory-budget: cannot write JSON: {e}");
                return ExitCode::from(2);
            }
        }
    } else {
        print!("{}", report.table());
    }
    if report.holds() {
        ExitCode::SUCCESS
    } else {
        for breach in &report.breaches {
            eprintln!("memory-budget: budget broken: {breach}");
        }
        ExitCode::from(1)
    }
}
