//! The Kilobot budget on the real firmware: built with scripts/build-firmware.sh for N = 25 and
//! N = 100 (B_M = N - 1) with each protocol, run through memory-budget's worst case in simavr,
//! and checked against the default budget (static RAM + peak stack <= 1024 B, flash <= 28,672 B).
//!
//! The builds are cached in target/kilobot-variants/memory-budget-* (one shared cargo directory,
//! memory-budget-cargo).

use std::collections::HashMap;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::{Mutex, OnceLock};

use integration_tests::firmware::repo_root;
use memory_budget::{measure_peak_stack, BufferShape, Options, Report, Scenario};

const PROTOCOLS: [&str; 3] = qs_core::abi::PROTOCOL_NAMES;
/// B_t of every variant (the firmware's default): entries are u16 words.
const TIMEOUT_BITS: u8 = 8;
/// The firmware's static behaviour, which holds the buffer.
const BUFFER_STATIC: &str = "ROBOT";

/// Builds one variant with scripts/build-firmware.sh into
/// target/kilobot-variants/memory-budget-PROTOCOL-nN. The variants share one cargo directory, so
/// core and the drivers' dependencies are built once and a variant costs only the firmware
/// crate (seconds); builds are serialised, as they would block on that directory anyway.
fn elf(protocol: &str, robots: u16) -> PathBuf {
    static BUILDING: Mutex<()> = Mutex::new(());
    let _one_at_a_time = BUILDING.lock().unwrap_or_else(|e| e.into_inner());
    let root = repo_root();
    let variants = root.join("target/kilobot-variants");
    let out = variants.join(format!("memory-budget-{protocol}-n{robots}"));
    let status = Command::new(root.join("scripts/build-firmware.sh"))
        .arg(&out)
        .env("FIRMWARE_TARGET_DIR", variants.join("memory-budget-cargo"))
        .env("QS_PROTOCOL", protocol)
        .env("QS_BUFFER", (robots - 1).to_string())
        .env("QS_TIMEOUT_BITS", TIMEOUT_BITS.to_string())
        .stdout(Stdio::null())
        .status()
        .expect("run scripts/build-firmware.sh");
    assert!(
        status.success(),
        "firmware build {protocol} N={robots} failed"
    );
    out.join("firmware-kilobot.elf")
}

/// The report of one variant, measured once per test process.
fn report(protocol: &'static str, robots: u16) -> Report {
    static REPORTS: OnceLock<Mutex<HashMap<(&'static str, u16), Report>>> = OnceLock::new();
    let reports = REPORTS.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(r) = reports
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .get(&(protocol, robots))
    {
        return r.clone();
    }
    let elf = elf(protocol, robots);
    let stack = measure_peak_stack(&elf, &Scenario::worst_case(robots - 1))
        .unwrap_or_else(|e| panic!("{protocol} N={robots}: {e}"));
    // AN stores no timeout: the paper's figure is B_M bits.
    let timeout_bits = if protocol == "an" { 0 } else { TIMEOUT_BITS };
    let shape = BufferShape {
        capacity: robots - 1,
        timeout_bits,
    };
    let options = Options {
        buffer: Some((BUFFER_STATIC.into(), shape)),
        ..Options::default()
    };
    let report = Report::build(&elf, &options, Some(stack))
        .unwrap_or_else(|e| panic!("{protocol} N={robots}: {e}"));
    println!("{protocol} N={robots}: {}", report.table());
    reports
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .insert((protocol, robots), report.clone());
    report
}

fn assert_budget_holds(protocol: &'static str, robots: u16) {
    let r = report(protocol, robots);
    let breaches: Vec<String> = r.breaches.iter().map(|b| b.to_string()).collect();
    assert!(r.holds(), "{protocol} N={robots}: {}", breaches.join("; "));
    let stack = r.peak_stack.as_ref().unwrap();
    // The run reached the worst case (measure_peak_stack refuses otherwise) and the stack is
    // a plausible figure: deeper than one interrupt frame, shallower than the free SRAM.
    assert!(stack.frames_received >= robots - 1);
    assert!(
        stack.bytes > 32 && stack.bytes < 2048 - r.usage.static_ram,
        "{}",
        r.table()
    );
}

#[test]
fn an_fits_for_25_robots() {
    assert_budget_holds("an", 25);
}

#[test]
fn an_fits_for_100_robots() {
    assert_budget_holds("an", 100);
}

#[test]
fn an_t_fits_for_25_robots() {
    assert_budget_holds("an-t", 25);
}

#[test]
fn an_t_fits_for_100_robots() {
    assert_budget_holds("an-t", 100);
}

#[test]
fn an_tk_fits_for_25_robots() {
    assert_budget_holds("an-tk", 25);
}

#[test]
fn an_tk_fits_for_100_robots() {
    assert_budget_holds("an-tk", 100);
}

/// The buffer is in the measured figures (static or stack, wherever the firmware keeps it):
/// 75 more entries of at least one byte each (B_t = 8 by default: two bytes) show up in RAM.
#[test]
fn the_buffer_grows_the_measured_ram_with_b_m() {
    for protocol in PROTOCOLS {
        let small = report(protocol, 25).usage.ram();
        let large = report(protocol, 100).usage.ram();
        assert!(
            large >= small + 75,
            "{protocol}: N=25 {small} B, N=100 {large} B"
        );
    }
}

/// The buffer static grows by exactly one two-byte word per extra entry (B_t = 8 needs u16),
/// and holds at least the paper's B_M (B_t + 1) bits.
#[test]
fn the_buffer_static_costs_one_word_per_entry() {
    for protocol in PROTOCOLS {
        let small = report(protocol, 25).protocol_buffer.unwrap();
        let large = report(protocol, 100).protocol_buffer.unwrap();
        assert_eq!(
            large.bytes - small.bytes,
            75 * 2,
            "{protocol}: {small:?} {large:?}"
        );
        for b in [&small, &large] {
            assert!(b.overhead_bytes >= 0, "{protocol}: {b:?}");
        }
    }
}

#[test]
fn cycles_per_reception_are_measured_on_the_default_image() {
    let elf = integration_tests::firmware::default_elf();
    // The measure: the worst of 1,000 random quorum frames (about 2 s in simavr).
    let r = memory_budget::measure_cycles_per_reception(&elf, 7, 1_000, 0x5EED).expect("measured");
    assert!(r.frames >= 900, "{r:?}");
    assert!(r.mean > 1_000 && r.mean <= r.worst, "{r:?}");
    // The default build's worst was 9,646 before the reception work, 3,686 before the last
    // round, now 3,343 (firmware-kilobot/README.md): the target holds.
    assert!(
        r.worst <= memory_budget::reception::TARGET_CYCLES,
        "{r:?} above the target"
    );
}
