//! The figures of one firmware image against its budget, as a table or as JSON.

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use crate::budget::{Breach, Budget, Usage};
use crate::buffer::{BufferReport, BufferShape};
use crate::elf::{ElfMemory, RamSymbol, SectionSizes};
use crate::error::Error;
use crate::reception::{ReceptionCycles, TARGET_CYCLES};
use crate::stack::StackReport;

/// What to look at besides the sections.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Options {
    pub budget: Budget,
    /// How many of the largest RAM symbols to list.
    pub largest_symbols: usize,
    /// Substring of the protocol buffer's static, and the buffer's B_M and B_t: compared only
    /// when given.
    pub buffer: Option<(String, BufferShape)>,
    /// Check the stack as if the largest interrupt frame landed on the main program's deepest
    /// point, instead of the deepest stack the run reached.
    pub interrupt_bound: bool,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            budget: Budget::default(),
            largest_symbols: 8,
            buffer: None,
            interrupt_bound: false,
        }
    }
}

/// The memory report of one image.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Report {
    pub elf: String,
    pub sections: SectionSizes,
    pub usage: Usage,
    pub budget: Budget,
    /// Bytes of `.data` that are compiler-generated constants (see [`ElfMemory::constants_in_ram`]).
    pub constants_in_ram: u64,
    pub largest_ram_symbols: Vec<RamSymbol>,
    /// How many functions the table lists by stack depth.
    #[serde(skip)]
    largest_symbols: usize,
    pub protocol_buffer: Option<BufferReport>,
    pub peak_stack: Option<StackReport>,
    /// The main loop's worst cycles for one received quorum frame, when measured (see
    /// [`crate::reception`]).
    pub cycles_per_reception: Option<u64>,
    /// That measurement in full.
    pub reception: Option<ReceptionCycles>,
    /// Every limit that does not hold; the budget holds when empty.
    pub breaches: Vec<Breach>,
}

impl Report {
    /// Reads `elf` and checks it against `options`; `stack` is the peak-stack measurement, if made.
    pub fn build(
        elf: &Path,
        options: &Options,
        stack: Option<StackReport>,
    ) -> Result<Report, Error> {
        let image = std::fs::read(elf).map_err(|e| Error::Io(elf.to_path_buf(), e))?;
        let memory = ElfMemory::parse(&image)?;
        Report::from_memory(elf.display().to_string(), &memory, options, stack)
    }

    /// Checks already-parsed figures against `options`.
    pub fn from_memory(
        elf: String,
        memory: &ElfMemory,
        options: &Options,
        stack: Option<StackReport>,
    ) -> Result<Report, Error> {
        let protocol_buffer = match &options.buffer {
            Some((pattern, shape)) => Some(BufferReport::find(memory, pattern, *shape)?),
            None => None,
        };
        let usage = Usage {
            flash: memory.sections.flash(),
            static_ram: memory.sections.static_ram(),
            peak_stack: stack.as_ref().map(|s| {
                if options.interrupt_bound {
                    s.bytes.max(s.interrupt_bound())
                } else {
                    s.bytes
                }
            }),
        };
        Ok(Report {
            elf,
            sections: memory.sections,
            usage,
            budget: options.budget,
            constants_in_ram: memory.constants_in_ram(),
            largest_ram_symbols: memory
                .ram_symbols
                .iter()
                .take(options.largest_symbols)
                .cloned()
                .collect(),
            largest_symbols: options.largest_symbols,
            protocol_buffer,
            peak_stack: stack,
            cycles_per_reception: None,
            reception: None,
            breaches: options.budget.check(&usage),
        })
    }

    /// Adds a reception-cycles measurement.
    pub fn with_reception(mut self, reception: ReceptionCycles) -> Report {
        self.cycles_per_reception = Some(reception.worst);
        self.reception = Some(reception);
        self
    }

    /// Whether every limit holds.
    pub fn holds(&self) -> bool {
        self.breaches.is_empty()
    }

    /// The human-readable report.
    pub fn table(&self) -> String {
        let s = &self.sections;
        let u = &self.usage;
        let mut out = String::new();
        let _ = writeln!(out, "memory budget of {}", self.elf);
        let _ = writeln!(
            out,
            "  {:<34} {:>6} B   (.text {} + .data {})",
            "flash", u.flash, s.text, s.data
        );
        let _ = writeln!(
            out,
            "  {:<34} {:>6} B",
            "flash budget", self.budget.flash_bytes
        );
        let _ = writeln!(
            out,
            "  {:<34} {:>6} B   (.data {} + .bss {} + .noinit {})",
            "static RAM", u.static_ram, s.data, s.bss, s.noinit
        );
        if self.constants_in_ram > 0 {
            let _ = writeln!(
                out,
                "  {:<34} {:>6} B   (rustc's read-only data lands in .data on AVR)",
                "  of which constants copied to RAM", self.constants_in_ram
            );
        }
        match &self.peak_stack {
            Some(stack) => {
                let _ = writeln!(
                    out,
                    "  {:<34} {:>6} B   (min SP 0x{:03X}; {} ms after RUN, {} frames in, {} sent)",
                    "peak stack",
                    stack.bytes,
                    stack.min_sp,
                    stack.scenario.duration_ms,
                    stack.frames_received,
                    stack.frames_sent
                );
                let _ = writeln!(
                    out,
                    "    deepest at 0x{:04X} in {}",
                    stack.deepest_pc,
                    stack.deepest_function.as_deref().unwrap_or("?")
                );
                let _ = writeln!(
                    out,
                    "    main program {} B; largest interrupt frame {} B (vector {}); both at once {} B",
                    stack.main_bytes,
                    stack.handler_bytes,
                    stack.handler_vector,
                    stack.interrupt_bound()
                );
                for f in stack.depth_by_function.iter().take(self.largest_symbols) {
                    let _ = writeln!(out, "    {:>5} B deep in {}", f.bytes, f.function);
                }
                let label = if u.peak_stack == Some(stack.bytes) {
                    "static RAM + peak stack"
                } else {
                    "static RAM + interrupt bound"
                };
                let _ = writeln!(out, "  {:<34} {:>6} B", label, u.ram());
            }
            None => {
                let _ = writeln!(
                    out,
                    "  {:<34} {:>6}     (not measured: RAM check covers static RAM only)",
                    "peak stack", "-"
                );
            }
        }
        let _ = writeln!(out, "  {:<34} {:>6} B", "RAM budget", self.budget.ram_bytes);
        if let Some(r) = &self.reception {
            let _ = writeln!(
                out,
                "  {:<34} {:>6}     (worst of {} quorum frames, mean {}; target {})",
                "cycles per reception", r.worst, r.frames, r.mean, TARGET_CYCLES
            );
        }
        if let Some(b) = &self.protocol_buffer {
            let _ = writeln!(
                out,
                "  {:<34} {:>6} B   (paper: B_M {} x (B_t {} + 1) = {} bits = {} B; overhead {:+} B)",
                "protocol buffer static",
                b.bytes,
                b.shape.capacity,
                b.shape.timeout_bits,
                b.paper_bits,
                b.paper_bytes,
                b.overhead_bytes
            );
            let _ = writeln!(out, "    symbol {}", b.symbol);
        }
        if !self.largest_ram_symbols.is_empty() {
            let _ = writeln!(out, "  largest RAM symbols:");
            for sym in &self.largest_ram_symbols {
                let _ = writeln!(
                    out,
                    "    {:>5} B  0x{:03X} {:<7} {}",
                    sym.size, sym.address, sym.section, sym.name
                );
            }
        }
        if self.holds() {
            let _ = writeln!(out, "budget holds");
        } else {
            for breach in &self.breaches {
                let _ = writeln!(out, "BUDGET BROKEN: {breach}");
            }
        }
        out
    }
}
