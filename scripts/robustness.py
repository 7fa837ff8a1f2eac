"""make robustness: every controller against the world's perturbations and terrain, and on the closed-loop plant.

Runs `gaitctl sim` (headless MuJoCo, the real controller, the plant in a gait_world set by gaitctl's world
options) for ALIP and the latent policies N = 2, 4, 8, --jobs runs at a time, and writes into --out (default
docs/):

  ROBUSTNESS.md              the failure point of every controller on every axis, the survival and velocity
                             error of every point, the closed-loop plant's row, the command, wall and CPU time
  robustness_survival.png    survival against the value of each axis, one line per controller
  robustness_velerr.png      the velocity error of the runs that survived, likewise
  robustness_results.json    the summary: failure points, every point's survival and error, the closed row
  robustness_runs.jsonl      every run, one JSON line each: its command, outcome and velocity error

The runs file is written as each run ends: a run stopped before it finished takes up again from it (the runs
it holds for the same gaitctl binary and arguments are not run again; --fresh starts over), and at the end it
is rewritten with exactly the runs the report used.

Axes: each perturbation and terrain of gait_world, swept out from nominal (both ways where both exist). A point
is SPEEDS x SEEDS runs of DURATION s at a constant commanded speed (--seed and --world-seed both the seed).
Survival: the run walked its whole duration (no fall, no controller fault). The failure point of a direction:
the first value, going out from nominal, whose survival is below RATE. Once two values in a row are below it,
the values farther out are not run. The closed-loop row: `make evaluate`'s tracking profile and push grid
(train/evaluate.py: its forces, durations, onset phases, speed and tail) and a 20 s walk at 0.5 m/s, each on
--plant models/digit_closed.xml beside the same runs on the controller's own model.
"""
import argparse
import hashlib
import json
import math
import os
import re
import resource
import shlex
import shutil
import sys
import tempfile
import time

import numpy as np

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, TOP)
from train import evaluate as ev  # noqa: E402  (helpers only: profiles, push grid, window velocity)
from train import sweep  # noqa: E402

SPEEDS = (0.25, 0.5, 0.75)
SEEDS = (0, 1)
DURATION = 4.0
RATE = 0.8            # survival below this is a failure
STOP_AFTER = 2        # values in a row below RATE before the farther ones are skipped
CLOSED = "models/digit_closed.xml"
TRACKING = "docs/profiles/tracking.txt"
HOLD = "docs/profiles/hold_+0.50.txt"   # evaluate's push reference: ramp to PUSH_SPEED, hold to 10 s
WALK_S = 20.0

# ADIS16470 (Analog Devices data sheet, Rev. C): rate noise density 0.008 deg/s/sqrt(Hz) rms, in-run bias
# stability 8 deg/hr. The plant draws fresh sensor noise every 1 ms step, so its std is the density over the
# 500 Hz Nyquist band: 0.008 * sqrt(500) deg/s.
ADIS_GYRO_STD = math.radians(0.008 * math.sqrt(500))   # 0.00312 rad/s
ADIS_GYRO_BIAS = math.radians(8 / 3600)                 # 3.9e-5 rad/s

# name, option (B: the value), unit, nominal, values going down from nominal, values going up: out to where
# each controller fails, or to the end of the axis (no damping or armature; gaitctl's bounds on the random
# mass and CoM offsets, 0.9 and 0.2 m)
AXES = [
    ("mass scale", "--mass-scale B", "x", 1.0, [0.85, 0.7, 0.55], [1.15, 1.3, 1.5]),
    ("mass random", "--mass-rand B", "", 0.0, [], [0.1, 0.3, 0.6, 0.9]),
    ("CoM random", "--com-rand B", "m", 0.0, [], [0.02, 0.05, 0.1, 0.2]),
    ("sole friction", "--friction B", "", 1.0, [0.7, 0.5, 0.4, 0.3, 0.2, 0.1], []),  # the model's: 1
    ("joint damping", "--damping-scale B", "x", 1.0, [0.0], [10, 100]),
    ("joint armature", "--armature-scale B", "x", 1.0, [0.0], [10, 100]),
    ("torque limit", "--torque-scale B", "x", 1.0, [0.8, 0.7, 0.6, 0.5, 0.4], []),
    ("actuator delay", "--delay-ticks B", "ms", 0, [], [2, 4, 6, 10, 15, 25, 40, 60]),
    ("torque noise", "--torque-noise B", "N m", 0.0, [], [10, 30, 100, 300]),
    ("encoder noise", "--enc-noise B", "rad", 0.0, [], [0.003, 0.01, 0.03, 0.1]),
    ("encoder bias", "--enc-bias B", "rad", 0.0, [-0.03, -0.1, -0.2], [0.03, 0.1, 0.2]),
    ("encoder offsets", "--enc-offset B", "rad", 0.0, [], [0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5]),
    ("joint rate noise", "--enc-vel-noise B", "rad/s", 0.0, [], [0.3, 1, 3, 10]),
    ("orientation noise", "--ori-noise B", "rad", 0.0, [], [0.005, 0.01, 0.02, 0.05, 0.1, 0.2]),
    ("orientation bias (pitch)", "--ori-bias 0,B,0", "rad", 0.0, [-0.03, -0.1, -0.2, -0.3], [0.03, 0.1, 0.2, 0.3]),
    ("gyro noise", "--gyro-noise B", "rad/s", 0.0, [], [round(ADIS_GYRO_STD, 5), 0.01, 0.03, 0.1, 0.3, 1, 3]),
    ("gyro bias", "--gyro-bias B", "rad/s", 0.0, [], [0.01, 0.03, 0.1, 0.3, 1, 3]),
    ("base velocity noise", "--vel-noise B", "m/s", 0.0, [], [0.03, 0.1, 0.3, 1, 2]),
    ("base velocity bias (x)", "--vel-bias B,0,0", "m/s", 0.0, [-0.1, -0.2, -0.4, -0.8, -1.2, -1.6], [0.1, 0.2, 0.4, 0.8, 1.2, 1.6]),
    ("slope pitch", "--slope-pitch B", "deg", 0.0, [-3, -6, -9, -12, -15, -20, -25], [3, 6, 9, 12]),
    ("slope roll", "--slope-roll B", "deg", 0.0, [], [3, 6, 9, 12]),
    ("stairs (0.4 m tread)", "--step-height B --step-distance 0.4", "m", 0.0, [-0.03, -0.06, -0.1, -0.15, -0.2], [0.03, 0.06, 0.1]),
    ("rough ground (0.5 m)", "--rough-amp B --rough-wavelength 0.5", "m", 0.0, [], [0.01, 0.02, 0.04, 0.08, 0.12, 0.16, 0.2, 0.25]),
]
QUICK_AXES = [("slope pitch", "--slope-pitch B", "deg", 0.0, [-4], [4, 25]),
              ("sole friction", "--friction B", "", 1.0, [0.3], [])]


def fmt(v):
    return f"{v:g}"


def axis_args(option, v):
    return shlex.split(option.replace("B", fmt(v)))


# ---- running ------------------------------------------------------------------------------------

class Pool:
    """Runs sequences of gaitctl sim batches, `jobs` processes at a time. A sequence is a generator that
    yields a batch (a list of run dicts: args, log, planned) and is sent the batch back, run, for its next
    one; it declares `max_runs` so the progress line can bound what is left."""

    def __init__(self, gaitctl, jobs, tmp, quiet, post, cache, journal, build):
        self.gaitctl, self.jobs, self.tmp, self.quiet = gaitctl, jobs, tmp, quiet
        self.post, self.cache, self.journal, self.build = post, cache, journal, build
        self.reused = 0
        self.parse = ev._alip_grid().parse_summary
        self.t0 = time.perf_counter()
        self.done = self.done_planned = 0
        self.total = self.total_planned = 0.0
        self.last_print = 0.0
        self.loads = []

    def progress(self, last, force=False):
        if self.quiet:
            return
        now = time.perf_counter()
        el = now - self.t0
        tty = sys.stderr.isatty()
        if not force and not tty and now - self.last_print < 30:
            return
        self.last_print = now
        left = max(self.total_planned - self.done_planned, 0)
        eta = el / self.done_planned * left if self.done_planned else float("nan")
        frac = self.done / self.total if self.total else 0
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        print(f"{chr(13) if tty else ''}robustness: [{bar}] {self.done}/<={int(self.total)} runs  {el:5.0f} s, "
              f"eta <= {eta:5.0f} s  {last:<46.46s}", end="" if tty else "\n", file=sys.stderr, flush=True)

    def run(self, seqs):
        active = []   # [seq, batch, pending runs, remaining max runs]
        for s, max_runs in seqs:
            self.total += max_runs["runs"]
            self.total_planned += max_runs["sim_s"]
            active.append([s, None, [], max_runs])
        ready = []
        for a in active:
            self._advance(a, ready)
        procs = []
        last_load = 0
        try:
            while ready or procs:
                while ready and len(procs) < self.jobs:
                    a, j = ready.pop(0)
                    old = self.cache.get(run_key(self.build, j["args"]))
                    if old is not None:  # done by an earlier, stopped invocation
                        j.update({k: v for k, v in old.items() if k in RESULT_FIELDS})
                        j["reused"] = True
                        self.reused += 1
                        self._done(a, j, ready)
                        continue
                    j["cmd"] = [self.gaitctl, "sim", *j["args"]] + (["--log", j["log"]] if j.get("log") else [])
                    of = tempfile.TemporaryFile("w+", dir=self.tmp)
                    j["_t0"] = time.perf_counter()
                    procs.append((sweep.popen(j["cmd"], stdout=of, outputs=[j["log"]] if j.get("log") else [], cwd=TOP),
                                  of, a, j))
                time.sleep(0.02)
                if time.perf_counter() - last_load > 10:
                    last_load = time.perf_counter()
                    self.loads.append(os.getloadavg()[0])
                for item in list(procs):
                    p, of, a, j = item
                    if p.poll() is None:
                        continue
                    procs.remove(item)
                    of.seek(0)
                    text = of.read()
                    of.close()
                    self._finish(j, p.returncode, text)
                    self.post(j)
                    self.journal.write(json.dumps(record(j, self.build), sort_keys=True, separators=(",", ":")) + "\n")
                    self.journal.flush()
                    self._done(a, j, ready)
        finally:
            for p, of, _, _ in procs:
                p.kill()
                p.wait()
                of.close()
        self.progress("", force=True)
        if not self.quiet and sys.stderr.isatty():
            print(file=sys.stderr)

    def _done(self, a, j, ready):
        self.done += 1
        self.done_planned += j["planned"]
        a[3]["runs"] -= 1
        a[3]["sim_s"] -= j["planned"]
        a[2] = [x for x in a[2] if x is not j]
        if not a[2]:
            self._advance(a, ready)
        self.progress(f"{j['name']} {'ok' if j['survived'] else 'FELL' if j['fell'] else 'rc %d' % j['rc']}"
                      + (" (reused)" if j.get("reused") else ""))

    def _advance(self, a, ready):
        seq, batch = a[0], a[1]
        try:
            batch = next(seq) if batch is None else seq.send(batch)
        except StopIteration:  # what it did not run leaves the bound
            self.total -= a[3]["runs"]
            self.total_planned -= a[3]["sim_s"]
            a[3]["runs"] = a[3]["sim_s"] = 0
            return
        a[1] = batch
        a[2] = list(batch)
        ready.extend((a, j) for j in batch)

    def _finish(self, j, rc, text):
        s = self.parse(text)
        j["wall"] = time.perf_counter() - j.pop("_t0")
        j["rc"] = rc
        j["tsim"] = s.get("tsim")
        j["fell"] = bool(s.get("fell"))
        j["fall_t"], j["fall_why"] = s.get("fall_t"), s.get("fall_why")
        j["survived"] = rc == 0 and bool(s.get("walked"))
        j["err"] = s.get("err") if j["survived"] else None
        m = re.search(r"^result: FAILED at t = ([0-9.]+) s", text, flags=re.M)
        why = re.findall(r"^gaitctl sim: (.*)$", text, flags=re.M)
        j["fault"] = (f"controller error at t = {float(m.group(1)):.2f} s" + (f" ({why[-1]})" if why else "")) if m else None
        if rc not in (0, 1):
            raise SystemExit(f"robustness: gaitctl exit {rc} on {' '.join(j['cmd'])}: {text.strip()[-400:]}")


def run_dict(name, args, planned, log=None, **kw):
    return dict(name=name, args=args, planned=planned, log=log, **kw)


# what a finished run keeps (and a resumed one takes back): gaitctl's outcome and what its log gave
RESULT_FIELDS = ("rc", "tsim", "fell", "fall_t", "fall_why", "survived", "err", "fault", "wall", "track", "push_times")


def run_key(build, args):
    return json.dumps([build, list(args)])


def record(j, build):
    """One line of robustness_runs.jsonl: the run's identity, command and outcome (no path of this machine)."""
    r = {k: v for k, v in j.items() if k not in ("cmd", "log", "reused")}
    r["command"] = cmd_str(j)
    r["build"] = build
    return finite(r)


def post_run(cfg):
    """What a run's log gives, taken while the log exists: the tracking run's RMS, the push reference's onsets."""
    def post(j):
        if not j.get("log"):
            return
        L = ev.read_csv(j["log"])
        if j["kind"] == "track":
            j["track"] = {"t_end": float(L["t"][-1]) if L else 0.0}
            if L:
                v = ev.window_velocity(L["t"], L["q_base_x"])
                j["track"]["rms"] = float(ev.rms(v - L["cmd_vx"]))
                j["track"]["rms_win"] = float(ev.rms(v - ev.window_command(L["cmd_vx"])))
        elif j["kind"] == "push_ref":
            times = ev.push_times(L, cfg["push_after_t"], cfg["push_phases"]) if L else {}
            j["push_times"] = [[float(ph), float(t)] for ph, t in sorted(times.items())]
    return post


def axis_seq(ctrl, axis, direction, values, cfg):
    """One direction of one axis for one controller: a batch of speeds x seeds per value, out from nominal."""
    name, option, _, _, _, _ = axis
    below = 0
    for v in values:
        batch = [run_dict(f"{ctrl['name']} {name} {fmt(v)} {sp:g} m/s s{sd}",
                          [*ctrl["args"], "--speed", fmt(sp), "--duration", fmt(cfg["duration"]), "--seed", str(sd),
                           "--world-seed", str(sd), *axis_args(option, v)], cfg["duration"],
                          kind="axis", ctrl=ctrl["name"], axis=name, direction=direction, value=v, speed=sp, seed=sd)
                 for sp in cfg["speeds"] for sd in cfg["seeds"]]
        batch = yield batch
        surv = np.mean([j["survived"] for j in batch])
        below = below + 1 if surv < RATE else 0
        if below >= STOP_AFTER:
            return


def nominal_seq(ctrl, cfg):
    yield [run_dict(f"{ctrl['name']} nominal {sp:g} m/s s{sd}",
                    [*ctrl["args"], "--speed", fmt(sp), "--duration", fmt(cfg["duration"]), "--seed", str(sd),
                     "--world-seed", str(sd)], cfg["duration"], kind="axis", ctrl=ctrl["name"], axis="nominal",
                    direction=0, value=None, speed=sp, seed=sd)
           for sp in cfg["speeds"] for sd in cfg["seeds"]]


def plant_args(plant):
    return ["--plant", CLOSED] if plant == "closed" else []


def closed_seq(ctrl, plant, cfg, tmp, pushes):
    """The closed-loop row for one controller on one plant: the tracking profile, a 20 s walk at 0.5 m/s,
    and (for the push controllers) the push-free reference run, then evaluate's push grid."""
    tag = re.sub(r"[^A-Za-z0-9]+", "_", f"{ctrl['name']}_{plant}")
    P = plant_args(plant)
    dur = ["--duration", fmt(cfg["track_dur"])] if cfg["track_dur"] else []
    first = [run_dict(f"{ctrl['name']} {plant} tracking", [*ctrl["args"], *P, "--profile", TRACKING, *dur, "--seed", "0"],
                      cfg["track_dur"] or 36.0, log=os.path.join(tmp, tag + "_track.csv"), kind="track",
                      ctrl=ctrl["name"], plant=plant),
             run_dict(f"{ctrl['name']} {plant} walk {cfg['walk_s']:g} s", [*ctrl["args"], *P, "--speed", "0.5", "--duration",
                      fmt(cfg["walk_s"]), "--seed", "0"], cfg["walk_s"], kind="walk", ctrl=ctrl["name"], plant=plant)]
    if pushes:
        first.append(run_dict(f"{ctrl['name']} {plant} push reference", [*ctrl["args"], *P, "--profile", HOLD, "--seed", "0"],
                              10.0, log=os.path.join(tmp, tag + "_ref.csv"), kind="push_ref", ctrl=ctrl["name"], plant=plant))
    batch = yield first
    if not pushes:
        return
    times = {ph: t for ph, t in batch[-1].get("push_times") or []}
    nominal_times = not times
    if nominal_times:  # the reference did not walk to the first onset: evaluate's nominal onsets
        times = {p: round(cfg["push_after_t"] + p * ev.STEP_S, 3) for p in cfg["push_phases"]}
    grid = [(f, d, p, False) for p in times for f in cfg["push_forces"] for d in cfg["push_durs"]]
    grid += [(f, d, p, True) for f, d, p in cfg["push_extra"] if p in times]
    yield [run_dict(f"{ctrl['name']} {plant} push {f:+g} N {d:g} s ph{p:g}",
                    [*ctrl["args"], *P, "--profile", HOLD, "--duration", fmt(times[p] + d + cfg["push_tail"]),
                     "--push", f"{times[p]:g},{f:g},0,{d:g}", "--seed", "0"], times[p] + d + cfg["push_tail"],
                    kind="push", ctrl=ctrl["name"], plant=plant, force=f, dur=d, phase=p, t_on=times[p],
                    extra=extra, nominal_onset=nominal_times)
           for f, d, p, extra in grid]


# ---- analysis -----------------------------------------------------------------------------------

def cmd_str(j):
    return " ".join(["gaitctl", "sim", *j["args"]] + (["--log", "LOG.csv"] if j.get("log") else []))


def point_stats(runs):
    n = len(runs)
    k = sum(r["survived"] for r in runs)
    errs = [r["err"] for r in runs if r["survived"] and r["err"] is not None]
    return {"n": n, "survived": k, "survival": k / n if n else float("nan"),
            "err_mean": float(np.mean(errs)) if errs else None, "err_max": float(np.max(errs)) if errs else None}


def analyse(ctrls, axes, runs, cfg):
    R = {"points": {}, "failure": {}, "nominal": {}}
    for c in ctrls:
        nom = [r for r in runs if r["kind"] == "axis" and r["ctrl"] == c and r["axis"] == "nominal"]
        R["nominal"][c] = point_stats(nom)
    for a in axes:
        name, _, unit, nominal, down, up = a
        R["points"][name] = {}
        R["failure"][name] = {}
        for c in ctrls:
            pts = {}
            for v in sorted(set(down + up)):
                rr = [r for r in runs if r["kind"] == "axis" and r["ctrl"] == c and r["axis"] == name and r["value"] == v]
                if rr:
                    pts[fmt(v)] = point_stats(rr)
            R["points"][name][c] = pts
            fp = {}
            for d, vals in (("down", down), ("up", up)):
                if not vals:
                    continue
                if R["nominal"][c]["survival"] < RATE:
                    fp[d] = {"at": "nominal", "last_ok": None}
                    continue
                at, last = None, fmt(nominal)
                for v in vals:
                    p = pts.get(fmt(v))
                    if p is None:
                        break
                    if p["survival"] < RATE:
                        at = fmt(v)
                        break
                    last = fmt(v)
                fp[d] = {"at": at, "last_ok": last, "range_end": fmt(vals[-1])}
            R["failure"][name][c] = fp
    # the closed-loop row
    R["closed"] = {}
    for c in ctrls:
        row = {}
        for plant in ("reduced", "closed"):
            e = {}
            t = next((r for r in runs if r["kind"] == "track" and r["ctrl"] == c and r["plant"] == plant), None)
            if t:
                e["track"] = {"command": cmd_str(t), "survived": t["survived"], "fall_t": t["fall_t"],
                              "fall_why": t["fall_why"], "fault": t["fault"], **(t.get("track") or {})}
            w = next((r for r in runs if r["kind"] == "walk" and r["ctrl"] == c and r["plant"] == plant), None)
            if w:
                e["walk"] = {"command": cmd_str(w), "survived": w["survived"], "fall_t": w["fall_t"],
                             "fall_why": w["fall_why"], "fault": w["fault"], "err": w["err"], "tsim": w["tsim"]}
            ref = next((r for r in runs if r["kind"] == "push_ref" and r["ctrl"] == c and r["plant"] == plant), None)
            pu = [r for r in runs if r["kind"] == "push" and r["ctrl"] == c and r["plant"] == plant]
            if ref:
                e["push"] = {"reference": {"command": cmd_str(ref), "survived": ref["survived"], "fall_t": ref["fall_t"]},
                             "nominal_onset": bool(pu and pu[0]["nominal_onset"]),
                             "grid": sum(1 for r in pu if not r["extra"]),
                             "grid_survived": sum(1 for r in pu if not r["extra"] and r["survived"]),
                             "extra": sum(1 for r in pu if r["extra"]),
                             "extra_survived": sum(1 for r in pu if r["extra"] and r["survived"]),
                             "runs": [{k: r[k] for k in ("force", "dur", "phase", "t_on", "extra", "survived", "fall_t")}
                                      for r in pu]}
            row[plant] = e
        R["closed"][c] = row
    return R


# ---- figures ------------------------------------------------------------------------------------

COLORS = {"ALIP": "k", "latent N=2": "tab:blue", "latent N=4": "tab:orange", "latent N=8": "tab:green"}


def figures(R, ctrls, axes, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    files = []
    for what, fn, ylabel in (("survival", "robustness_survival.png", "survival"),
                             ("err_mean", "robustness_velerr.png", "velocity error, m/s")):
        n = len(axes)
        cols = 5 if n > 4 else n
        rows = math.ceil(n / cols)
        fig, axs = plt.subplots(rows, cols, figsize=(3.3 * cols, 2.5 * rows), squeeze=False)
        for i, a in enumerate(axes):
            name, _, unit, nominal, down, up = a
            ax = axs[i // cols][i % cols]
            vals = sorted(set(down + up + [nominal]))
            x = {fmt(v): k for k, v in enumerate(vals)}
            for ci, c in enumerate(ctrls):
                off = 0.07 * (ci - (len(ctrls) - 1) / 2)  # lines of equal values side by side, not on top
                xs, ys = [], []
                for v in vals:
                    p = R["nominal"][c] if v == nominal else R["points"][name][c].get(fmt(v))
                    if p is None or (what == "err_mean" and p[what] is None):
                        continue
                    xs.append(x[fmt(v)] + off)
                    ys.append(p[what])
                ax.plot(xs, ys, "o-", ms=3, lw=1.2, color=COLORS.get(c), label=c)
            ax.axvline(x[fmt(nominal)], color="0.8", lw=0.8, zorder=0)
            if what == "survival":
                ax.axhline(RATE, color="r", lw=0.6, ls=":")
                ax.set_ylim(-0.05, 1.05)
            if name == "gyro noise" and fmt(round(ADIS_GYRO_STD, 5)) in x:
                ax.axvline(x[fmt(round(ADIS_GYRO_STD, 5))], color="tab:red", lw=0.8, ls="--")
            ax.set_xticks(range(len(vals)))
            ax.set_xticklabels([fmt(v) for v in vals], fontsize=6, rotation=60)
            ax.tick_params(axis="y", labelsize=6)
            ax.set_title(f"{name}" + (f", {unit}" if unit else ""), fontsize=8)
            if i % cols == 0:
                ax.set_ylabel(ylabel, fontsize=7)
        for k in range(n, rows * cols):
            axs[k // cols][k % cols].axis("off")
        h, l = axs[0][0].get_legend_handles_labels()
        if n < rows * cols:
            axs[-1][-1].legend(h, l, loc="center", fontsize=9)
        else:
            fig.legend(h, l, loc="lower right", fontsize=8, ncol=len(ctrls))
        runs_per = f"{len(R['speeds'])} speeds x {len(R['seeds'])} seeds per point"
        fig.suptitle(f"Survival against each axis ({runs_per})\nred dotted: the failure rate {RATE * 100:.0f} %; "
                     "grey: nominal; dashed: the ADIS16470's gyro noise" if what == "survival" else
                     f"Mean velocity error of the runs that survived ({runs_per})", fontsize=9)
        fig.tight_layout(rect=(0, 0.03, 1, 0.97))
        fig.savefig(os.path.join(out, fn), dpi=110)
        plt.close(fig)
        files.append(fn)
    return files


# ---- report -------------------------------------------------------------------------------------

def cell_fp(fp):
    if fp["at"] == "nominal":
        return "fails at nominal"
    if fp["at"] is None:
        return f"none to {fp['range_end']}"
    return f"**{fp['at']}** (ok {fp['last_ok']})"


def report(R, ctrls, axes, cfg, info, files, out):
    L = []
    A = L.append
    A("# Robustness: the controllers in a world that is not their model\n")
    A(f"Generated by `{info['command']}` (`make robustness`; scripts/robustness.py). Every number below comes from "
      f"its own {info['runs']} `gaitctl sim` runs ({info['sim_s']:.0f} s simulated), at git {info['git']}.\n")
    A(f"Wall time {info['wall_s']:.0f} s with {info['jobs']} simulations at a time, under `nice`; the simulations took "
      f"{info['cpu_s']:.0f} s of CPU, which is {info['cpu_s'] / info['jobs']:.0f} s of wall time on {info['jobs']} otherwise idle "
      f"cores. The machine was shared: load average {info['load_start'][0]:.2f} at the start, "
      f"{info['load_mean']:.2f} on average (sampled every 10 s), {info['load_end'][0]:.2f} at the end; "
      f"{info['machine']['cores']} cores, {info['machine']['cpu']}.\n")
    if info["reused"]:
        A(f"{info['reused']} of the runs were made by an earlier invocation that was stopped (their own wall time "
          f"{info['reused_wall_s']:.0f} s summed over runs, not in the figure above).\n")
    if cfg["quick"]:
        A("**This is a --quick run (two axes, one speed, one seed, seconds-long runs): a test of the pipeline, "
          "not results.**\n")
    A("## Method\n")
    A(f"- Controllers: {', '.join(c['name'] + ('' if c['status'] == 'ok' else ' (' + c['status'] + ', not run)') for c in info['controllers'])}; "
      "each on its own model (models/digit.xml, `--model`'s default), the plant in the world the options set.")
    A(f"- A point: {len(cfg['speeds'])} speeds ({', '.join(fmt(s) for s in cfg['speeds'])} m/s, `--speed`) x "
      f"{len(cfg['seeds'])} seeds ({', '.join(map(str, cfg['seeds']))}: `--seed` and `--world-seed`), each a "
      f"{fmt(cfg['duration'])} s run from the stand keyframe plus the seed's start noise.")
    A("- Survival: the run walked its whole duration: no fall (base height over the ground beneath it < 0.8 m, or torso "
      "tilt > 1 rad against gravity) and no controller fault. Velocity error: gaitctl sim's (mean |vwin - v^d| over the "
      "run's last half, vwin the base's average velocity over two steps), averaged over the runs that survived.")
    A(f"- Failure point: going out from nominal, the first value whose survival is below {RATE * 100:.0f} % "
      f"(fewer than {math.ceil(RATE * len(cfg['speeds']) * len(cfg['seeds']))} of {len(cfg['speeds']) * len(cfg['seeds'])} runs). "
      f"After {STOP_AFTER} values in a row below it the values farther out are not run (blank below). "
      "\"none to X\": it survived every value out to the end of the range X.")
    A(f"- Sensor noise is drawn afresh at every 1 ms step. For the gyro the sweep passes the figures of an industrial "
      f"MEMS IMU, the ADIS16470 (Analog Devices data sheet, Rev. C, "
      f"https://www.analog.com/media/en/technical-documentation/data-sheets/ADIS16470.pdf: rate noise density "
      f"0.008 deg/s/sqrt(Hz) rms, in-run bias stability 8 deg/hr): "
      f"over the 500 Hz band of 1 kHz samples the noise density is {ADIS_GYRO_STD:.5f} rad/s rms (a swept value, the "
      f"dashed line in the figure), and the bias stability {ADIS_GYRO_BIAS:.1e} rad/s, far below the smallest gyro "
      "bias swept (0.01 rad/s). The other sensors' sweeps have no data-sheet mark: the "
      "orientation and the base velocity are estimates on the robot, and Digit's encoder figures are not published.")
    A("- Each axis moves one field of the world (gaitctl's option in the table) with everything else nominal.\n")
    A("## Failure points\n")
    A("| axis | option | direction | " + " | ".join(ctrls) + " |")
    A("|---|---|---|" + "---|" * len(ctrls))
    for a in axes:
        name, option, unit, nominal, down, up = a
        for d, vals in (("down", down), ("up", up)):
            if not vals:
                continue
            arrow = f"{fmt(nominal)} → {fmt(vals[-1])}"
            A(f"| {name}{', ' + unit if unit else ''} | `{option}` | {arrow} | " +
              " | ".join(cell_fp(R["failure"][name][c][d]) for c in ctrls) + " |")
    A("\nNominal (no world option): " + "; ".join(
        f"{c} {R['nominal'][c]['survived']}/{R['nominal'][c]['n']} survived, velocity error "
        + (f"{R['nominal'][c]['err_mean']:.3f} m/s" if R['nominal'][c]['err_mean'] is not None else "n/a") for c in ctrls) + ".\n")
    for f in files:
        A(f"![{f}]({f})\n")
    A("## Every point\n")
    A("Survived / run, and the mean velocity error (m/s) of the runs that survived; blank: not run (beyond two failing "
      "values).\n")
    for a in axes:
        name, option, unit, nominal, down, up = a
        A(f"### {name}{', ' + unit if unit else ''} (`{option}`)\n")
        A("| value | " + " | ".join(ctrls) + " |")
        A("|---|" + "---|" * len(ctrls))
        for v in sorted(set(down + up + [nominal])):
            cells = []
            for c in ctrls:
                p = R["nominal"][c] if v == nominal else R["points"][name][c].get(fmt(v))
                if p is None:
                    cells.append("")
                else:
                    e = f" ({p['err_mean']:.3f})" if p["err_mean"] is not None else ""
                    cells.append(f"{p['survived']}/{p['n']}{e}")
            A(f"| {fmt(v)}{' (nominal)' if v == nominal else ''} | " + " | ".join(cells) + " |")
        A("")
    A("## The closed-loop plant\n")
    A(f"`--plant {CLOSED}` (closed leg loops, shin and heel springs, through the adapter), the controller on its own "
      "model, beside the same runs on the reduced plant (the controller's model). Tracking: `make evaluate`'s profile "
      f"({TRACKING}, -0.75..1.4 m/s over 36 s, seed 0), RMS of the base's two-step average velocity against the "
      "command (and against the command averaged over the same window). Walk: "
      f"`--speed 0.5 --duration {fmt(cfg['walk_s'])}`. Pushes: `make evaluate`'s grid (train/evaluate.py: forces "
      f"{', '.join(map(str, cfg['push_forces']))} N x durations {', '.join(map(fmt, cfg['push_durs']))} s x onset phases "
      f"{', '.join(map(fmt, cfg['push_phases']))}, and its {len(cfg['push_extra'])} larger pushes), walking {HOLD} "
      f"(ramp to {ev.PUSH_SPEED} m/s), onsets from the push-free run of the same plant, survived = no fall in the "
      f"{fmt(cfg['push_tail'])} s after the push.\n")
    A("| controller | plant | tracking | walk 0.5 m/s | pushes survived |")
    A("|---|---|---|---|---|")

    def outcome(e):
        if e is None:
            return ""
        if e["survived"]:
            return None
        if e.get("fall_t") is not None:
            return f"fell at {e['fall_t']:.2f} s ({e['fall_why']})"
        return e.get("fault") or "failed"

    for c in ctrls:
        for plant in ("reduced", "closed"):
            e = R["closed"][c][plant]
            t = e.get("track")
            ts = ""
            if t:
                o = outcome(t)
                ts = (f"walked 36 s, RMS {t['rms']:.3f} m/s ({t['rms_win']:.3f})" if o is None else
                      f"{o}" + (f"; RMS to then {t['rms']:.3f} m/s" if t.get("rms") is not None and math.isfinite(t["rms"]) else ""))
                if o is None and cfg["track_dur"]:
                    ts = ts.replace("36 s", f"{fmt(cfg['track_dur'])} s")
            w = e.get("walk")
            ws = ""
            if w:
                o = outcome(w)
                ws = f"walked {w['tsim']:.0f} s, error {w['err']:.3f} m/s" if o is None else o
            p = e.get("push")
            ps = "not run (`make evaluate` pushes ALIP and N = 2)"
            if p:
                ps = (f"{p['grid_survived']}/{p['grid']} of the grid, {p['extra_survived']}/{p['extra']} larger")
                if p["nominal_onset"]:
                    ps += (f" (the push-free run fell at {p['reference']['fall_t']:.2f} s: onsets at the nominal "
                           f"{cfg['push_after_t']:g} s + phase x {ev.STEP_S:g} s)")
            A(f"| {c} | {plant} | {ts} | {ws} | {ps} |")
    A("")
    A("The commands: " + "; ".join(f"`{R['closed'][c]['closed']['track']['command']}`" for c in ctrls
                                   if R['closed'][c]['closed'].get('track')) + ".\n")
    with open(os.path.join(out, "ROBUSTNESS.md"), "w") as f:
        f.write("\n".join(L))


# ---- command ------------------------------------------------------------------------------------

def finite(o):
    """Plain JSON: numpy scalars as numbers, NaN as null."""
    if isinstance(o, dict):
        return {str(k): finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [finite(v) for v in o]
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def config(args):
    if args.quick:
        return dict(quick=True, speeds=(0.5,), seeds=(0,), duration=2.0, axes=QUICK_AXES, latents=[2], track_dur=3.0,
                    walk_s=2.0, push_forces=(-40,), push_durs=(0.1,), push_phases=(0.0,), push_after_t=2.0,
                    push_tail=1.0, push_extra=[(-150, 0.1, 0.0)], push_ctrls=("ALIP",))
    return dict(quick=False, speeds=SPEEDS, seeds=SEEDS, duration=DURATION, axes=AXES, latents=[2, 4, 8],
                track_dur=None, walk_s=WALK_S, push_forces=ev.PUSH_FORCES, push_durs=ev.PUSH_DURS,
                push_phases=ev.PUSH_PHASES, push_after_t=3.0, push_tail=ev.PUSH_AFTER,
                push_extra=[(f, d, 0.0) for f in ev.PUSH_EXTRA_FORCES for d in ev.PUSH_EXTRA_DURS],
                push_ctrls=("ALIP", "latent N=2"))


def main():
    ap = argparse.ArgumentParser(prog="scripts/robustness.py", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs", help="where ROBUSTNESS.md, the figures and the results go (default docs/)")
    ap.add_argument("--gaitctl", default=None, help="gaitctl binary (default $GAITCTL, else build/gaitctl)")
    ap.add_argument("--jobs", type=int, default=2, help="simulations at a time (default 2: this machine's cores)")
    ap.add_argument("--quick", action="store_true", help="two axes, one speed and seed, seconds-long runs (tests)")
    ap.add_argument("--quiet", action="store_true", help="no progress line")
    ap.add_argument("--ray", default=None, metavar="ADDRESS",
                    help="run the simulations as Ray tasks on the cluster at ADDRESS ('local': a new instance here), "
                         "--jobs at a time, with the results of a run here; --out must be a path every node sees")
    ap.add_argument("--fresh", action="store_true",
                    help="run everything again (default: take the runs an earlier invocation left in --out's runs file)")
    args = ap.parse_args()
    gaitctl = os.path.abspath(args.gaitctl or os.environ.get("GAITCTL") or os.path.join(TOP, "build", "gaitctl"))
    if not os.access(gaitctl, os.X_OK):
        print(f"robustness: gaitctl not found at {gaitctl} (build it: make, or pass --gaitctl)", file=sys.stderr)
        return 2
    if args.jobs < 1:
        print("robustness: --jobs must be >= 1", file=sys.stderr)
        return 2
    if args.ray:
        try:
            sweep.connect(args.ray)
        except Exception as e:  # one line, not Ray's traceback
            print(f"robustness: --ray {args.ray}: {str(e).splitlines()[0] if str(e) else type(e).__name__}", file=sys.stderr)
            return 2
    out = os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    cfg = config(args)
    t0 = time.perf_counter()
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    load0 = os.getloadavg()
    git = ev.ds.git_rev()
    tmp = tempfile.mkdtemp(prefix="gait-robust-")
    with open(gaitctl, "rb") as f:
        build = hashlib.sha1(f.read()).hexdigest()[:12]
    runs_path = os.path.join(out, "robustness_runs.jsonl")
    cache = {}
    if not args.fresh and os.path.exists(runs_path):
        with open(runs_path) as f:
            for line in f:
                try:
                    r = json.loads(line)
                except ValueError:  # a line cut short when the run was stopped
                    continue
                if r.get("build") == build and "args" in r:
                    cache[run_key(build, r["args"])] = r
    journal = open(runs_path, "a" if cache else "w")
    try:
        allc = ev.controllers(gaitctl, cfg["latents"], tmp)
        ctrls = [c for c in allc if c["status"] == "ok"]
        names = [c["name"] for c in ctrls]
        seqs = []
        nvals = len(cfg["speeds"]) * len(cfg["seeds"])

        def bound(nruns, sim_s):
            return {"runs": nruns, "sim_s": sim_s}
        for c in ctrls:
            seqs.append((nominal_seq(c, cfg), bound(nvals, nvals * cfg["duration"])))
            for a in cfg["axes"]:
                for d, vals in ((-1, a[4]), (1, a[5])):
                    if vals:
                        seqs.append((axis_seq(c, a, d, vals, cfg), bound(nvals * len(vals), nvals * len(vals) * cfg["duration"])))
        for c in ctrls:
            pushes = c["name"] in cfg["push_ctrls"]
            npush = len(cfg["push_forces"]) * len(cfg["push_durs"]) * len(cfg["push_phases"]) + len(cfg["push_extra"])
            for plant in ("reduced", "closed"):
                n = 2 + (1 + npush if pushes else 0)
                s = (cfg["track_dur"] or 36) + cfg["walk_s"] + ((10 + npush * 6.5) if pushes else 0)
                seqs.append((closed_seq(c, plant, cfg, tmp, pushes), bound(n, s)))
        runs = []

        def recording(seq):  # every batch a sequence gets back is also kept
            batch = next(seq)
            while True:
                done = yield batch
                runs.extend(done)
                try:
                    batch = seq.send(done)
                except StopIteration:
                    return
        pool = Pool(gaitctl, args.jobs, tmp, args.quiet, post_run(cfg), cache, journal, build)
        pool.run([(recording(s), b) for s, b in seqs])
        journal.close()
        # in the order of their arguments, not of their ending: the same results and runs file however the
        # runs were scheduled (in parallel, resumed, on Ray)
        runs.sort(key=lambda r: (r["name"], run_key(build, r["args"])))
        R = analyse(names, cfg["axes"], runs, cfg)
        R["speeds"], R["seeds"] = cfg["speeds"], cfg["seeds"]
        files = figures(R, names, cfg["axes"], out)
        wall = time.perf_counter() - t0
        cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        argv = ["--out", args.out, "--jobs", str(args.jobs)] + (["--quick"] if args.quick else [])
        info = {"command": "python scripts/robustness.py " + " ".join(argv), "git": git, "wall_s": wall,
                "cpu_s": (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime), "jobs": args.jobs,
                "load_start": load0, "load_end": os.getloadavg(),
                "load_mean": float(np.mean(pool.loads)) if pool.loads else os.getloadavg()[0],
                "runs": len(runs), "sim_s": sum(r["tsim"] or 0 for r in runs), "reused": pool.reused,
                "reused_wall_s": sum(r.get("wall") or 0 for r in runs if r.get("reused")), "build": build,
                "machine": {k: v for k, v in ev.machine().items() if k != "loadavg"},
                "controllers": [{"name": c["name"], "status": c["status"]} for c in allc]}
        report(R, names, cfg["axes"], cfg, info, files, out)
        cfg_out = {k: v for k, v in cfg.items() if k != "axes"}
        cfg_out["axes"] = [{"name": a[0], "option": a[1], "unit": a[2], "nominal": a[3], "down": a[4], "up": a[5]}
                           for a in cfg["axes"]]
        cfg_out.update(rate=RATE, stop_after=STOP_AFTER, adis16470_gyro_std=ADIS_GYRO_STD)
        with open(os.path.join(out, "robustness_results.json"), "w") as f:
            json.dump(finite({"info": info, "config": cfg_out, "nominal": R["nominal"], "failure": R["failure"],
                              "points": R["points"], "closed": R["closed"]}), f, sort_keys=True, allow_nan=False,
                      separators=(",", ":"))
            f.write("\n")
        with open(runs_path + ".new", "w") as f:  # exactly the runs of this report, in the order above
            for r in runs:
                f.write(json.dumps(record(r, build), sort_keys=True, separators=(",", ":"), allow_nan=False) + "\n")
        os.replace(runs_path + ".new", runs_path)
    finally:
        if not journal.closed:
            journal.close()
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"robustness: {info['runs']} runs ({info['sim_s']:.0f} s simulated, {info['cpu_s']:.0f} s CPU) in "
          f"{wall:.0f} s wall" + (f" ({info['reused']} runs taken from an earlier invocation)" if info["reused"] else "") +
          f" -> {os.path.relpath(out, TOP)}/ROBUSTNESS.md, {', '.join(files)}, robustness_results.json, robustness_runs.jsonl")
    return 0


if __name__ == "__main__":
    sys.exit(main())
