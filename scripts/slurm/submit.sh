#!/usr/bin/env bash
# Submits a host-sim experiment to Slurm as an array job of SHARDS tasks (reproduce.sbatch) and
# a merge job that runs once every task has succeeded (--dependency=afterok); prints both ids.
#
#   scripts/slurm/submit.sh [--cpus C] [--only I] SHARDS OUT reproduce|run [HOST_SIM_ARGS...]
#
#   --cpus C   cores per task (--cpus-per-task; host-sim runs that many threads). Default 1.
#   --only I   resubmit shard I alone (after a failed or cancelled task), with a new merge job.
#
# Other sbatch options through sbatch's own variables: SBATCH_PARTITION, SBATCH_TIMELIMIT,
# SBATCH_ACCOUNT, SBATCH_QOS, SBATCH_OUTPUT, ... Jobs start in the current directory, where
# Slurm writes their logs. HOST_SIM names the binary (default: target/release/host-sim of this
# repository; build it first with `cargo build --release -p host-sim`). The merge job writes
# figures unless HOST_SIM_ARGS hold --no-figures.
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
usage() { sed -n '5p' "$0" | sed 's/^# *//' >&2; exit 2; }
cpus=1
only=""
while [ $# -gt 0 ]; do
  case "$1" in
    --cpus) cpus="${2:?}"; shift 2 ;;
    --only) only="${2:?}"; shift 2 ;;
    -h | --help) usage ;;
    *) break ;;
  esac
done
[ $# -ge 3 ] || usage
shards="$1" out="$2"
shift 2
case "$shards" in '' | *[!0-9]* | 0) echo "submit.sh: SHARDS must be a positive number, not '$shards'" >&2; exit 2 ;; esac
case "$1" in reproduce | run) ;; *) echo "submit.sh: the experiment is 'reproduce ...' or 'run --config FILE ...', not '$1'" >&2; exit 2 ;; esac
for a in "$@"; do
  case "$a" in --out | --out=* | --shard | --shard=*)
    echo "submit.sh: OUT and the shards are submit.sh's arguments, drop $a from the experiment's" >&2; exit 2 ;;
  esac
done
export HOST_SIM="${HOST_SIM:-$repo/target/release/host-sim}"
[ -x "$HOST_SIM" ] || { echo "submit.sh: no host-sim binary at $HOST_SIM (cargo build --release -p host-sim)" >&2; exit 2; }
out="$(realpath -m "$out")"

task_args=("$@" --out "$out")
if [ -n "$only" ]; then
  case "$only" in '' | *[!0-9]*) echo "submit.sh: --only needs a shard number" >&2; exit 2 ;; esac
  [ "$only" -ge 1 ] && [ "$only" -le "$shards" ] || { echo "submit.sh: --only $only is not one of shards 1-$shards" >&2; exit 2; }
  # A one-task array cannot tell its shard from its position: name it.
  array="$only"
  task_args+=(--shard "$only/$shards")
else
  array="1-$shards"
fi
merge_args=()
for a in "$@"; do [ "$a" = --no-figures ] && merge_args=(--no-figures); done

array_job="$(sbatch --parsable --array="$array" --cpus-per-task="$cpus" "$repo/scripts/slurm/reproduce.sbatch" "${task_args[@]}")"
array_job="${array_job%%;*}"
merge_cmd="exec $(printf '%q' "$HOST_SIM") merge $(printf '%q' "$out") ${merge_args[*]}"
merge_job="$(sbatch --parsable --job-name=host-sim-merge --dependency=afterok:"$array_job" --wrap "$merge_cmd")"
merge_job="${merge_job%%;*}"
echo "array job $array_job (shards $array of $shards into $out)"
echo "merge job $merge_job (starts when every task of $array_job has succeeded)"
