#!/usr/bin/env bash
# Installs what building and testing need on a fresh Debian machine. Idempotent.
set -euo pipefail
# chromium: the replay page's browser tests (host-sim/tests/replay_browser.rs);
# slurm-wlm and munge: scripts/test-slurm.sh runs host-sim's array jobs on a one-node cluster.
# gcc-aarch64-linux-gnu, libc6-dev-arm64-cross and qemu-user: scripts/test-aarch64.sh builds host-sim
# for 64-bit ARM and runs its tests under emulation.
pkgs=(gcc-avr avr-libc binutils-avr simavr libelf-dev libzstd-dev zlib1g-dev pkg-config clang libclang-dev
  chromium slurm-wlm munge gcc-aarch64-linux-gnu libc6-dev-arm64-cross qemu-user)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi
if ! rustup component list --toolchain nightly --installed 2>/dev/null | grep -q '^rust-src'; then
  echo "setup: adding rust-src to the nightly toolchain"
  rustup component add rust-src --toolchain nightly
fi
if ! rustup target list --installed 2>/dev/null | grep -q '^aarch64-unknown-linux-gnu$'; then
  echo "setup: adding the aarch64-unknown-linux-gnu target (scripts/test-aarch64.sh)"
  rustup target add aarch64-unknown-linux-gnu
fi
for c in clippy rustfmt; do
  for tc in stable nightly; do
    if ! rustup component list --toolchain "$tc" --installed 2>/dev/null | grep -q "^$c"; then
      echo "setup: adding $c to the $tc toolchain"
      rustup component add "$c" --toolchain "$tc"
    fi
  done
done
# cargo-fuzz (crates.io) for scripts/fuzz.sh; --locked: the versions its release was tested with.
if ! cargo fuzz --version >/dev/null 2>&1; then
  echo "setup: installing cargo-fuzz"
  cargo install cargo-fuzz --locked --quiet
fi
