#!/bin/bash
# Instructions per controller tick in the training environment, by part: a load-independent measure
# of the environment's cost (this machine's speed drifts by 2x; steps/s do not compare across hours).
# Runs `python -m train.bench_env` (one environment, ALIP driving) under valgrind's callgrind.
#   scripts/callgrind_env.sh [BUILD_DIR] [BATCH_STEPS]      (make bench-env-instr)
set -euo pipefail
top=$(cd "$(dirname "$0")/.." && pwd)
build=$(cd "${1:-$top/build}" && pwd)
steps=${2:-40}
command -v valgrind >/dev/null && command -v callgrind_annotate >/dev/null ||
  { echo "callgrind_env: needs valgrind (apt-get install valgrind)" >&2; exit 2; }
out=$(mktemp /tmp/callgrind_env.XXXXXX)
trap 'rm -f "$out" "$out.txt"' EXIT
echo "callgrind_env: $build/libgait.so, $steps batch steps after 10 warm-up steps (one environment), under callgrind..." >&2
(cd "$top" && GAIT_BUILD="$build" valgrind --tool=callgrind --callgrind-out-file="$out" \
  "$top/.venv/bin/python" -m train.bench_env --steps "$steps" --repeats 1 --configs 1:1 --spin-us 0 --lib "$build/libgait.so" >/dev/null 2>&1)
# inclusive instruction counts, and the number of controller ticks (calls of gait_tsc_solve)
callgrind_annotate --inclusive=yes "$out" 2>/dev/null > "$out.txt"
python3 - "$out.txt" <<'PY'
import re, sys
inc = {}
for line in open(sys.argv[1]):
    m = re.match(r"\s*([\d,]+)\s+\([^)]*\)\s+(\S+)", line)
    if m:
        name = m.group(2).split(":")[-1]
        inc[name] = max(inc.get(name, 0), int(m.group(1).replace(",", "")))
ticks = 0
for line in open(sys.argv[1]):
    m = re.search(r"=>\s.*:gait_tsc_solve \((\d+)x\)", line)
    if m: ticks = max(ticks, int(m.group(1)))
if not ticks:
    sys.exit("callgrind_env: no controller ticks found")
# (the environment ticks with gait_tick_plant: the plant's mj_step1 runs the MuJoCo stages that the
# controller's robot terms read, and mj_step2 completes the step)
parts = [("environment step (all)", ["run_episode"]), ("controller tick", ["gait_tick_plant"]),
         ("  robot terms (from the plant's stages)", ["gait_robot_update_staged"]),
         ("  task-space QP (build + OSQP)", ["gait_tsc_solve"]),
         ("    OSQP matrix update + factorisation", ["osqp_update_data_mat"]), ("    OSQP iterations", ["osqp_solve"]),
         ("plant (mj_step1 + mj_step2)", ["mj_step1", "mj_step2"])]
print(f"callgrind_env: {ticks} controller ticks; instructions per tick")
for label, fns in parts:
    v = sum(inc.get(fn, 0) for fn in fns)
    print(f"  {label:40s} {v / ticks / 1e3:8.1f} k")
PY
rm -f "$out.txt"
