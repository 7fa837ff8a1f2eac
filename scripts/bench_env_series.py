"""The log of scripts/bench_env_series.sh as CSV on stdout: one row per run and configuration.

    python3 scripts/bench_env_series.py LOG > docs/ppo_runs/bench_env_sK.csv
"""
import csv
import re
import sys

LINE = re.compile(r"^(\d\d:\d\d:\d\d)\s+(\d+) envs?\s+on (\d+) threads?\s*:\s+([\d.]+) planner steps/s median "
                  r"\(worst block\s+([\d.]+)\).*?([\d.]+) ms CPU per planner step;\s+([\d.]+) QP iterations per tick;"
                  r".*?stolen\s+([\d.]+) %")


def main(path):
    out = csv.writer(sys.stdout)
    out.writerow(["time_utc", "envs", "threads", "actions", "planner_steps_per_s", "worst_block",
                  "cpu_ms_per_step", "qp_iter_per_tick", "stolen_pct"])
    actions = "alip"
    for line in open(path):
        if "bench-env:" in line:
            actions = "alip+noise" if "noise" in line else "alip"
        m = LINE.match(line)
        if m:
            t, e, th, sps, worst, cpu, it, st = m.groups()
            out.writerow([t, e, th, actions, sps, worst, cpu, it, st])


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__.strip())
    main(sys.argv[1])
