#!/usr/bin/env bash
# Builds the firmware for N = 25 and N = 100 (B_M = N - 1) with each protocol, as the tests do,
# and prints memory-budget's figures as a Markdown table.
#
#   memory-budget/scripts/figures.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$root"
cargo build --release -q -p memory-budget
bin="${CARGO_TARGET_DIR:-$root/target}/release/memory-budget"
variants="$root/target/kilobot-variants"
echo "| protocol | N | B_M | flash (B) | static RAM (B) | peak stack (B) | static + stack (B) | main + largest interrupt (B) | budget | ROBOT static (B) | paper buffer (B) | cycles per reception |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
for protocol in an an-t an-tk; do
  for robots in 25 100; do
    out="$variants/memory-budget-$protocol-n$robots"
    FIRMWARE_TARGET_DIR="$variants/memory-budget-cargo" QS_PROTOCOL="$protocol" QS_BUFFER=$((robots - 1)) QS_TIMEOUT_BITS=8 \
      scripts/build-firmware.sh "$out" >/dev/null
    bt=8; [ "$protocol" = an ] && bt=0
    # Exit status 1 (budget broken) still prints the report; 2 means no report.
    rc=0
    json="$("$bin" --json --symbols 0 --buffer-capacity $((robots - 1)) --timeout-bits $bt \
      "$out/firmware-kilobot.elf" 2>/tmp/memory-budget-figures.err)" || rc=$?
    if [ "$rc" -gt 1 ]; then
      echo "memory-budget failed on $protocol N=$robots:" >&2
      cat /tmp/memory-budget-figures.err >&2
      exit 1
    fi
    python3 - "$protocol" "$robots" "$json" <<'PY'
import json, sys
protocol, robots, text = sys.argv[1], int(sys.argv[2]), sys.argv[3]
r = json.loads(text)
u, s = r["usage"], r["peak_stack"]
verdict = "holds" if not r["breaches"] else "broken"
b = r["protocol_buffer"]
print(f"| {protocol} | {robots} | {robots - 1} | {u['flash']} | {u['static_ram']} | {u['peak_stack']} | "
      f"{u['static_ram'] + u['peak_stack']} | {u['static_ram'] + s['main_bytes'] + s['handler_bytes']} | {verdict} | "
      f"{b['bytes']} | {b['paper_bytes']} | {r['cycles_per_reception']} |")
PY
  done
done
