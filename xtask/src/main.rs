//! The scripts behind the cargo aliases in `.cargo/config.toml` that cargo alone cannot
//! express: the firmware is its own workspace (nightly, avr-none), and the test and fuzz runs
//! are shell scripts. Each command runs one script from `scripts/` with the remaining arguments.

use std::path::PathBuf;
use std::process::{Command, ExitCode};

/// Command name, script under `scripts/`, what it does.
const COMMANDS: &[(&str, &str, &str)] = &[
    (
        "firmware",
        "build-firmware.sh",
        "firmware ELF + HEX [OUT_DIR] (default target/kilobot)",
    ),
    ("test-all", "test.sh", "every test, as CI runs it"),
    (
        "fuzz-all",
        "fuzz.sh",
        "each fuzz target for a bounded time [SECONDS] (default 30)",
    ),
];

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_default();
    let Some(&(_, script, _)) = COMMANDS.iter().find(|c| c.0 == name) else {
        eprintln!("usage: cargo run -p xtask -- COMMAND [ARGS] (or the aliases in .cargo/config.toml); commands:");
        for (n, _, what) in COMMANDS {
            eprintln!("  {n:10} {what}");
        }
        return ExitCode::FAILURE;
    };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    // What `cargo run` sets for this binary would pin its toolchain onto the scripts' own
    // cargo calls (the firmware needs its nightly): the scripts start without it. CARGO_HOME
    // and the user's own settings stay.
    const RUN_VARS: &[&str] = &[
        "RUSTUP_TOOLCHAIN",
        "CARGO",
        "CARGO_MANIFEST_DIR",
        "CARGO_MANIFEST_PATH",
        "CARGO_PRIMARY_PACKAGE",
        "CARGO_CRATE_NAME",
        "CARGO_BIN_NAME",
        "CARGO_MAKEFLAGS",
    ];
    let mut cmd = Command::new(root.join("scripts").join(script));
    cmd.args(args).current_dir(&root);
    for (k, _) in std::env::vars_os() {
        if k.to_str()
            .is_some_and(|k| RUN_VARS.contains(&k) || k.starts_with("CARGO_PKG_"))
        {
            cmd.env_remove(&k);
        }
    }
    match cmd.status() {
        Ok(s) if s.success() => ExitCode::SUCCESS,
        Ok(s) => {
            eprintln!("error: scripts/{script} failed ({s})");
            ExitCode::FAILURE
        }
        Err(e) => {
            eprintln!("error: cannot run scripts/{script}: {e}");
            ExitCode::FAILURE
        }
    }
}
