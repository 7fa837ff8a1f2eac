"""python -m train.screen: score a PPO run's snapshots by the rule the deployed policies were picked by.

    python -m train.screen train/runs/ppo_n2 [--from 900] [--every 10] [--csv screen.csv]
    python -m train.screen train/runs/ppo_n2 --watch          # follow a run in progress
    python -m train.screen weights/scratch/policy_n2.h train/runs/ppo_n2/last.pt
    python -m train.screen earlier.csv later.csv --plot screen.png --mark 1360   # rows of earlier --csv runs

Each snapshot (model_iK.pt in a run folder, or any checkpoint or exported policy header named) is
driven by its mean action in libgait's environment (train/eval_policy.py), in two stages:
  gate: the profile file (default docs/profiles/tracking.txt, 36 s, -0.75..1.4 m/s) from each of
        --gate-seeds (default 3,4,5), in order; the first fall ends the gate (the rest are not run);
  rank: only for a snapshot that walked every gate seed: eval_policy's built-in profile (24 s) from
        each of --rank-seeds (default 0,1,2).
The pick (docs/TRAINING.md): among the snapshots that walked every gate seed, the most rank seeds walked,
then the lowest mean RMS |vbar - v^d| over the gate runs. A progress line per snapshot; --csv writes
one row per snapshot. The seeds are not `make evaluate`'s (gaitctl's), which reports the deployed
policy.

--watch keeps polling the run folder for new snapshots, and stops when none has appeared for --idle
seconds (default 600). --plot PNG draws, per iteration, how long the gate's first fall came (or the
profile's length for a snapshot that walked every gate seed), with a vertical line at each --mark K.
A .csv path is an earlier screen's --csv output: its rows are read back (for the pick and the plot),
not screened again.

--ray ADDRESS screens the snapshots as Ray tasks (train/sweep.py; `local`: a new instance here, a CPU per
core, no dashboard), one task per snapshot on a CPU of its own: the snapshot's bytes and the profiles
travel with the task, each task checks that its node's libgait_env.so (and the libraries beside it) and
models/digit.xml are the caller's (sha256), and the rows come back in the snapshots' order, so the lines,
the --csv and the pick are those of a run here. A short screen (a user's quick look, and the tests): a
short --profile, one gate seed and one rank seed.
"""
import argparse
import csv
import math
import re
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
FIELDS = ["name", "iter", "gate_walked", "gate_runs", "gate_fall_s", "gate_rms", "rank_walked", "rank_runs",
          "rank_rms"]


def snapshots(path, lo, hi, every):
    """(iteration or None, path) for a run folder's model_iK.pt within [lo, hi] and K % every == 0,
    or for one checkpoint/header file."""
    p = Path(path)
    if p.is_file():
        m = re.fullmatch(r"model_i(\d+)\.pt", p.name)
        return [(int(m.group(1)) if m else None, p)]
    out = []
    for f in p.glob("model_i*.pt"):
        m = re.fullmatch(r"model_i(\d+)\.pt", f.name)
        if m and lo <= int(m.group(1)) <= hi and int(m.group(1)) % every == 0:
            out.append((int(m.group(1)), f))
    return sorted(out)


def pick(rows):
    """The row the rule picks, or None: every gate seed walked; then most rank seeds walked; then the
    lowest gate RMS."""
    ok = [r for r in rows if r["gate_runs"] > 0 and r["gate_walked"] == r["gate_runs"]]
    if not ok:
        return None
    return min(ok, key=lambda r: (-r["rank_walked"], r["gate_rms"]))


def screen_one(env, torch, pol, gate_prof, gate_seeds, rank_prof, rank_seeds):
    from train import eval_policy as ep
    pol.eval()
    act = ep.policy_actor(torch, pol)
    row = {"gate_walked": 0, "gate_runs": 0, "gate_fall_s": "", "gate_rms": math.nan, "rank_walked": 0,
           "rank_runs": 0, "rank_rms": math.nan}
    rms = []
    for s in gate_seeds:
        t, fell, r = ep.run(env, act, s, gate_prof)
        row["gate_runs"] += 1
        if fell:
            row["gate_fall_s"] = f"{t:.2f}"
            break
        row["gate_walked"] += 1
        rms.append(ep.score(r, gate_prof)[0])
    if row["gate_walked"] == len(gate_seeds):
        row["gate_rms"] = float(np.mean(rms))
        rr = []
        for s in rank_seeds:
            t, fell, r = ep.run(env, act, s, rank_prof)
            row["rank_runs"] += 1
            row["rank_walked"] += int(not fell)
            rr.append(ep.score(r, rank_prof)[0])
        row["rank_rms"] = float(np.mean(rr)) if rr else math.nan
    return row


def screen_file(envs, torch, path, n, lib, gate_prof, gate_seeds, rank_prof, rank_seeds):
    """screen_one on an environment of envs ({(latent, input layout): Env}, made on first use), for a run here
    or a task. The screen's profiles command no yaw rate, so a turning-layout policy reads 0 for it."""
    from train.env import Env
    from train.runfiles import load_policy
    pol, _ = load_policy(torch, str(path), n, "screen")
    key = (n, pol.layout)
    if key not in envs:
        envs[key] = Env(latent=n, lib=lib, layout=pol.layout, cmd_change_prob=0.0, max_steps=100000)
    return screen_one(envs[key], torch, pol, gate_prof, gate_seeds, rank_prof, rank_seeds)


def expected_build(lib):
    from train.ppo.ray_sampler import build_hashes
    return build_hashes(lib, REPO / "models" / "digit.xml")


def ray_task(name, data, n, lib, want, gate_prof, gate_seeds, rank_prof, rank_seeds):
    """A Ray task: one snapshot (its file's bytes, data) screened on this node: (row, None, None); (None,
    refusal, None) on another build; (None, None, error) for a file that is not an N = n policy."""
    import os
    import socket
    import tempfile
    import torch
    from train.runfiles import RunError
    torch.set_num_threads(1)
    lib = lib if os.path.isabs(lib) else str(REPO / lib)
    have = expected_build(lib)
    bad = [k for k in sorted(set(have) | set(want)) if have.get(k) != want.get(k)]
    if bad:
        has = f"has sha256 {have[bad[0]][:12]}" if have.get(bad[0]) else "is missing"
        where = Path(lib).parent / bad[0] if bad[0].endswith(".so") else REPO / "models" / "digit.xml"
        return None, (f"on {socket.gethostname()}: {where} {has}, the caller's sha256 "
                      f"{str(want.get(bad[0]))[:12]}: every node must run the caller's build "
                      "(docs/TRAINING.md, On a cluster)"), None
    envs = {}
    with tempfile.TemporaryDirectory(prefix="gait-screen-") as d:
        f = Path(d) / Path(name).name  # its suffix tells a checkpoint from a header
        f.write_bytes(data)
        try:
            return screen_file(envs, torch, f, n, lib, gate_prof, gate_seeds, rank_prof, rank_seeds), None, None
        except RunError as e:
            return None, None, str(e).replace(str(f), name)
        finally:
            for e in envs.values():
                e.close()


def line(row):
    g = f"gate {row['gate_walked']}/{row['gate_runs']}"
    if row["gate_fall_s"]:
        g += f" (fell at {row['gate_fall_s']} s)"
    else:
        g += f", RMS {row['gate_rms']:.3f}"
        g += f"; rank {row['rank_walked']}/{row['rank_runs']}, RMS {row['rank_rms']:.3f}"
    return f"screen: {row['name']}: {g}"


def read_rows(path):
    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            for k in ("gate_walked", "gate_runs", "rank_walked", "rank_runs"):
                r[k] = int(r[k])
            for k in ("gate_rms", "rank_rms"):
                r[k] = float(r[k])
            r["iter"] = int(r["iter"]) if r["iter"] else ""
            rows.append(r)
    return rows


def plot(rows, t_end, path, profile, seeds, marks=()):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    # one series per run folder (a snapshot's parent), so branches of one run can share the axes
    series = {}
    for r in rows:
        if r["iter"] != "":
            fell = bool(r["gate_fall_s"])
            series.setdefault(Path(r["name"]).parent.name, []).append(
                (r["iter"], float(r["gate_fall_s"]) if fell else t_end, not fell))
    many = len(series) > 1
    # with several runs the legend goes under the axes, a row per two runs, so it hides no points
    fig, ax = plt.subplots(figsize=(8, 3.5 + (0.35 * ((len(series) + 1) // 2) if many else 0)))
    for i, (run, pts) in enumerate(series.items()):
        color = f"C{i % 10}"
        for ok, style, label in ((False, "x", "fell"), (True, "o", "walked every gate seed")):
            xs = [k for k, _, p in pts if p == ok]
            if xs or len(series) == 1:
                name = f"{run}: {label}" if len(series) > 1 else label
                ax.plot(xs, [t for k, t, p in pts if p == ok], style, color=color, ms=4, label=f"{name} ({len(xs)})")
    ax.axhline(t_end, color="0.7", lw=0.8)
    for k in marks:
        ax.axvline(k, color="0.5", ls="--", lw=0.8)
    ax.set_xlabel("PPO iteration")
    ax.set_ylabel("s walked before the first fall")
    ax.set_title(f"{Path(profile).name}, seeds {','.join(map(str, seeds))} in order", fontsize=10)
    ax.set_ylim(0, t_end * 1.05)
    if many:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), fontsize=7, ncol=2, frameon=False)
    else:
        ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m train.screen", description=__doc__.splitlines()[0])
    p.add_argument("paths", nargs="+", help="run folders (their model_iK.pt), checkpoint/header files, or the "
                                           ".csv of an earlier screen")
    p.add_argument("--from", dest="lo", type=int, default=0, help="first iteration K of a run folder's snapshots")
    p.add_argument("--to", dest="hi", type=int, default=10 ** 9, help="last iteration K")
    p.add_argument("--every", type=int, default=1, help="only snapshots with K a multiple of this")
    p.add_argument("--profile", default=str(REPO / "docs" / "profiles" / "tracking.txt"),
                   help="the gate's profile file")
    p.add_argument("--gate-seeds", default="3,4,5", help="environment seeds of the gate, run in order until a fall")
    p.add_argument("--rank-seeds", default="0,1,2",
                   help="seeds on the built-in profile for a snapshot through the gate ('' for none)")
    p.add_argument("--lib", default=None, help="libgait_env.so (default as train/env.py)")
    p.add_argument("--csv", default=None, help="write one row per snapshot here")
    p.add_argument("--plot", default=None, metavar="PNG", help="time to the gate's first fall per iteration")
    p.add_argument("--mark", type=int, action="append", default=[], metavar="K",
                   help="with --plot: a vertical line at iteration K (a change of the run)")
    p.add_argument("--watch", action="store_true", help="keep polling the run folders for new snapshots")
    p.add_argument("--idle", type=float, default=600, help="with --watch: stop after this long without one (s)")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="screen the snapshots as Ray tasks on the cluster at ADDRESS (host:port or auto; 'local': "
                        "a new instance here, a CPU per core, no dashboard), one per snapshot; the same rows and "
                        "pick as a run here")
    a = p.parse_intermixed_args(argv)
    try:
        gate_seeds = [int(x) for x in a.gate_seeds.split(",")]
        rank_seeds = [int(x) for x in a.rank_seeds.split(",")] if a.rank_seeds else []
    except ValueError:
        p.error("--gate-seeds and --rank-seeds take comma lists of integers")
    if a.every < 1:
        p.error("--every takes a positive integer")
    for q in a.paths:
        if not Path(q).exists():
            p.error(f"{q}: not found")
    from train import eval_policy as ep
    try:
        gate_prof = ep.Profile.from_file(a.profile)
    except (OSError, ValueError) as e:
        p.error(str(e))
    rank_prof = ep.Profile.builtin()

    import torch
    from train import sweep
    from train.env import default_lib
    from train.ppo.ray_sampler import rel_lib
    from train.runfiles import RunError, policy_latent
    torch.set_num_threads(1)
    if a.ray:
        lib = str(Path(a.lib or default_lib()).resolve())
        if not Path(lib).is_file():
            p.error(f"--lib {lib}: not found (build it: make)")
        try:
            sweep.connect(a.ray)
        except Exception as e:  # one line, not Ray's traceback
            print(f"screen: --ray {a.ray}: {str(e).splitlines()[0] if str(e) else type(e).__name__}", file=sys.stderr)
            return 2
        want, task = expected_build(lib), sweep.task(ray_task)
    envs, rows, seen = {}, [], set()
    out = open(a.csv, "w", newline="") if a.csv else None
    wr = csv.DictWriter(out, fieldnames=FIELDS) if out else None
    if wr:
        wr.writeheader()
    for q in a.paths:
        if q.endswith(".csv"):
            try:
                rows += read_rows(q)
            except (KeyError, ValueError) as e:
                p.error(f"{q}: not a train.screen CSV ({e})")
    a.paths = [q for q in a.paths if not q.endswith(".csv")]
    last_new = time.monotonic()
    try:
        while True:
            todo = [(k, f) for q in a.paths for k, f in snapshots(q, a.lo, a.hi, a.every) if f not in seen]
            refs = {}
            if a.ray:  # every new snapshot's task at once; their rows below, in order
                for k, f in todo:
                    try:
                        n = policy_latent(torch, str(f))
                    except RunError as e:
                        refs[f] = e
                        continue
                    refs[f] = task.remote(str(f), f.read_bytes(), n, rel_lib(lib), want, gate_prof, gate_seeds,
                                          rank_prof, rank_seeds)
            for k, f in todo:
                seen.add(f)
                try:
                    if a.ray:
                        if isinstance(refs[f], RunError):
                            raise refs[f]
                        row, refusal, error = sweep.get(refs[f])
                        if refusal:
                            print(f"screen: --ray {a.ray}: {refusal}", file=sys.stderr)
                            return 2
                        if error:
                            print(f"screen: {f}: {error}", file=sys.stderr)
                            continue
                    else:
                        row = screen_file(envs, torch, f, policy_latent(torch, str(f)), a.lib, gate_prof,
                                          gate_seeds, rank_prof, rank_seeds)
                except RunError as e:
                    print(f"screen: {f}: {e}", file=sys.stderr)
                    continue
                row.update(name=str(f), iter="" if k is None else k)
                rows.append(row)
                print(line(row), flush=True)
                if wr:
                    wr.writerow(row)
                    out.flush()
            if todo:
                last_new = time.monotonic()
            if not a.watch or not a.paths or time.monotonic() - last_new > a.idle:
                break
            time.sleep(min(30.0, a.idle))
    except KeyboardInterrupt:
        pass
    finally:
        for e in envs.values():
            e.close()
        if out:
            out.close()
        if a.ray:
            sweep.connect(None)
    best = pick(rows)
    if a.plot:
        plot(rows, gate_prof.t_end, a.plot, a.profile, gate_seeds, a.mark)
    if best is None:
        print(f"screen: {len(rows)} snapshots; pick: none walked every gate seed")
    else:
        print(f"screen: {len(rows)} snapshots; pick: {best['name']} (gate RMS {best['gate_rms']:.3f}, "
              f"rank {best['rank_walked']}/{best['rank_runs']})")
    return 0 if rows else 1


if __name__ == "__main__":
    sys.exit(main())
