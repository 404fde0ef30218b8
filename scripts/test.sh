#!/usr/bin/env bash
# Every test of the project, from a fresh clone: what .ci/run and the README call.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh

echo "== formatting: cargo fmt --check (workspace, firmware, fuzz)"
cargo fmt --all -- --check
(cd firmware-kilobot && cargo fmt -- --check)
cargo fmt --manifest-path fuzz/Cargo.toml -- --check

echo "== clippy -D warnings (workspace, all targets)"
cargo clippy --workspace --all-targets --release -q -- -D warnings

echo "== rustdoc -D warnings (workspace, private items: no broken intra-doc links)"
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --workspace --document-private-items -q

echo "== clippy -D warnings on the firmware, every unsafe block documented"
(cd firmware-kilobot && cargo clippy --release -q -- -D warnings -D clippy::undocumented_unsafe_blocks 2> >(grep -v "no-pie" >&2))

echo "== qs-core for the Kilobot (avr-none)"
RUSTFLAGS="-C target-cpu=atmega328p" cargo +nightly build -p qs-core --release \
  --target avr-none -Z build-std=core --target-dir target/avr-core

echo "== firmware for the Kilobot: target/kilobot/firmware-kilobot.{elf,hex}"
scripts/build-firmware.sh

echo "== memory budget of that build (static RAM + peak stack in simavr <= 1024 B, flash <= 0x6000)"
cargo run --release -q -p memory-budget -- target/kilobot/firmware-kilobot.elf --buffer-capacity 24 --symbols 5

echo "== host tests, firmware tests in simavr, memory budget, firmware/host equivalence"
log="$(mktemp)"
trap 'rm -f "$log"' EXIT
status=0
# setup.sh installed chromium: the replay page's browser tests must run, not skip.
QS_REQUIRE_CHROMIUM=1 cargo test --workspace --release 2>&1 | tee "$log" || status=$?
# One closing line over every test binary (cargo's own last line is the doc tests').
awk '/^test result:/ { p += $4; f += $6; i += $8 } END { printf "tests: %d passed, %d failed, %d skipped\n", p, f, i }' "$log"

echo "== host-sim on a one-node Slurm cluster: array of 4 shards + merge, a task cancelled and resubmitted"
HOST_SIM="$PWD/target/release/host-sim" timeout --kill-after=30 600 scripts/test-slurm.sh || { echo "slurm test: FAILED"; status=1; }

echo "== host-sim for 64-bit ARM under qemu-user: clippy, unit tests, the output checksums"
scripts/test-aarch64.sh || { echo "aarch64 test: FAILED"; status=1; }

echo "== fuzz targets, 30 s each on the committed corpus (fuzz/README.md)"
scripts/fuzz.sh 30 || status=$?
exit "$status"
