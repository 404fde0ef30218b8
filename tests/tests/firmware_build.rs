//! The firmware image: no panic path, flash below the bootloader, build-time parameters.

use integration_tests::firmware::{
    boot, build, build_command, default_elf, probe, repo_root, start_running, TICK_CYCLES,
};
use object::{Object, ObjectSection};
use qs_core::frame::QuorumMessage;
use simavr_kilobot::waveform::decode;
use simavr_kilobot::EepromImage;

/// Symbols of core's panic machinery. With `panic = "abort"` a reachable panic still links
/// `core::panicking::*` (or `unwrap_failed`, `panic_bounds_check`...) and the handler
/// (`rust_begin_unwind`); LTO drops them only when no code path can reach them.
const PANIC_MARKERS: [&str; 6] = [
    "panicking",
    "panic_fmt",
    "rust_begin_unwind",
    "unwrap_failed",
    "panic_bounds_check",
    "expect_failed",
];

#[test]
fn no_panic_path_is_linked() {
    let names = simavr_kilobot::symbol_names(&default_elf()).unwrap();
    assert!(names.len() > 50, "the ELF keeps its symbol table");
    let panics: Vec<_> = names
        .iter()
        .filter(|n| PANIC_MARKERS.iter().any(|m| n.contains(m)))
        .collect();
    assert!(
        panics.is_empty(),
        "panic paths linked into the firmware: {panics:?}"
    );
}

/// The default image's flash bound: issue 12's 16 KiB. The build links only its own walk and
/// transmit timing (`qs_core::Variants`) and estimates distances only in the probe-frames build
/// (16,134 B when last measured: firmware-kilobot/README.md).
const DEFAULT_IMAGE_TARGET: u64 = 16 * 1024;

#[test]
fn flash_image_ends_where_kilolibs_boot_lands_and_within_its_bound() {
    let elf = default_elf();
    let data = std::fs::read(&elf).unwrap();
    let file = object::File::parse(&*data).unwrap();
    let size = |name: &str| file.section_by_name(name).map(|s| s.size()).unwrap_or(0);
    let flash = size(".text") + size(".data");
    let ram = size(".data") + size(".bss");
    println!("flash (.text + .data) {flash} B, static RAM (.data + .bss) {ram} B");
    let limit = memory_budget::Budget::KILOBOT_FLASH;
    assert_eq!(limit, 0x6000);
    assert!(
        flash <= limit,
        "flash {flash} ends past 0x6000, where kilolib's BOOT lands"
    );
    assert!(flash <= DEFAULT_IMAGE_TARGET, "flash {flash} above 16 KiB");
    assert!(ram < 1024, "static RAM {ram}");
    // The HEX next to it holds the same bytes (records below 0x6000 only).
    let hex = std::fs::read_to_string(elf.with_extension("hex")).unwrap();
    let mut bytes = 0u64;
    for line in hex.lines() {
        let count = u64::from_str_radix(&line[1..3], 16).unwrap();
        let addr = u64::from_str_radix(&line[3..7], 16).unwrap();
        if &line[7..9] == "00" {
            assert!(addr + count <= limit);
            bytes += count;
        }
    }
    assert_eq!(bytes, flash);
}

#[test]
fn build_script_and_memory_budget_share_one_flash_limit() {
    let script = std::fs::read_to_string(repo_root().join("scripts/build-firmware.sh")).unwrap();
    let line = script
        .lines()
        .find(|l| l.starts_with("flash_limit="))
        .expect("flash_limit= line");
    let limit: u64 = line["flash_limit=".len()..].trim().parse().unwrap();
    assert_eq!(limit, memory_budget::Budget::KILOBOT_FLASH);
}

#[test]
fn build_time_parameters_reach_the_firmware() {
    // AN with B_M = 10, committed: a different behaviour size and the commitment bit set.
    let elf = build(
        "an-b10-committed",
        &[
            ("QS_PROTOCOL", "an"),
            ("QS_BUFFER", "10"),
            ("QS_COMMITTED", "1"),
            ("QS_TX_PERIOD_TICKS", "8"),
        ],
    );
    let default = probe(&boot(&default_elf(), &EepromImage::calibrated(1)));
    let mut kb = boot(&elf, &EepromImage::calibrated(1));
    assert!(start_running(&mut kb));
    let p = probe(&kb);
    assert!(
        p.robot_size < default.robot_size,
        "B_M 10 vs 20: {} vs {}",
        p.robot_size,
        default.robot_size
    );
    kb.run_cycles(30 * TICK_CYCLES);
    let frames = decode(&kb.pin_edges('B', 0)).unwrap();
    assert!(frames.len() >= 3);
    assert!(frames
        .iter()
        .all(|f| f.bytes == *QuorumMessage { committed: true }.encode().bytes()));
    let period = (frames[1].start - frames[0].start + TICK_CYCLES / 2) / TICK_CYCLES;
    assert_eq!(period, 8);
}

#[test]
fn rejected_parameters_fail_the_build_with_the_reason() {
    // k must be below B_M: RobotParams::validate runs at compile time.
    let out = repo_root().join("target/kilobot-variants/rejected");
    let result = build_command(
        &out,
        true,
        &[
            ("QS_PROTOCOL", "an-tk"),
            ("QS_K", "25"),
            ("QS_BUFFER", "20"),
        ],
    )
    .output()
    .unwrap();
    assert!(!result.status.success(), "k = 25 >= B_M = 20 built");
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("RobotParams::validate"), "{stderr}");
    // A value that does not parse names the variable.
    let result = build_command(&out, true, &[("QS_TAU_PERCENT", "half")])
        .output()
        .unwrap();
    assert!(!result.status.success());
    assert!(String::from_utf8_lossy(&result.stderr).contains("QS_TAU_PERCENT"));
}
