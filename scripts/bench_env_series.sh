#!/bin/bash
# make bench-env at intervals, each run's lines stamped with the UTC time and appended to a log: this
# machine's speed drifts by 2x within hours, so one run says little about the throughput goal.
# Processes in progress (a training run, a snapshot screen) can be paused for each benchmark
# (SIGSTOP/SIGCONT), so that the benchmark has the cores to itself; the pause counts in their wall time.
# Give the processes' own PIDs: stopping a shell that started one does not stop it.
#   scripts/bench_env_series.sh LOG INTERVAL_S COUNT [PAUSE_PID ...]
# Then: python3 scripts/bench_env_series.py LOG > CSV   (one row per configuration and run)
set -euo pipefail
[ $# -ge 3 ] || { echo "usage: $0 LOG INTERVAL_S COUNT [PAUSE_PID ...]" >&2; exit 2; }
log=$1 interval=$2 count=$3
shift 3
pids=("$@")
top=$(cd "$(dirname "$0")/.." && pwd)
resume() { for p in "${pids[@]}"; do kill -CONT "$p" 2>/dev/null || true; done; }
trap resume EXIT
for ((i = 1; i <= count; i++)); do
  live=()
  for p in "${pids[@]}"; do kill -0 "$p" 2>/dev/null && live+=("$p"); done  # those that ended: without them
  pids=("${live[@]}")
  if [ ${#pids[@]} -gt 0 ]; then
    kill -STOP "${pids[@]}" && sleep 2  # let their threads leave the cores
  fi
  stamp=$(date -u +%H:%M:%S)
  echo "=== run $i at $stamp UTC${pids[*]:+, pids ${pids[*]} paused}" >> "$log"
  make -s -C "$top" bench-env 2>&1 | sed "s/^/$stamp /" >> "$log"
  resume
  [ "$i" -lt "$count" ] && sleep "$interval"
done
