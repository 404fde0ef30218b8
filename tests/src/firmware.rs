//! Building and booting the Kilobot firmware for the simavr tests.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, OnceLock};

use simavr_kilobot::{EepromImage, Kilobot};

/// Cycles in one kilo-tick (Timer0: 256 counts of 1024 cycles).
pub const TICK_CYCLES: u64 = 256 * 1024;

pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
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
    let status = build_command(&out, name != "default", env).status().expect("run scripts/build-firmware.sh");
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
        cmd.env("FIRMWARE_TARGET_DIR", root.join("target/kilobot-variants/cargo"));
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

/// The firmware's `FW_PROBE` record.
#[derive(Debug, Clone)]
pub struct Probe {
    pub magic: u8,
    pub state: u8,
    pub ticks: u32,
    pub uid: u16,
    pub sent: u16,
    pub busy: u16,
    pub received: u16,
    pub dropped: u16,
    pub overruns: u16,
    pub last_system: u8,
    pub last_distance: u8,
    pub last_high_gain: u16,
    pub last_low_gain: u16,
    pub last_frame: [u8; 12],
    pub robot_size: u16,
    pub runtime_size: u16,
    /// Receiver losses other than overruns: edges off every slot, missing start pulses,
    /// pulses inside the leading byte.
    pub framing: u16,
    pub timeouts: u16,
    pub collisions: u16,
}

/// State numbers of the firmware (`State` in main.rs).
pub mod state {
    pub const SLEEPING: u8 = 0;
    pub const IDLE: u8 = 1;
    pub const BATTERY: u8 = 2;
    pub const RUNNING: u8 = 4;
    pub const CHARGING: u8 = 5;
    pub const MOVING: u8 = 6;
}

pub fn probe(kb: &Kilobot) -> Probe {
    let b = kb.read_symbol("FW_PROBE").expect("FW_PROBE symbol");
    let u16_at = |i: usize| u16::from_le_bytes([b[i], b[i + 1]]);
    let mut last_frame = [0u8; 12];
    last_frame.copy_from_slice(&b[24..36]);
    Probe {
        magic: b[0],
        state: b[1],
        ticks: u32::from_le_bytes([b[2], b[3], b[4], b[5]]),
        uid: u16_at(6),
        sent: u16_at(8),
        busy: u16_at(10),
        received: u16_at(12),
        dropped: u16_at(14),
        overruns: u16_at(16),
        last_system: b[18],
        last_distance: b[19],
        last_high_gain: u16_at(20),
        last_low_gain: u16_at(22),
        last_frame,
        robot_size: u16_at(36),
        runtime_size: u16_at(38),
        framing: u16_at(40),
        timeouts: u16_at(42),
        collisions: u16_at(44),
    }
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
            if probe(kb).state == state::RUNNING {
                return true;
            }
            kb.run_cycles(1000);
        }
    }
    false
}
