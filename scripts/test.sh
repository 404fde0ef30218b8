#!/usr/bin/env bash
# Every test of the project, from a fresh clone: what .ci/run and the README call.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh

echo "== qs-core for the Kilobot (avr-none)"
RUSTFLAGS="-C target-cpu=atmega328p" cargo +nightly build -p qs-core --release \
  --target avr-none -Z build-std=core --target-dir target/avr-core

echo "== firmware for the Kilobot: target/kilobot/firmware-kilobot.{elf,hex}"
scripts/build-firmware.sh

echo "== memory budget of that build (static RAM + peak stack in simavr <= 1024 B, flash <= 0x6000)"
cargo run --release -q -p memory-budget -- target/kilobot/firmware-kilobot.elf --buffer-capacity 20 --symbols 5

echo "== host tests, firmware tests in simavr, memory budget, firmware/host equivalence"
log="$(mktemp)"
trap 'rm -f "$log"' EXIT
status=0
cargo test --workspace --release 2>&1 | tee "$log" || status=$?
# One closing line over every test binary (cargo's own last line is the doc tests').
awk '/^test result:/ { p += $4; f += $6; i += $8 } END { printf "tests: %d passed, %d failed, %d skipped\n", p, f, i }' "$log"
exit "$status"
