#!/usr/bin/env bash
# Two host-sim builds' speed, compared as this shared machine allows (host-sim/README.md,
# "Measured"): their `bench` runs alternated round by round, so that both see the same
# neighbours' load, and each round's ratio taken before any median, as a load moves both of a
# round's figures alike while it can halve either build's from one minute to the next.
#
#   host-sim/scripts/ab.sh [--rounds N] OLD NEW [BENCH_ARG ...]
#
# OLD and NEW are host-sim binaries (copy each build's target/release/host-sim aside first).
# BENCH_ARGs go to every `bench`, with --runs 2 and --jobs 1 unless they name those (so by
# default the bank in all three scenarios on one thread, issue 13's measure; add --single for
# one configuration, --scenario S to time fewer). Odd rounds run OLD first, even rounds NEW
# first; each round reports itself on stderr. Prints, per scenario, each build's median robot-s
# per core-s, the median and quartiles (nearest rank) of the rounds' NEW / OLD, and in how many
# rounds NEW was ahead.
set -euo pipefail

usage() {
  echo "usage: $0 [--rounds N] OLD NEW [BENCH_ARG ...]" >&2
  exit 2
}
rounds=9
if [ "${1:-}" = "--rounds" ]; then
  [ $# -ge 2 ] || usage
  rounds=$2
  shift 2
fi
[[ "$rounds" =~ ^[1-9][0-9]*$ ]] || { echo "ab: --rounds needs a whole number above 0, not '$rounds'" >&2; exit 2; }
[ $# -ge 2 ] || usage
old=$1 new=$2
shift 2
for bin in "$old" "$new"; do
  [ -x "$bin" ] || { echo "ab: $bin is not an executable host-sim" >&2; exit 2; }
done
args=("$@")
given() {
  local a
  for a in "${args[@]}"; do [[ "$a" == "$1" || "$a" == "$1="* ]] && return 0; done
  return 1
}
given --runs || args+=(--runs 2)
given --jobs || args+=(--jobs 1)

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# One bench of one build: "scenario per-core-s" lines appended to $tmp/<label>.
bench_once() {
  local label=$1 bin=$2 round=$3
  "$bin" bench "${args[@]}" >"$tmp/out" 2>"$tmp/err" || {
    echo "ab: round $round: $bin bench ${args[*]} failed:" >&2
    cat "$tmp/err" >&2
    exit 1
  }
  awk -v r="$round" '/robot-s per wall-s/ {
      s = $1; sub(":", "", s); v = ""
      for (i = 1; i <= NF; i++) if ($(i + 1) == "per" && $(i + 2) ~ /^core-s\)/) { v = $i; sub("\\(", "", v) }
      if (v == "") { print "ab: no per core-s figure in: " $0 > "/dev/stderr"; exit 1 }
      print r, s, v
    }' "$tmp/out" >>"$tmp/$label"
}

echo "ab: $rounds rounds of bench ${args[*]}, OLD $old, NEW $new"
for r in $(seq "$rounds"); do
  if [ $((r % 2)) -eq 1 ]; then
    bench_once old "$old" "$r"
    bench_once new "$new" "$r"
  else
    bench_once new "$new" "$r"
    bench_once old "$old" "$r"
  fi
  echo "ab: round $r of $rounds done" >&2
done

# The value at fraction q of a sorted column (nearest rank).
quantile() { sort -g | awk -v q="$1" '{ v[NR] = $1 } END { i = int(q * (NR - 1) + 0.5) + 1; print v[i] }'; }

[ -s "$tmp/old" ] || { echo "ab: bench printed no scenario lines" >&2; exit 1; }
for s in $(awk '{ print $2 }' "$tmp/old" | awk '!seen[$0]++'); do
  awk -v s="$s" '$2 == s { print $1, $3 }' "$tmp/old" >"$tmp/o"
  awk -v s="$s" '$2 == s { print $1, $3 }' "$tmp/new" >"$tmp/n"
  # Each round's NEW over its OLD (a round that lost either figure is left out).
  awk 'NR == FNR { old[$1] = $2; next } ($1 in old) && old[$1] > 0 { printf "%.6f %d\n", $2 / old[$1], ($2 > old[$1]) }' \
    "$tmp/o" "$tmp/n" >"$tmp/ratio"
  n=$(wc -l <"$tmp/ratio")
  ahead=$(awk '{ a += $2 } END { print a + 0 }' "$tmp/ratio")
  printf '%s: OLD median %s, NEW median %s robot-s per core-s; NEW / OLD by round: median %.3f (quartiles %.3f-%.3f), NEW ahead in %d of %d\n' \
    "$s" "$(awk '{ print $2 }' "$tmp/o" | quantile 0.5)" "$(awk '{ print $2 }' "$tmp/n" | quantile 0.5)" \
    "$(awk '{ print $1 }' "$tmp/ratio" | quantile 0.5)" "$(awk '{ print $1 }' "$tmp/ratio" | quantile 0.25)" \
    "$(awk '{ print $1 }' "$tmp/ratio" | quantile 0.75)" "$ahead" "$n"
done
