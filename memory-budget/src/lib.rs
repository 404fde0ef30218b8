//! Measures a Kilobot firmware image against the robot's memory budget.
//!
//! Flash and static RAM come from the ELF's sections (the figures `avr-size --format=avr`
//! prints); the largest RAM statics and the protocol buffer come from its symbol table; the peak
//! stack comes from running the image in simavr through a scripted worst case. The budget holds
//! when flash fits below the bootloader and static RAM plus peak stack fit in 1 KiB.

pub mod budget;
pub mod buffer;
pub mod elf;
pub mod error;
pub mod reception;
pub mod report;
pub mod stack;

pub use budget::{Breach, Budget, Usage};
pub use buffer::{BufferReport, BufferShape};
pub use elf::{ElfMemory, RamSymbol, SectionSizes};
pub use error::Error;
pub use reception::{measure_cycles_per_reception, next_quorum_frame, ReceptionCycles};
pub use report::{Options, Report};
pub use stack::{measure_peak_stack, Scenario, StackReport, StackWatch, RAMEND};
