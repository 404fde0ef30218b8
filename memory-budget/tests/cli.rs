//! The binary's exit status, messages and JSON on AVR images built here with avr-gcc.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn avr_gcc(dir: &Path, source: &str) -> PathBuf {
    let c = dir.join("prog.c");
    let elf = dir.join("prog.elf");
    std::fs::write(&c, source).unwrap();
    let out = Command::new("avr-gcc")
        .args(["-mmcu=atmega328p", "-Os", "-o"])
        .arg(&elf)
        .arg(&c)
        .output()
        .expect("avr-gcc must be installed (scripts/setup.sh)");
    assert!(
        out.status.success(),
        "avr-gcc: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    elf
}

/// Runs the binary on `elf` without the simavr run (these images are not Kilobot firmware).
fn memory_budget(args: &[&str], elf: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_memory-budget"))
        .arg("--no-stack")
        .args(args)
        .arg(elf)
        .output()
        .unwrap()
}

const PROGRAM: &str = r#"
#include <stdint.h>
volatile uint8_t BEHAVIOUR_STATE[120];
uint8_t seeds[4] = {1, 2, 3, 4};
int main(void) { BEHAVIOUR_STATE[3] = seeds[BEHAVIOUR_STATE[2] & 3]; return 0; }
"#;

#[test]
fn table_and_success_when_the_budget_holds() {
    let dir = tempfile::tempdir().unwrap();
    let elf = avr_gcc(dir.path(), PROGRAM);
    let out = memory_budget(&[], &elf);
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(out.status.code(), Some(0), "{stdout}");
    assert!(
        stdout.contains(
            "static RAM                            124 B   (.data 4 + .bss 120 + .noinit 0)"
        ),
        "{stdout}"
    );
    assert!(
        stdout.contains("120 B  0x104 .bss    BEHAVIOUR_STATE"),
        "{stdout}"
    );
    assert!(stdout.contains("not measured"), "{stdout}");
    assert!(stdout.ends_with("budget holds\n"), "{stdout}");
}

#[test]
fn the_stack_run_refuses_an_image_that_is_not_the_firmware() {
    let dir = tempfile::tempdir().unwrap();
    let elf = avr_gcc(dir.path(), PROGRAM);
    let out = Command::new(env!("CARGO_BIN_EXE_memory-budget"))
        .arg(&elf)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(
        stderr.contains("peak-stack simulation failed") && stderr.contains("FW_PROBE"),
        "{stderr}"
    );
}

#[test]
fn exit_one_naming_what_broke() {
    let dir = tempfile::tempdir().unwrap();
    let elf = avr_gcc(dir.path(), PROGRAM);
    let out = memory_budget(&["--ram-budget", "100", "--flash-budget", "50000"], &elf);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(
        stderr
            .contains("budget broken: RAM: static 124 bytes alone exceed the budget 100 (24 over)"),
        "{stderr}"
    );
    assert!(!stderr.contains("flash"), "{stderr}");

    let out = memory_budget(&["--flash-budget", "10"], &elf);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8(out.stderr)
        .unwrap()
        .contains("budget broken: flash:"));
}

#[test]
fn json_report() {
    let dir = tempfile::tempdir().unwrap();
    let elf = avr_gcc(dir.path(), PROGRAM);
    let out = memory_budget(
        &[
            "--json",
            "--buffer-symbol",
            "BEHAVIOUR",
            "--buffer-capacity",
            "99",
            "--timeout-bits",
            "8",
        ],
        &elf,
    );
    assert_eq!(out.status.code(), Some(0));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["usage"]["static_ram"], 124);
    assert_eq!(json["sections"]["bss"], 120);
    assert_eq!(json["budget"]["ram_bytes"], 1024);
    assert_eq!(json["protocol_buffer"]["symbol"], "BEHAVIOUR_STATE");
    assert_eq!(json["protocol_buffer"]["paper_bytes"], 112);
    assert_eq!(json["protocol_buffer"]["overhead_bytes"], 8);
    assert_eq!(json["largest_ram_symbols"][0]["address"], 0x104);
    assert_eq!(json["breaches"], serde_json::json!([]));
}

#[test]
fn exit_two_on_what_cannot_be_analysed() {
    let dir = tempfile::tempdir().unwrap();
    let elf = avr_gcc(dir.path(), PROGRAM);
    let out = memory_budget(&["--buffer-capacity", "99", "--timeout-bits", "7"], &elf);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8(out.stderr).unwrap().contains("\"ROBOT\""));

    let missing = dir.path().join("missing.elf");
    let out = memory_budget(&[], &missing);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8(out.stderr)
        .unwrap()
        .contains("cannot read"));

    let c_source = dir.path().join("prog.c");
    let out = memory_budget(&[], &c_source);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8(out.stderr)
        .unwrap()
        .contains("bad firmware ELF"));
}

#[test]
fn buffer_capacity_alone_sizes_the_run_without_a_comparison() {
    let dir = tempfile::tempdir().unwrap();
    let elf = avr_gcc(dir.path(), PROGRAM);
    let out = memory_budget(&["--json", "--buffer-capacity", "24"], &elf);
    assert_eq!(out.status.code(), Some(0));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["protocol_buffer"], serde_json::Value::Null);
    // B_t without B_M is refused by the argument parser.
    let out = memory_budget(&["--timeout-bits", "8"], &elf);
    assert_eq!(out.status.code(), Some(2));
}
