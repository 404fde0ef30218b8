#!/usr/bin/env bash
# host-sim on a real Slurm: Debian's slurm-wlm and munge as a one-node cluster on localhost,
# configured in a temporary directory (private ports 46817/46818, own munge key and socket).
# 1. An experiment (3 scenarios, 4 runs, 120 s) as an array of 4 shards plus the merge job
#    (scripts/slurm/submit.sh), compared byte for byte with a one-machine run.
# 2. The same into a fresh directory, one task cancelled mid-run with scancel, the merge shown
#    to refuse, that task resubmitted (submit.sh --only), the same bytes again.
# Every wait is bounded; the daemons are stopped on exit, also on failure or interruption.
# Runs as root (the daemons need it; CI is root); otherwise it re-runs itself with sudo.
set -euo pipefail
cd "$(dirname "$0")/.."
repo="$PWD"
t_start=$SECONDS
if [ -z "${HOST_SIM:-}" ]; then
  scripts/setup.sh
  cargo build --release -q -p host-sim
  export HOST_SIM="$repo/target/release/host-sim"
fi
if [ "$(id -u)" -ne 0 ]; then
  exec sudo env "PATH=$PATH" "HOST_SIM=$HOST_SIM" "$0" "$@"
fi

EXPERIMENT=(reproduce --runs 4 --duration 120)
WAIT_S=180 # the longest any one step may take

tmp="$(mktemp -d /tmp/host-sim-slurm.XXXXXX)"
submitted=()
cleanup() {
  local status=$?
  trap - EXIT INT TERM
  # Jobs first (their steps outlive slurmd), then the daemons, each by its pid file.
  if [ ${#submitted[@]} -gt 0 ]; then
    scancel "${submitted[@]}" 2>/dev/null || true
    for _ in $(seq 40); do
      [ -z "$(squeue -h -t running,completing -j "$(IFS=,; echo "${submitted[*]}")" 2>/dev/null)" ] && break
      sleep 0.25
    done
  fi
  for f in "$tmp/slurm/slurmd.pid" "$tmp/slurm/slurmctld.pid" "$tmp/munge/munged.pid"; do
    [ -s "$f" ] || continue
    pid="$(cat "$f")"
    kill "$pid" 2>/dev/null || true
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$pid" 2>/dev/null || true
  done
  if [ "$status" -ne 0 ]; then
    echo "slurm test FAILED (status $status); the daemons' logs end with:" >&2
    tail -n 15 "$tmp"/slurm/log/*.log "$tmp"/munge/munged.log "$tmp"/jobs/*.out >&2 2>/dev/null || true
  fi
  rm -rf "$tmp"
  exit "$status"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

fail() { echo "slurm test: $*" >&2; exit 1; }
# wait_for SECONDS DESCRIPTION COMMAND...: polls COMMAND until it succeeds.
wait_for() {
  local limit=$1 what=$2
  shift 2
  local t0=$SECONDS
  until "$@"; do
    [ $((SECONDS - t0)) -lt "$limit" ] || fail "timed out after ${limit} s waiting for $what"
    sleep 0.5
  done
}

# --- munge: its own key and socket in the temporary directory
mkdir -p "$tmp/munge/key" "$tmp/slurm/state" "$tmp/slurm/spool" "$tmp/slurm/log" "$tmp/jobs"
chmod 755 "$tmp" "$tmp/munge"
chmod 700 "$tmp/munge/key"
head -c 1024 /dev/urandom >"$tmp/munge/key/munge.key"
chmod 400 "$tmp/munge/key/munge.key"
socket="$tmp/munge/munge.socket"
munged --force --key-file="$tmp/munge/key/munge.key" --socket="$socket" --pid-file="$tmp/munge/munged.pid" \
  --log-file="$tmp/munge/munged.log" --seed-file="$tmp/munge/munged.seed"
wait_for 20 "munged" test -S "$socket"
munge -S "$socket" -n | unmunge -S "$socket" >/dev/null || fail "munge cannot decode its own credential"

# --- slurmctld + slurmd, one node with every core of this machine
host="$(hostname -s)"
mem_mb=$(awk '/^MemTotal:/ { print int($2 / 1024 / 2) }' /proc/meminfo)
cat >"$tmp/slurm/slurm.conf" <<EOF
ClusterName=hostsimtest
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$socket
SlurmctldPort=46817
SlurmdPort=46818
StateSaveLocation=$tmp/slurm/state
SlurmdSpoolDir=$tmp/slurm/spool
SlurmctldPidFile=$tmp/slurm/slurmctld.pid
SlurmdPidFile=$tmp/slurm/slurmd.pid
SlurmctldLogFile=$tmp/slurm/log/slurmctld.log
SlurmdLogFile=$tmp/slurm/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
MailProg=/bin/true
MinJobAge=900
NodeName=$host NodeAddr=127.0.0.1 CPUs=$(nproc) RealMemory=$mem_mb State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
cat >"$tmp/slurm/cgroup.conf" <<EOF
CgroupPlugin=cgroup/v1
CgroupMountpoint=/sys/fs/cgroup
IgnoreSystemd=yes
ConstrainCores=no
ConstrainRAMSpace=no
ConstrainSwapSpace=no
ConstrainDevices=no
EOF
export SLURM_CONF="$tmp/slurm/slurm.conf"
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF" -N "$host"
node_idle() { [ "$(sinfo -h -n "$host" -o %T 2>/dev/null)" = idle ]; }
wait_for 60 "the node to be idle" node_idle
echo "slurm test: one-node cluster up ($(nproc) CPUs) after $((SECONDS - t_start)) s"

# --- helpers over squeue (the controller keeps finished jobs for MinJobAge)
# state JOB: the job's (or array task's, e.g. 12_3) state.
state() { squeue -h -t all -j "$1" -o %T 2>/dev/null | head -n 1; }
reason() { squeue -h -t all -j "$1" -o %r 2>/dev/null | head -n 1; }
is_state() { [ "$(state "$1")" = "$2" ]; }
# submit ARGS...: runs submit.sh from the jobs directory, sets array_job and merge_job.
submit() {
  local log
  log="$(cd "$tmp/jobs" && "$repo/scripts/slurm/submit.sh" "$@")" || fail "submit.sh $* failed"
  echo "$log"
  array_job="$(awk '/^array job/ { print $3 }' <<<"$log")"
  merge_job="$(awk '/^merge job/ { print $3 }' <<<"$log")"
  [ -n "$array_job" ] && [ -n "$merge_job" ] || fail "submit.sh printed no job ids"
  submitted+=("$array_job" "$merge_job")
}
finished() { # JOB: COMPLETED, or a failure state that will not change
  local s
  s="$(state "$1")"
  case "$s" in COMPLETED) return 0 ;; FAILED | CANCELLED | TIMEOUT | NODE_FAIL | OUT_OF_MEMORY | BOOT_FAIL | DEADLINE)
    fail "job $1 ended $s" ;; esac
  [ "$(reason "$1")" != DependencyNeverSatisfied ] || fail "job $1 can never start: a task it depends on failed"
  return 1
}
same_bytes() { # ONE SHARDED: every output but the manifest (wall time) and shards.toml
  local n
  n=$(find "$2" -maxdepth 1 -name '*.csv' | wc -l)
  [ "$n" -ge 6 ] || fail "$2 holds $n CSV tables"
  diff -r --exclude=manifest.json --exclude=shards.toml "$1" "$2" >&2 || fail "$2 differs from the one-machine run $1"
  echo "slurm test: $n CSV tables, summary, figures and run files identical to the one-machine run"
}

# --- the one-machine reference
"$HOST_SIM" "${EXPERIMENT[@]}" --jobs "$(nproc)" --quiet --out "$tmp/one" 2>/dev/null || fail "one-machine run failed"

# --- 1. array of 4 + merge
t1=$SECONDS
submit 4 "$tmp/cluster" "${EXPERIMENT[@]}"
wait_for "$WAIT_S" "merge job $merge_job" finished "$merge_job"
for i in 1 2 3 4; do is_state "${array_job}_$i" COMPLETED || fail "task ${array_job}_$i: $(state "${array_job}_$i")"; done
echo "slurm test: array of 4 and merge done in $((SECONDS - t1)) s"
same_bytes "$tmp/one" "$tmp/cluster"

# --- 2. cancel task 3 mid-run, resubmit it
# Shard 3/4 owns run 2 of each scenario (units 2, 6, 10) and, with one thread, simulates them
# largest swarm first: hd100, hd25, ld25. A FIFO where its last run's temporary file goes
# holds the task at a known point: two runs written, the third's write blocked in open().
out2="$tmp/cancelled"
mkdir -p "$out2/runs/ld25"
mkfifo "$out2/runs/ld25/run-00002.tmp"
t2=$SECONDS
submit 4 "$out2" "${EXPERIMENT[@]}"
task3="${array_job}_3"
two_written() { [ -f "$out2/runs/hd100/run-00002.qsrun" ] && [ -f "$out2/runs/hd25/run-00002.qsrun" ]; }
wait_for "$WAIT_S" "task $task3 to write two of its runs" two_written
is_state "$task3" RUNNING || fail "task $task3 is $(state "$task3"), not running"
scancel "$task3"
wait_for 60 "task $task3 to be cancelled" is_state "$task3" CANCELLED
for i in 1 2 4; do wait_for "$WAIT_S" "task ${array_job}_$i" finished "${array_job}_$i"; done
[ ! -e "$out2/runs/ld25/run-00002.qsrun" ] || fail "the cancelled task finished its run"
merge_blocked() { [ "$(reason "$merge_job")" = DependencyNeverSatisfied ]; }
wait_for 30 "merge job $merge_job to be blocked" merge_blocked
scancel "$merge_job"
merge_log="$("$HOST_SIM" merge "$out2" 2>&1)" && fail "merge succeeded with a run missing"
grep -q "ld25 run 2 (absent)" <<<"$merge_log" && grep -q "shard 3/4" <<<"$merge_log" || fail "merge did not name the missing run: $merge_log"
[ ! -e "$out2/quorum_map.csv" ] || fail "the refused merge wrote tables"
echo "slurm test: task $task3 cancelled mid-run; merge refused: $(head -n 1 <<<"$merge_log")"
rm "$out2/runs/ld25/run-00002.tmp"
submit --only 3 4 "$out2" "${EXPERIMENT[@]}"
wait_for "$WAIT_S" "merge job $merge_job" finished "$merge_job"
echo "slurm test: cancel, resubmit and merge done in $((SECONDS - t2)) s"
same_bytes "$tmp/one" "$out2"
echo "slurm test: passed in $((SECONDS - t_start)) s"
