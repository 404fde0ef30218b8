//! The firmware image: no panic path, flash below the bootloader, build-time parameters, the
//! same bytes from any checkout path.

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

/// While cargo hashed qs-core's absolute path (before the link firmware-kilobot/qs-core),
/// checkouts at these two paths under the temporary directory gave images that differ from each
/// other from byte 3,315 on, so the test fails without the link.
const OTHER_CHECKOUTS: [&str; 2] = ["qs-firmware-checkout/a", "qs-firmware-checkout/c"];

/// A copy of the repository's files at `dir`, removed when dropped (also when the test fails).
struct Checkout {
    dir: std::path::PathBuf,
}

impl Checkout {
    /// Every file git knows here, tracked or not yet (ignored ones aside), links as links.
    fn copy_to(dir: std::path::PathBuf) -> Checkout {
        let root = repo_root();
        let _ = std::fs::remove_dir_all(&dir);
        let listed = std::process::Command::new("git")
            .args([
                "ls-files",
                "-z",
                "--cached",
                "--others",
                "--exclude-standard",
            ])
            .current_dir(&root)
            .output()
            .expect("run git ls-files");
        assert!(listed.status.success(), "git ls-files failed");
        let checkout = Checkout { dir };
        for name in listed.stdout.split(|&b| b == 0).filter(|n| !n.is_empty()) {
            let name = std::str::from_utf8(name).unwrap();
            let (from, to) = (root.join(name), checkout.dir.join(name));
            let Ok(meta) = std::fs::symlink_metadata(&from) else {
                continue; // deleted in the working tree
            };
            std::fs::create_dir_all(to.parent().unwrap()).unwrap();
            if meta.file_type().is_symlink() {
                std::os::unix::fs::symlink(std::fs::read_link(&from).unwrap(), &to).unwrap();
            } else {
                std::fs::copy(&from, &to).unwrap();
            }
        }
        checkout
    }
}

impl Drop for Checkout {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The documented image is the same bytes whichever path the repository is checked out at, so
/// that a researcher's HEX can be compared with CI's or a colleague's byte for byte. (cargo
/// puts a path dependency's path into its crates' symbol hashes, and LTO orders the functions
/// by them; qs-core lies inside the firmware's workspace through a link, so the hashed path is
/// relative.)
#[test]
fn the_image_does_not_depend_on_the_checkout_path() {
    let here = std::fs::read(default_elf().with_extension("hex")).unwrap();
    for name in OTHER_CHECKOUTS {
        let checkout = Checkout::copy_to(std::env::temp_dir().join(name));
        let out = checkout.dir.join("target/kilobot");
        let status = std::process::Command::new(checkout.dir.join("scripts/build-firmware.sh"))
            .arg(&out)
            .env(
                "FIRMWARE_TARGET_DIR",
                checkout.dir.join("firmware-kilobot/target"),
            )
            .env_remove("FIRMWARE_FEATURES")
            .status()
            .expect("run the copy's scripts/build-firmware.sh");
        assert!(
            status.success(),
            "firmware build at {}",
            checkout.dir.display()
        );
        let there = std::fs::read(out.join("firmware-kilobot.hex")).unwrap();
        let first = here.iter().zip(&there).position(|(a, b)| a != b);
        assert!(
            here == there,
            "the HEX built at {} differs from {}'s (lengths {} and {}, first difference at byte {})",
            checkout.dir.display(),
            repo_root().display(),
            there.len(),
            here.len(),
            first.map_or("none: one is a prefix of the other".into(), |p| (p + 1).to_string())
        );
    }
}

/// qs-core's manifest writes out what the other members inherit (the firmware's workspace
/// reads it through its link and has nothing to inherit from): the same values.
#[test]
fn qs_core_manifest_matches_the_workspace_package() {
    let read = |p: &str| std::fs::read_to_string(repo_root().join(p)).unwrap();
    let (root, qs_core) = (read("Cargo.toml"), read("qs-core/Cargo.toml"));
    let value = |text: &str, section: &str, key: &str| -> String {
        let start = text.find(section).unwrap_or_else(|| panic!("{section}")) + section.len();
        let body = &text[start..];
        let body = &body[..body.find("\n[").unwrap_or(body.len())];
        body.lines()
            .find_map(|l| l.strip_prefix(key)?.trim_start().strip_prefix('='))
            .map(|v| v.trim().to_string())
            .unwrap_or_else(|| panic!("{key} in {section}"))
    };
    for key in ["version", "edition", "rust-version", "license"] {
        assert_eq!(
            value(&qs_core, "[package]", key),
            value(&root, "[workspace.package]", key),
            "qs-core's {key}"
        );
    }
}
