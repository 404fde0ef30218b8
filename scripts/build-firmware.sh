#!/usr/bin/env bash
# Builds the Kilobot firmware (release) and writes its ELF and Intel HEX.
#
#   scripts/build-firmware.sh [OUT_DIR]
#
# OUT_DIR defaults to target/kilobot (at the repository root); the files are
# OUT_DIR/firmware-kilobot.elf and OUT_DIR/firmware-kilobot.hex. Protocol parameters come from
# QS_* environment variables (see firmware-kilobot/README.md); variants built with other values
# should go to another OUT_DIR. Cargo's own build directory is firmware-kilobot/target, or
# FIRMWARE_TARGET_DIR when set (one per variant lets parallel builds avoid rebuilding).
# FIRMWARE_FEATURES (comma-separated cargo features, default none) selects test-only builds such
# as `trace-replay` (see firmware-kilobot/README.md).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
out="${1:-$root/target/kilobot}"
case "$out" in /*) ;; *) out="$PWD/$out" ;; esac
target_dir="${FIRMWARE_TARGET_DIR:-$root/firmware-kilobot/target}"
cd "$root/firmware-kilobot"
# Called from `cargo test` (stable), cargo's variables would pin the wrong toolchain and
# flags: drop them so rust-toolchain.toml (nightly) and .cargo/config.toml (avr-none) apply.
unset RUSTUP_TOOLCHAIN RUSTC RUSTDOC RUSTC_WRAPPER RUSTC_WORKSPACE_WRAPPER RUSTFLAGS \
  CARGO_ENCODED_RUSTFLAGS CARGO_BUILD_RUSTFLAGS CARGO_TARGET_DIR CARGO_BUILD_TARGET CARGO \
  CARGO_MAKEFLAGS CARGO_PRIMARY_PACKAGE
features=()
if [ -n "${FIRMWARE_FEATURES:-}" ]; then features=(--features "$FIRMWARE_FEATURES"); fi
cargo build --release --target-dir "$target_dir" "${features[@]}" --quiet 2> >(grep -v "no-pie" >&2)
mkdir -p "$out"
cp "$target_dir/avr-none/release/firmware-kilobot.elf" "$out/firmware-kilobot.elf"
avr-objcopy -O ihex -R .eeprom "$out/firmware-kilobot.elf" "$out/firmware-kilobot.hex"
avr-size --format=avr --mcu=atmega328p "$out/firmware-kilobot.elf"
# The image must end at or below 0x6000 (memory-budget's Budget::KILOBOT_FLASH, a test holds the
# two equal): kilolib's BOOT jumps to word 0x7000, which lands at byte 0x6000 and slides through
# erased flash into the bootloader; code of ours there would trap a kilolib program uploaded later.
flash_limit=24576
# The trace-replay test builds (features trace-replay, trace-fault) run only in simavr and are
# never uploaded: they need only fit below the bootloader at 0x7000.
limit="$flash_limit"
where="0x6000, where kilolib's BOOT lands"
case "${FIRMWARE_FEATURES:-}" in
  *trace-replay*|*trace-fault*) limit=28672; where="0x7000, the bootloader (a simavr-only test build)" ;;
esac
avr-size -A "$out/firmware-kilobot.elf" | awk -v limit="$limit" -v where="$where" '
  $1 == ".text" { text = $2 } $1 == ".data" { data = $2 } $1 == ".bss" { bss = $2 }
  END {
    flash = text + data
    printf "flash (.text + .data): %d bytes of %d; static RAM (.data + .bss): %d bytes\n", flash, limit, data + bss
    if (flash > limit) { print "error: flash image ends past " where; exit 1 }
  }'
echo "wrote $out/firmware-kilobot.elf and $out/firmware-kilobot.hex"
