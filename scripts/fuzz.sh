#!/usr/bin/env bash
# Runs every fuzz target in fuzz/ for a bounded time on its committed corpus and reports the
# executions of each. Needs nightly and cargo-fuzz (scripts/setup.sh installs both).
#
#   scripts/fuzz.sh [SECONDS]          (per target, default 30)
#
# New interesting inputs go to a scratch directory, so the committed corpus (fuzz/corpus/TARGET)
# only changes by hand. A crash fails the script; libFuzzer leaves the input in
# fuzz/artifacts/TARGET/ (turn it into a regression test: see fuzz/README.md).
# Built without a sanitizer (the code under test has no unsafe) and with debug assertions, so
# an arithmetic overflow is a crash too.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
secs="${1:-30}"
targets=(frame_parse ark_decode trace_decode ohc_system experiment_toml)
cd "$root/fuzz"
unset RUSTUP_TOOLCHAIN CARGO CARGO_TARGET_DIR RUSTFLAGS CARGO_ENCODED_RUSTFLAGS
flags=(--sanitizer none --debug-assertions)
cargo +nightly fuzz build "${flags[@]}" 2> >(grep -v "^warning: unused" >&2)
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
summary=()
for t in "${targets[@]}"; do
  mkdir -p "$scratch/$t" "corpus/$t"
  log="$scratch/$t.log"
  echo "== fuzz $t for ${secs} s (corpus fuzz/corpus/$t: $(ls "corpus/$t" | wc -l) files)"
  if ! cargo +nightly fuzz run "${flags[@]}" "$t" "$scratch/$t" "corpus/$t" -- \
      -max_total_time="$secs" -print_final_stats=1 -max_len=8192 >"$log" 2>&1; then
    tail -n 40 "$log"
    echo "fuzz $t: FAILED (input in fuzz/artifacts/$t/)"
    exit 1
  fi
  runs="$(awk '/^stat::number_of_executed_units:/ { print $2 }' "$log")"
  new="$(ls "$scratch/$t" | wc -l)"
  summary+=("fuzz $t: ${runs:-?} executions in ${secs} s, no crash, $new new corpus inputs (not kept)")
done
printf '%s\n' "${summary[@]}"
