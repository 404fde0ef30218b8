#!/usr/bin/env bash
# One task of a host-sim array job. Every task runs this same script with the same arguments;
# host-sim takes its shard from the task's position in the array (SLURM_ARRAY_TASK_ID, _MIN,
# _COUNT) and its threads from SLURM_CPUS_PER_TASK. submit.sh submits it:
#   sbatch --array=1-N [--cpus-per-task=C] scripts/slurm/reproduce.sbatch reproduce|run ARGS... --out OUT
# HOST_SIM names the binary (submit.sh exports it; default target/release/host-sim under the
# submit directory). A single resubmitted task needs its shard spelled out: ... --shard I/N.
#SBATCH --job-name=host-sim
set -euo pipefail
bin="${HOST_SIM:-${SLURM_SUBMIT_DIR:-.}/target/release/host-sim}"
jobs=(--jobs "${SLURM_CPUS_PER_TASK:-1}")
for a in "$@"; do
  case "$a" in --jobs | --jobs=*) jobs=() ;; esac
done
echo "host-sim task ${SLURM_ARRAY_JOB_ID:-?}_${SLURM_ARRAY_TASK_ID:-?} on $(hostname -s): $bin $* ${jobs[*]}" >&2
exec "$bin" "$@" "${jobs[@]}"
