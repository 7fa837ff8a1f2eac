#!/bin/bash
# make bench-env at intervals, each run's lines stamped with the UTC time and appended to a log: this
# machine's speed drifts by 2x within hours, so one run says little about the throughput goal.
# A training run in progress can be paused for each benchmark (SIGSTOP/SIGCONT of its process), so
# that the benchmark has the cores to itself; the pause counts in that run's wall time.
#   scripts/bench_env_series.sh LOG INTERVAL_S COUNT [PAUSE_PID]
# Then: python3 scripts/bench_env_series.py LOG > CSV   (one row per configuration and run)
set -euo pipefail
[ $# -ge 3 ] || { echo "usage: $0 LOG INTERVAL_S COUNT [PAUSE_PID]" >&2; exit 2; }
log=$1 interval=$2 count=$3 pid=${4:-}
top=$(cd "$(dirname "$0")/.." && pwd)
resume() { [ -n "$pid" ] && kill -CONT "$pid" 2>/dev/null || true; }
trap resume EXIT
for ((i = 1; i <= count; i++)); do
  if [ -n "$pid" ]; then
    kill -0 "$pid" 2>/dev/null || pid=""        # the paused run ended: benchmark without it
    [ -n "$pid" ] && kill -STOP "$pid" && sleep 2  # let its threads leave the cores
  fi
  stamp=$(date -u +%H:%M:%S)
  echo "=== run $i at $stamp UTC${pid:+, pid $pid paused}" >> "$log"
  make -s -C "$top" bench-env 2>&1 | sed "s/^/$stamp /" >> "$log"
  resume
  [ "$i" -lt "$count" ] && sleep "$interval"
done
