//! Building and booting the Kilobot firmware for the simavr tests.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, OnceLock};

use qs_core::abi::{self, Probe};
use simavr_kilobot::{EepromImage, Kilobot};

pub use simavr_kilobot::TICK_CYCLES;

pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// Builds a firmware variant with `scripts/build-firmware.sh` (once per variant and process)
/// and returns its ELF. `name` "default" is the documented build at target/kilobot.
pub fn build(name: &str, env: &[(&str, &str)]) -> PathBuf {
    static BUILT: OnceLock<Mutex<Vec<(String, PathBuf)>>> = OnceLock::new();
    let built = BUILT.get_or_init(|| Mutex::new(Vec::new()));
    let mut built = built.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, p)) = built.iter().find(|(n, _)| n == name) {
        return p.clone();
    }
    let root = repo_root();
    let out = if name == "default" {
        root.join("target/kilobot")
    } else {
        root.join("target/kilobot-variants").join(name)
    };
    let status = build_command(&out, name != "default", env)
        .status()
        .expect("run scripts/build-firmware.sh");
    assert!(status.success(), "firmware build {name} failed");
    let elf = out.join("firmware-kilobot.elf");
    built.push((name.to_string(), elf.clone()));
    elf
}

/// `scripts/build-firmware.sh OUT` with `env`; variants share one cargo directory of their
/// own (only the firmware crate rebuilds between them), apart from the default build's.
pub fn build_command(out: &Path, variant: bool, env: &[(&str, &str)]) -> Command {
    let root = repo_root();
    let mut cmd = Command::new(root.join("scripts/build-firmware.sh"));
    cmd.arg(out);
    if variant {
        cmd.env(
            "FIRMWARE_TARGET_DIR",
            root.join("target/kilobot-variants/cargo"),
        );
    }
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd
}

/// The documented build.
pub fn default_elf() -> PathBuf {
    build("default", &[])
}

/// The documented parameters with the feature `probe-frames`: `FW_PROBE` also keeps the last
/// received frame, its amplitudes and distance (the default image drops the distance, which
/// the behaviour never reads).
pub fn probe_frames_elf() -> PathBuf {
    build("probe-frames", &[("FIRMWARE_FEATURES", "probe-frames")])
}

/// A calibrated robot booted to its idle loop (200 ms).
pub fn boot(elf: &Path, eeprom: &EepromImage) -> Kilobot {
    let mut kb = Kilobot::load(elf, eeprom).expect("load firmware");
    kb.run_ms(200);
    kb
}

/// The firmware's `FW_PROBE` record (its layout is `qs_core::abi::Probe`).
pub fn probe(kb: &Kilobot) -> Probe {
    let b = kb.read_symbol("FW_PROBE").expect("FW_PROBE symbol");
    assert_eq!(
        b.len(),
        qs_core::abi::probe_offset::LEN,
        "FW_PROBE is not qs_core::abi::Probe"
    );
    Probe::from_bytes(&b).expect("FW_PROBE bytes")
}

/// Sends RUN through the comparator and runs until the behaviour is running (at most 200k
/// cycles after the frame: building the behaviour takes ~32k). Returns whether it started.
///
/// Sent up to 3 times, as the OHC repeats its messages: a frame whose first pulse meets one of
/// the firmware's short interrupt-free sections (a battery reading) can be missed.
pub fn start_running(kb: &mut Kilobot) -> bool {
    for _ in 0..3 {
        let end = kb.inject_frame_now(&simavr_kilobot::waveform::ohc(0x88, [0; 9]));
        kb.run_until(end);
        for _ in 0..200 {
            if probe(kb).state == abi::state::RUNNING {
                return true;
            }
            kb.run_cycles(1000);
        }
    }
    false
}
