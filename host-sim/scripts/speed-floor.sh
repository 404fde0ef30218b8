#!/usr/bin/env bash
# The fastest one configuration could run on this machine with the parity model's contact
# solver, whatever its implementation (host-sim/README.md, "Speed floor of the parity model").
#
#   host-sim/scripts/speed-floor.sh [SCENARIO ...]     (default: hd25 hd100; needs perf)
#
# For each scenario it measures, on today's build:
#   - the core-seconds of one configuration's 900 s run (`bench --single --runs 1 --jobs 1`);
#   - the share of them outside the contact solver (perf: every symbol of dynamics.rs, libm's
#     trigonometry and the slice sorts are counted as the solver's, which can only shrink the
#     rest, so the bound below can only come out too high);
#   - the solver's workload per robot-second (drive solves, contact solves, contact geometries),
#     which the model fixes, and this CPU's best multiply/add rate (the fp_peak example).
# The floor takes the fewest floating-point operations each piece of work needs (counted from
# dynamics.rs, multiplies, adds, subtractions, min and max only: a drive solve 23, a contact
# solve 35 (a robot pair's takes 48; walls are under 1 % of contacts), a new contact geometry
# 35; no comparison, square root or division counted) at that best rate, and adds the rest as
# measured. It prints the robot-seconds per core-second no implementation of this model
# could exceed unless the rest also got faster.
set -euo pipefail
cd "$(dirname "$0")/../.."
scenarios=("$@")
[ ${#scenarios[@]} -gt 0 ] || scenarios=(hd25 hd100)
command -v perf >/dev/null || { echo "speed-floor: needs perf (apt-get install linux-perf)" >&2; exit 2; }
cargo build -q --release -p host-sim --bin host-sim --example fp_peak
bin=target/release/host-sim
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# The best of three rounds: another process on the core only ever lowers the rate, and a lower
# rate would raise the floor.
for _ in 1 2 3; do target/release/examples/fp_peak; done | tee "$tmp/peak.txt"
base=$(awk '/^baseline:/ && $2 > m {m = $2} END {print m}' "$tmp/peak.txt")
avx=$(awk '/^avx512:/ && $2 > m {m = $2} END {print m}' "$tmp/peak.txt")
[ -n "$avx" ] || avx=$base
echo "best rates: baseline $base, AVX-512 $avx multiplies or adds per ns"

for s in "${scenarios[@]}"; do
  perf record -q -F 2000 -e cpu-clock -o "$tmp/perf.data" \
    "$bin" bench --single --runs 1 --jobs 1 --scenario "$s" >"$tmp/bench.txt" 2>/dev/null
  solver_pct=$(perf report -i "$tmp/perf.data" --no-children --sort sym --stdio 2>/dev/null |
    awk '/dynamics::|libm::|smallsort|insertion_sort|quicksort/ {sub("%", "", $1); t += $1} END {print t + 0}')
  awk -v s="$s" -v pct="$solver_pct" -v base="$base" -v avx="$avx" '
    /robot-s per wall-s/ {
      n = $4 + 0
      for (i = 1; i <= NF; i++) if ($i == "core-s" && $(i + 1) == "per" && $(i + 2) == "900") t = $(i - 1)
    }
    /contact solver per robot-s/ {
      for (i = 1; i <= NF; i++) {
        if ($(i + 1) == "contact" && $(i + 2) == "geometries,") g = $i
        if ($(i + 1) == "drive" && $(i + 2) == "solves,") d = $i
        if ($(i + 1) == "contact" && $(i + 2) == "solves") c = $i
      }
    }
    END {
      robot_s = n * 900
      now_us = t / robot_s * 1e6
      rest_us = now_us * (1 - pct / 100)
      flops = 23 * d + 35 * c + 35 * g
      floor_base = flops / base / 1000
      floor_avx = flops / avx / 1000
      printf "%s: now %.2f us per robot-s (%.0f robot-s per core-s), solver %.1f %%, rest %.2f us\n", s, now_us, 1e6 / now_us, pct, rest_us
      printf "%s: solver work per robot-s %.1f drive + %.1f contact solves + %.1f geometries >= %.0f flops: %.2f us at the baseline peak, %.2f us at the AVX-512 peak\n", s, d, c, g, flops, floor_base, floor_avx
      printf "%s: at most %.0f robot-s per core-s (baseline), %.0f (AVX-512), with the rest as it is\n", s, 1e6 / (rest_us + floor_base), 1e6 / (rest_us + floor_avx)
    }' "$tmp/bench.txt"
done
