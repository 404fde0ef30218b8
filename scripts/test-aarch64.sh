#!/usr/bin/env bash
# host-sim and qs-core built for 64-bit ARM Linux (the processor of an Apple-silicon laptop or a
# Graviton node) and run under qemu-user: clippy on that target (its code paths without AVX2 or
# SSE2), the unit tests, and the small paper grid against the committed output checksums, so
# the portable paths are shown to give the x86-64 build's bytes. Needs what scripts/setup.sh
# installs (gcc-aarch64-linux-gnu, qemu-user, the rust-std of aarch64-unknown-linux-gnu).
set -euo pipefail
cd "$(dirname "$0")/.."
target=aarch64-unknown-linux-gnu
export CC_aarch64_unknown_linux_gnu=aarch64-linux-gnu-gcc
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER="qemu-aarch64 -L /usr/aarch64-linux-gnu"
dir=target/aarch64
cargo clippy -q --release -p qs-core -p host-sim --target "$target" --target-dir "$dir" \
  --all-targets -- -D warnings
cargo test -q --release -p qs-core --target "$target" --target-dir "$dir" --lib
cargo test -q --release -p host-sim --target "$target" --target-dir "$dir" --lib --test output_checksums
