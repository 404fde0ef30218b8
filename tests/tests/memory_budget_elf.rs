//! memory-budget's ELF figures against avr-size, on AVR images built here with avr-gcc from C
//! programs whose statics have known sizes.

use std::path::{Path, PathBuf};
use std::process::Command;

use memory_budget::{Breach, Budget, BufferShape, ElfMemory, Error, Options, Report};

/// Compiles `source` for the ATmega328P at -Os into `dir/name.elf`.
fn avr_gcc(dir: &Path, name: &str, source: &str) -> PathBuf {
    let c = dir.join(format!("{name}.c"));
    let elf = dir.join(format!("{name}.elf"));
    std::fs::write(&c, source).unwrap();
    let out = Command::new("avr-gcc")
        .args(["-mmcu=atmega328p", "-Os", "-o"])
        .arg(&elf)
        .arg(&c)
        .output()
        .expect("avr-gcc must be installed (scripts/setup.sh)");
    assert!(
        out.status.success(),
        "avr-gcc failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    elf
}

/// avr-size's (Program, Data) byte counts.
fn avr_size(elf: &Path) -> (u64, u64) {
    let out = Command::new("avr-size")
        .args(["--format=avr", "--mcu=atmega328p"])
        .arg(elf)
        .output()
        .expect("avr-size must be installed (scripts/setup.sh)");
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let bytes_after = |label: &str| -> u64 {
        let line = text
            .lines()
            .find(|l| l.starts_with(label))
            .unwrap_or_else(|| panic!("{label} in {text}"));
        line[label.len()..]
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    (bytes_after("Program:"), bytes_after("Data:"))
}

const KNOWN_STATICS: &str = r#"
#include <stdint.h>
volatile uint8_t big_array[200];
uint16_t initialised[10] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
__attribute__((section(".noinit"))) volatile uint8_t kept_over_reset[33];
volatile uint8_t QUORUM_SENSOR[103];
int main(void) {
    for (uint8_t i = 0; i < 200; i++) big_array[i] = i + initialised[i % 10];
    kept_over_reset[3] = big_array[7];
    QUORUM_SENSOR[102] = kept_over_reset[3];
    return 0;
}
"#;

#[test]
fn sections_and_totals_match_avr_size() {
    let dir = tempfile::tempdir().unwrap();
    let elf = avr_gcc(dir.path(), "known", KNOWN_STATICS);
    let memory = ElfMemory::parse(&std::fs::read(&elf).unwrap()).unwrap();

    let (program, data) = avr_size(&elf);
    assert_eq!(
        memory.sections.flash(),
        program,
        "flash vs avr-size Program"
    );
    assert_eq!(
        memory.sections.static_ram(),
        data,
        "static RAM vs avr-size Data"
    );

    assert_eq!(
        memory.sections.data, 20,
        ".data holds the ten initialised u16"
    );
    assert_eq!(memory.sections.noinit, 33);
    // .bss holds big_array and QUORUM_SENSOR (plus nothing else in this program).
    assert_eq!(memory.sections.bss, 200 + 103);
    assert!(memory.sections.text > 0);
}

#[test]
fn largest_ram_symbols_come_first_with_data_space_addresses() {
    let dir = tempfile::tempdir().unwrap();
    let elf = avr_gcc(dir.path(), "known", KNOWN_STATICS);
    let memory = ElfMemory::parse(&std::fs::read(&elf).unwrap()).unwrap();

    let names: Vec<(&str, u64, &str)> = memory
        .ram_symbols
        .iter()
        .map(|s| (s.name.as_str(), s.size, s.section.as_str()))
        .collect();
    assert_eq!(
        &names[..4],
        &[
            ("big_array", 200, ".bss"),
            ("QUORUM_SENSOR", 103, ".bss"),
            ("kept_over_reset", 33, ".noinit"),
            ("initialised", 20, ".data"),
        ]
    );
    for sym in &memory.ram_symbols {
        assert!(
            (0x100..=0x8FF).contains(&sym.address),
            "{} at 0x{:X}",
            sym.name,
            sym.address
        );
    }
    // .data is laid out first, at the bottom of SRAM.
    assert_eq!(memory.ram_symbols[3].address, 0x100);
}

#[test]
fn protocol_buffer_is_compared_with_the_paper_figure() {
    let dir = tempfile::tempdir().unwrap();
    let elf = avr_gcc(dir.path(), "known", KNOWN_STATICS);
    let shape = BufferShape {
        capacity: 99,
        timeout_bits: 7,
    };
    let options = Options {
        buffer: Some(("SENSOR".into(), shape)),
        ..Options::default()
    };
    let report = Report::build(&elf, &options, None).unwrap();
    let buffer = report.protocol_buffer.as_ref().unwrap();
    assert_eq!(buffer.symbol, "QUORUM_SENSOR");
    assert_eq!(buffer.bytes, 103);
    assert_eq!(buffer.paper_bits, 99 * 8);
    assert_eq!(buffer.paper_bytes, 99);
    assert_eq!(buffer.overhead_bytes, 4);

    let options = Options {
        buffer: Some(("BEHAVIOUR".into(), shape)),
        ..Options::default()
    };
    assert!(
        matches!(Report::build(&elf, &options, None), Err(Error::BufferSymbolMissing(p)) if p == "BEHAVIOUR")
    );
}

#[test]
fn breaks_name_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    let elf = avr_gcc(dir.path(), "known", KNOWN_STATICS);
    let (program, data) = avr_size(&elf);

    // Exactly at the limits: holds.
    let exact = Options {
        budget: Budget {
            ram_bytes: data,
            flash_bytes: program,
        },
        ..Options::default()
    };
    assert!(Report::build(&elf, &exact, None).unwrap().holds());

    // One byte below each: both named.
    let tight = Options {
        budget: Budget {
            ram_bytes: data - 1,
            flash_bytes: program - 1,
        },
        ..Options::default()
    };
    let report = Report::build(&elf, &tight, None).unwrap();
    assert_eq!(
        report.breaches,
        vec![
            Breach::Flash {
                used: program,
                budget: program - 1
            },
            Breach::Ram {
                static_ram: data,
                peak_stack: None,
                used: data,
                budget: data - 1
            },
        ]
    );
    assert!(report.table().contains("BUDGET BROKEN: flash"));
    assert!(report.table().contains("BUDGET BROKEN: RAM"));

    // A measured stack counts on top of static RAM.
    let stack = memory_budget::StackReport::from_min_sp(
        0x8FF - 40,
        memory_budget::Scenario::worst_case(99),
    );
    assert_eq!(stack.bytes, 40);
    let fits_static_only = Options {
        budget: Budget {
            ram_bytes: data + 39,
            flash_bytes: program,
        },
        ..Options::default()
    };
    let report = Report::build(&elf, &fits_static_only, Some(stack)).unwrap();
    assert_eq!(
        report.breaches,
        vec![Breach::Ram {
            static_ram: data,
            peak_stack: Some(40),
            used: data + 40,
            budget: data + 39
        }]
    );
}

#[test]
fn an_image_too_big_for_the_kilobot_breaks_the_default_budget() {
    let dir = tempfile::tempdir().unwrap();
    let elf = avr_gcc(
        dir.path(),
        "big",
        r#"
#include <stdint.h>
#include <avr/pgmspace.h>
const uint8_t table[30000] PROGMEM = {1};
volatile uint8_t ram_hog[1100];
int main(void) { ram_hog[5] = pgm_read_byte(&table[ram_hog[4]]); return 0; }
"#,
    );
    let report = Report::build(&elf, &Options::default(), None).unwrap();
    let (program, data) = avr_size(&elf);
    assert!(program > 30_000);
    assert_eq!(
        report.breaches,
        vec![
            Breach::Flash {
                used: program,
                budget: 24_576
            },
            Breach::Ram {
                static_ram: data,
                peak_stack: None,
                used: data,
                budget: 1024
            },
        ]
    );
}

#[test]
fn a_non_avr_image_is_refused() {
    let me = std::env::current_exe().unwrap();
    let image = std::fs::read(me).unwrap();
    assert!(matches!(ElfMemory::parse(&image), Err(Error::Elf(_))));
    assert!(matches!(
        ElfMemory::parse(b"not an ELF"),
        Err(Error::Elf(_))
    ));
}

/// Address and size of a symbol as avr-nm reports it.
fn avr_nm(elf: &Path, name: &str) -> (u32, u32) {
    let out = Command::new("avr-nm")
        .arg("-S")
        .arg(elf)
        .output()
        .expect("avr-nm (binutils-avr)");
    let text = String::from_utf8(out.stdout).unwrap();
    let line = text
        .lines()
        .find(|l| l.ends_with(&format!(" {name}")))
        .unwrap_or_else(|| panic!("{name}: {text}"));
    let f: Vec<&str> = line.split_whitespace().collect();
    (
        u32::from_str_radix(f[0], 16).unwrap(),
        u32::from_str_radix(f[1], 16).unwrap(),
    )
}

#[test]
fn code_addresses_are_named_including_libgcc_routines() {
    let dir = tempfile::tempdir().unwrap();
    let elf = avr_gcc(dir.path(), "known", KNOWN_STATICS);
    let functions = memory_budget::elf::FunctionMap::from_image(&std::fs::read(&elf).unwrap());
    // main is C; __udivmodqi4 (for `i % 10`) is an untyped assembly symbol of libgcc.
    for name in ["main", "__udivmodqi4"] {
        let (address, size) = avr_nm(&elf, name);
        for pc in [address, address + size / 2, address + size - 2] {
            let i = functions
                .index_of(pc)
                .unwrap_or_else(|| panic!("{name} at 0x{pc:X}"));
            assert_eq!(functions.name(i), name);
        }
        let after = functions
            .index_of(address + size)
            .map(|i| functions.name(i).to_owned());
        assert_ne!(after.as_deref(), Some(name));
    }
}
