"""python -m train evaluate: the paper's simulation results as one command (figures + docs/RESULTS.md).

Runs `gaitctl sim` (headless MuJoCo, the real controller) for the ALIP planner and every latent policy
N = 2, 4, 8 whose weights are trained, --jobs runs at a time, reads the per-planner-step CSV logs and
writes into --out (default docs/):

  eval_tracking.png   velocity-profile tracking over -0.75..1.4 m/s with abrupt changes, and the
                      forward / backward speed staircases (the highest speed each controller holds)
  eval_actions.png    swing-foot landing action p_sw^x at 0.7 and 1.0 m/s
  eval_height.png     constant speed while the commanded base height moves 1.0 -> 0.85 -> 1.1 m
  eval_push.png       survival map of forward/backward pushes (force x duration, at two gait phases)
  eval_latent_pca.png the 2-D latent plane (z for N = 2, its 2-D PCA for N > 2; exported C-header weights on
                      the logged features) beside the 2-D PCA and a random 2-D projection of the 61-D state,
                      while walking across speeds; the k-NN and affine metrics of train/latent_metrics.py
  RESULTS.md          the tables, each with its command and seed, the machine and the wall time
  eval_results.json   every number in RESULTS.md, machine-readable
  profiles/*.txt      the velocity / height profiles the runs used (generated, deterministic)

A latent policy whose weights are marked untrained (gaitctl refuses it without --allow-untrained) is
reported as "not trained" and never run. Measured velocity: the base's x displacement over the last
two steps (0.8 s) divided by 0.8 s, from the logged base position -- what `gaitctl sim` calls vwin.
--quick shrinks every experiment (seconds, a 2 x 1 push grid) for the tests; with --latent 2 it runs ALIP and
N = 2 only (24 runs, about 30 s on two cores).

--ray ADDRESS runs the simulations as Ray tasks (train/sweep.py; `local`: a new instance here), --jobs at a
time: the profiles travel with the tasks and the logs come back, and eval_results.json is the local run's
for the same seeds but for the fields of wall time and the machine's load: info.wall_s, info.load_start,
info.load_end, info.machine.loadavg, and each tracking run's wall and rtf (its wall time and real-time
factor). The command recorded leaves --ray out: where a run ran changes no result. The probes of which
policies are trained, and the analysis, run here.
"""
import argparse
import importlib.util
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

from train import collect
from train import dataset as ds
from train import sweep

TOP = os.path.dirname(ds.TRAIN_DIR)


def shown_path(p):
    """A path as a user of a fresh clone would type it: relative to the repository, or the bare name."""
    r = os.path.relpath(os.path.abspath(p), TOP)
    return os.path.basename(p) if r.startswith("..") else r


PLANNER_DT = 0.02
WIN_S = 0.8          # two steps of 0.4 s: the lateral sway cancels over a gait cycle
STEP_S = 0.4
TRACK_ERR = 0.1      # a staircase level is "tracked" when |mean v - v^d| <= this (scripts/alip_grid.py's bar)

# The push grid (paper: -100 N to 60 N, 0.1 s to 1.5 s, forward and backward).
PUSH_FORCES = (-100, -80, -60, -40, -20, 20, 40, 60)
PUSH_DURS = (0.1, 0.5, 1.0, 1.5)
PUSH_PHASES = (0.0, 0.5)    # fraction of the step at push onset (0: just after touchdown)
# Beyond the paper's range, to find where a controller does fall (onset at phase 0 only: cheap).
PUSH_EXTRA_FORCES = (-250, -200, -150, 100, 150, 200)
PUSH_EXTRA_DURS = (0.5, 1.5)
PUSH_SPEED = 0.5
PUSH_AFTER = 2.5            # seconds simulated after the push ends
SWEEP = (-0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.7, 1.0, 1.2, 1.4)
HEIGHT_SPEED = 0.5


def _alip_grid():
    """scripts/alip_grid.py (the ALIP helper's grid script): its summary parser is reused here."""
    path = os.path.join(TOP, "scripts", "alip_grid.py")
    spec = importlib.util.spec_from_file_location("alip_grid", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ---- numbers ------------------------------------------------------------------------------------

def window_velocity(t, x, win_s=WIN_S):
    """v_k = (x_k - x_{k-w}) / (t_k - t_{k-w}) with w samples spanning win_s; NaN for the first w."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    w = int(round(win_s / PLANNER_DT))
    v = np.full(len(x), np.nan)
    if len(x) > w:
        v[w:] = (x[w:] - x[:-w]) / (t[w:] - t[:-w])
    return v


def window_command(cmd, win_s=WIN_S):
    """The command averaged over the same window as window_velocity (trapezoid over samples k-w..k),
    so the error does not count the measurement's own lag of win_s/2."""
    c = np.asarray(cmd, float)
    w = int(round(win_s / PLANNER_DT))
    out = np.full(len(c), np.nan)
    if len(c) > w:
        cs = np.concatenate([[0.0], np.cumsum(c)])
        s = cs[w + 1:] - cs[:-w - 1]                 # sum of c[k-w..k]
        out[w:] = (s - 0.5 * (c[w:] + c[:-w])) / w   # trapezoid
    return out


def rms(err):
    """Root mean square of the finite entries (NaN when there are none)."""
    e = np.asarray(err, float)
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e ** 2))) if len(e) else float("nan")


def read_csv(path):
    """A gaitctl --log CSV as {column: array}; {} when the file is missing or has no rows."""
    if not os.path.exists(path):
        return {}
    with open(path) as f:
        names = f.readline().strip().split(",")
    a = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if a.size == 0 or len(names) < 2:
        return {}
    return {n: a[:, i] for i, n in enumerate(names)}


def staircase_levels(log, start, step, hold, nlev, t_first=2.0, tail=2.0):
    """Per level of a staircase profile: (v^d, measured mean v over the level's last `tail` s, or None
    when the run ended before the level was complete)."""
    out = []
    if not log:
        return out
    t, x = log["t"], log["q_base_x"]
    tend = t[-1]
    for i in range(nlev):
        t0 = t_first + i * hold
        t1 = t0 + hold
        vd = round(start + i * step, 3)
        if t1 > tend + PLANNER_DT + 1e-9:
            if tend >= t0:
                out.append((vd, None))
            break
        sel = (t >= t1 - tail - 1e-9) & (t < t1 - 1e-9)
        if sel.sum() < 2:
            break
        ts, xs = t[sel], x[sel]
        out.append((vd, float((xs[-1] - xs[0]) / (ts[-1] - ts[0]))))
    return out


def probe_result(levels):
    """Highest |v^d| level completed without a fall, and highest tracked within TRACK_ERR (prefix)."""
    held = [vd for vd, v in levels if v is not None]
    tracked = None
    for vd, v in levels:
        if v is None or abs(v - vd) > TRACK_ERR:
            break
        tracked = vd
    return (held[-1] if held else None), tracked


# ---- profiles -----------------------------------------------------------------------------------

def tracking_profile():
    """-0.75 .. 1.4 m/s with ramps and step changes (the paper's tracking figure spans this range)."""
    return [(0, 0), (1, 0), (3, 0.5), (7, 0.5), (7, 1.0), (11, 1.0), (13, 1.4), (17, 1.4), (17, 0.8),
            (21, 0.8), (21, 0.2), (24, 0.2), (26, -0.5), (29, -0.5), (29, -0.75), (33, -0.75), (33, 0.0),
            (36, 0.0)]


def staircase(start, step, hold, vend, t_first=2.0):
    pts = [(0.0, 0.0), (t_first, start)]
    nlev = int(round((vend - start) / step)) + 1
    for i in range(1, nlev):
        t = t_first + i * hold
        pts += [(t, round(start + (i - 1) * step, 3)), (t, round(start + i * step, 3))]
    pts.append((t_first + nlev * hold, vend))
    return pts, nlev


def hold_profile(v, total, accel=0.35):
    """Ramp from standing to v at `accel` m/s^2, then hold until `total` s."""
    tr = max(1.0, abs(v) / accel)
    return [(0, 0), (round(tr, 3), v), (total, v)]


def height_profile(v, total):
    h = [(0, 1.0), (4, 1.0), (6, 0.85), (10, 0.85), (13, 1.1), (18, 1.1), (20, 1.0), (total, 1.0)]
    # the speed ramps up from standing over the first second, like the other profiles
    return [(0, 0.0, 1.0), (1.5, v, 1.0)] + [(t, v, hh) for t, hh in h[1:]]


def write_profile(path, pts, comment):
    with open(path, "w") as f:
        f.write(f"# {comment}\n# time_s vx_mps vy_mps{' height_m' if len(pts[0]) == 3 else ''}\n")
        for p in pts:
            if len(p) == 2:
                f.write(f"{p[0]:g} {p[1]:g} 0\n")
            else:
                f.write(f"{p[0]:g} {p[1]:g} 0 {p[2]:g}\n")


# ---- controllers --------------------------------------------------------------------------------

def header_meta(path):
    if not os.path.exists(path):
        return {}
    P = "GAIT_W_" + os.path.splitext(os.path.basename(path))[0].upper()
    defs = dict(re.findall(rf"^#define {P}_(TRAINED|SHA256|ENCODER_SHA256|TRAINING|DATA|SOURCE|FINAL_LOSS) (.+)$",
                           open(path).read(), flags=re.M))
    return {k.lower(): v.strip('"') for k, v in defs.items()}


def trained_heights(pol):
    """[lo, hi] when a policy's metadata says it was trained with commanded base heights
    (train/ppo.py --height-range), else None."""
    m = re.findall(r"commanded base heights U\[([0-9.]+), ([0-9.]+)\] m", (pol or {}).get("data", ""))
    return [float(m[-1][0]), float(m[-1][1])] if m else None


# policies beside the paper's layout (gaitctl sim --policy NAME), run as controllers of their own when gaitctl
# has them compiled in: what each is, and the header of its weights when that is not NAME.h
VARIANTS = {"latent N=2 mirror": "policy_n2_mirror", "latent N=2 turn mirror": "policy_n2_turn_mirror",
            "latent N=2 turn": "policy_n2_turn"}
VARIANT_HEADER = {"policy_n2_mirror": "policy_n2.h"}
# the latent policy also run without the controller's speed trim (gaitctl sim --speed-trim 0): the policy
# alone, as the paper has it, beside the default that trims the command by the walked velocity's error
UNTRIMMED = 2
VARIANT_TEXT = {
    "policy_n2_mirror": "policy_n2's weights in the mirror input layout: its encoder reads the state mirrored in "
                        "right stance, so z is one code for a state and its mirror image, and it steps in either "
                        "stance as policy_n2 does in left stance (docs/TRAINING.md)",
    "policy_n2_turn_mirror": "the turn_mirror input layout, which also reads the commanded yaw rate, its encoder "
                             "reading the state mirrored in right stance; fine-tuned from policy_n2's weights with "
                             "yaw rates drawn in its commands (train/recipes/n2_turn_mirror.toml, docs/TRAINING.md)",
    "policy_n2_turn": "the turning input layout, which also reads the commanded yaw rate, fine-tuned from the "
                      "paper's N = 2 with yaw rates drawn in its commands (train/recipes/n2_turn.toml, "
                      "docs/TRAINING.md)",
}


def controllers(gaitctl, latents, tmp):
    """[(name, sim args, status)] -- status "ok" or why it is not run. A latent policy is run only if
    gaitctl itself accepts it (a 0.02 s probe run); its refusal message is kept. The VARIANTS gaitctl
    has compiled in follow, each as a controller of its own."""
    out = [{"name": "ALIP", "args": ["--planner", "alip"], "status": "ok", "n": None}]
    # the headers gaitctl was built from: a candidate's (scripts/gaitctl_with_policy.sh puts them in
    # weights/ beside it), else the repository's
    wdir = os.path.join(os.path.dirname(os.path.abspath(gaitctl)), "weights")
    if not os.path.isdir(wdir):
        wdir = os.path.join(TOP, "weights")
    for n in latents:
        args = ["--planner", "latent", "--latent", str(n)]
        r = subprocess.run([gaitctl, "sim", *args, "--speed", "0.1", "--duration", "0.02"], capture_output=True,
                           text=True, timeout=120, cwd=tmp)
        msg = (r.stderr.strip().splitlines() or [""])[-1]
        pol = header_meta(os.path.join(wdir, f"policy_n{n}.h"))
        enc = header_meta(os.path.join(wdir, f"encoder_n{n}.h"))
        if r.returncode == 0:
            status = "ok"
        elif "untrained" in msg:
            status = "not trained"
        else:
            status = "not available: " + msg
        out.append({"name": f"latent N={n}", "args": args, "status": status, "n": n, "message": msg,
                    "policy": pol, "encoder": enc})
        if n == UNTRIMMED and status == "ok":
            out.append({"name": f"latent N={n}, no trim", "args": args + ["--speed-trim", "0"], "status": "ok",
                        "n": n, "message": "", "policy": pol, "encoder": enc, "untrimmed": True})
    for name, pol in VARIANTS.items():  # only those compiled in (and trained): gaitctl refuses the others
        n = int(re.match(r"policy_n(\d+)_", pol).group(1))
        if n not in latents:
            continue
        args = ["--planner", "latent", "--policy", pol]
        r = subprocess.run([gaitctl, "sim", *args, "--speed", "0.1", "--duration", "0.02"], capture_output=True,
                           text=True, timeout=120, cwd=tmp)
        if r.returncode == 0:
            out.append({"name": name, "args": args, "status": "ok", "n": n, "message": "", "variant": pol,
                        "header": VARIANT_HEADER.get(pol, pol + ".h"),
                        "policy": header_meta(os.path.join(wdir, VARIANT_HEADER.get(pol, pol + ".h"))),
                        "encoder": header_meta(os.path.join(wdir, f"encoder_n{n}.h"))})
    return out


# ---- running ------------------------------------------------------------------------------------

class Runner:
    """Runs gaitctl sim jobs, `jobs` at a time (subprocesses, or Ray tasks once sweep is connected), with
    one progress line on stderr."""

    def __init__(self, gaitctl, jobs, total, quiet):
        self.gaitctl, self.jobs, self.total, self.quiet = gaitctl, jobs, total, quiet
        self.done = 0
        self.t0 = time.perf_counter()
        self.sim_s = 0.0

    def progress(self, last):
        if self.quiet:
            return
        el = time.perf_counter() - self.t0
        eta = el / self.done * (self.total - self.done) if self.done else float("nan")
        tty = sys.stderr.isatty()
        print(f"{chr(13) if tty else ''}evaluate: {self.done}/{self.total} runs  {el:5.0f} s elapsed, "
              f"eta {eta:4.0f} s  last: {last:<48s}", end="" if tty else "\n", file=sys.stderr, flush=True)

    def run(self, batch):
        """batch: list of dicts with 'args' (after `gaitctl sim`), 'log', 'name'. Fills 'rc', 'summary'."""
        parse = _alip_grid().parse_summary
        pending = list(batch)
        procs = []
        try:
            while pending or procs:
                while pending and len(procs) < self.jobs:
                    j = pending.pop(0)
                    j["cmd"] = [self.gaitctl, "sim", *j["args"], "--log", j["log"]]
                    of = open(j["log"] + ".out", "w+")
                    prof = [a for k, a in zip(j["args"], j["args"][1:]) if k == "--profile"]
                    procs.append((sweep.popen(j["cmd"], stdout=of, outputs=[j["log"]], inputs=prof), of, j))
                time.sleep(0.05)
                for item in list(procs):
                    p, of, j = item
                    if p.poll() is None:
                        continue
                    procs.remove(item)
                    of.seek(0)
                    text = of.read()
                    of.close()
                    j["rc"] = p.returncode
                    j["summary"] = parse(text)
                    j["tail"] = [l for l in text.replace("\r", "\n").splitlines() if l.strip()][-2:]
                    # a run that ends without a fall: the controller reported an error (e.g. gait_tick refused the state)
                    m = re.search(r"^result: FAILED at t = ([0-9.]+) s", text, flags=re.M)
                    why = re.findall(r"^gaitctl sim: (.*)$", text, flags=re.M)
                    j["fault"] = (f"controller error at t = {float(m.group(1)):.2f} s"
                                  + (f" ({why[-1]})" if why else "")) if m else None
                    self.sim_s += j["summary"].get("tsim", 0.0)
                    self.done += 1
                    fell = j["summary"].get("fell")
                    self.progress(f"{j['name']} {'FELL' if fell else ('ok' if p.returncode == 0 else 'rc %d' % p.returncode)}")
        finally:
            for p, of, _ in procs:
                p.kill()
                try:
                    p.wait()
                except sweep.BuildMismatch:
                    pass
                of.close()
        return batch


# ---- the experiments ----------------------------------------------------------------------------

def plan(cfg, ctrls, pdir, tmp, seed):
    """Stage-1 jobs (everything but the pushes) and the profile files."""
    jobs = []
    seedargs = ["--seed", str(seed)]

    def job(kind, c, args, **kw):
        name = f"{kind} {c['name']}" + (f" {kw.get('tag', '')}" if kw.get("tag") else "")
        safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", name)
        jobs.append(dict(kind=kind, ctrl=c["name"], args=[*c["args"], *args, *seedargs],
                         log=os.path.join(tmp, safe + ".csv"), name=name, **kw))

    prof = {}
    track = tracking_profile()
    write_profile(os.path.join(pdir, "tracking.txt"), track, "velocity-profile tracking, -0.75..1.4 m/s")
    prof["tracking"] = os.path.join(pdir, "tracking.txt")
    fwd, nf = staircase(cfg["stair_fwd"][0], 0.1, cfg["stair_hold"], cfg["stair_fwd"][1])
    bwd, nb = staircase(cfg["stair_bwd"][0], -0.1, cfg["stair_hold"], cfg["stair_bwd"][1])
    write_profile(os.path.join(pdir, "probe_fwd.txt"), fwd, f"forward staircase: +0.1 m/s every {cfg['stair_hold']:g} s")
    write_profile(os.path.join(pdir, "probe_bwd.txt"), bwd, f"backward staircase: -0.1 m/s every {cfg['stair_hold']:g} s")
    prof["probe_fwd"], prof["probe_bwd"] = os.path.join(pdir, "probe_fwd.txt"), os.path.join(pdir, "probe_bwd.txt")
    cfg["stair_n"] = (nf, nb)
    for v in cfg["sweep"]:
        p = os.path.join(pdir, f"hold_{v:+.2f}.txt")
        write_profile(p, hold_profile(v, cfg["hold_total"]), f"ramp to {v:g} m/s at 0.35 m/s^2, then hold")
        prof[f"hold {v:+.2f}"] = p
    hp = os.path.join(pdir, "height.txt")
    write_profile(hp, height_profile(HEIGHT_SPEED, cfg["height_total"]),
                  f"constant {HEIGHT_SPEED} m/s, base height 1.0 -> 0.85 -> 1.1 -> 1.0 m")
    prof["height"] = hp

    dur = lambda d: ["--duration", f"{d:g}"] if d else []
    for c in ctrls:
        if c["status"] != "ok":
            continue
        job("track", c, ["--profile", prof["tracking"], *dur(cfg["track_dur"])])
        job("probe", c, ["--profile", prof["probe_fwd"], *dur(cfg["stair_dur"])], tag="fwd")
        job("probe", c, ["--profile", prof["probe_bwd"], *dur(cfg["stair_dur"])], tag="bwd")
        for v in cfg["sweep"]:
            job("hold", c, ["--profile", prof[f"hold {v:+.2f}"]], tag=f"{v:+.2f}", v=v)
        if c is ctrls[0] or c["n"] == cfg["ood_latent"]:
            job("height", c, ["--profile", prof["height"], *dur(cfg["height_dur"])])
    return jobs, prof


def push_times(ref_log, t_after, phases):
    """Onset times at which the push-free reference run (same seed and profile: identical until the push)
    is at each step phase: the first planner row after t_after following a touchdown with phase >= p."""
    t, ph, st = ref_log["t"], ref_log["phase"], ref_log["stance"]
    sw = np.where((np.diff(st) != 0) & (t[1:] >= t_after))[0] + 1
    if not len(sw):
        return {}
    k0 = sw[0]
    out = {}
    for p in phases:
        k = k0
        while k + 1 < len(t) and ph[k] < p - 1e-9 and st[k] == st[k0]:
            k += 1
        out[p] = round(float(t[k]), 3)
    return out


def analyse(cfg, ctrls, jobs, pushes, features_tool, model, tmp, gaitctl):
    R = {"controllers": [{k: v for k, v in c.items() if k != "args"} for c in ctrls], "push_tail": cfg["push_tail"]}
    ok = [c["name"] for c in ctrls if c["status"] == "ok"]
    by = lambda kind, cname, **kw: next((j for j in jobs if j["kind"] == kind and j["ctrl"] == cname and
                                         all(j.get(k) == v for k, v in kw.items())), None)
    cmd_of = lambda j: " ".join(["gaitctl", "sim", *[os.path.relpath(a, TOP) if os.path.isabs(a) else a
                                                     for a in j["args"]], "--log", "LOG.csv"])
    # landing targets moved by the controller's min_step_y (the feet would cross), over every run
    R["clamps"] = {c: {"runs": sum(1 for j in jobs + pushes if j["ctrl"] == c and j.get("summary", {}).get("clamps")),
                       "total": sum(j.get("summary", {}).get("clamps") or 0 for j in jobs + pushes if j["ctrl"] == c),
                       "of": sum(1 for j in jobs + pushes if j["ctrl"] == c)} for c in ok}
    # retargets shortened by the controller's retarget_accel, likewise
    R["limits"] = {c: {"runs": sum(1 for j in jobs + pushes if j["ctrl"] == c and j.get("summary", {}).get("limits")),
                       "total": sum(j.get("summary", {}).get("limits") or 0 for j in jobs + pushes if j["ctrl"] == c),
                       "of": sum(1 for j in jobs + pushes if j["ctrl"] == c)} for c in ok}
    # tracking
    R["tracking"] = {}
    for c in ok:
        j = by("track", c)
        L = read_csv(j["log"])
        s = j["summary"]
        if not L:
            R["tracking"][c] = {"command": cmd_of(j), "error": "no log"}
            continue
        v = window_velocity(L["t"], L["q_base_x"])
        cw = window_command(L["cmd_vx"])
        R["tracking"][c] = {
            "command": cmd_of(j), "fell": bool(s.get("fell")), "fall_t": s.get("fall_t"),
            "t_end": float(L["t"][-1]), "rms": rms(v - L["cmd_vx"]), "rms_win": rms(v - cw),
            "drift_y": float(L["q_base_y"][-1] - L["q_base_y"][0]),
            "max_cmd_reached": float(np.max(L["cmd_vx"])), "min_cmd_reached": float(np.min(L["cmd_vx"])),
            "fallbacks": s.get("fallbacks"), "clamps": s.get("clamps"), "limits": s.get("limits"),
            "feet_min": s.get("feet_min"),
            "wall": s.get("wall"), "rtf": s.get("rtf"),
            "_t": L["t"], "_v": v, "_cmd": L["cmd_vx"]}
    # probes
    R["probe"] = {}
    nf, nb = cfg["stair_n"]
    for c in ok:
        row = {}
        for tag, (start, step, n) in (("fwd", (cfg["stair_fwd"][0], 0.1, nf)), ("bwd", (cfg["stair_bwd"][0], -0.1, nb))):
            j = by("probe", c, tag=tag)
            L = read_csv(j["log"])
            lev = staircase_levels(L, start, step, cfg["stair_hold"], n)
            held, tracked = probe_result(lev)
            meas = [v for _, v in lev if v is not None]
            peak = (max(meas) if step > 0 else min(meas)) if meas else None
            row[tag] = {"command": cmd_of(j), "levels": lev, "held": held, "tracked": tracked, "peak": peak,
                        "fell": bool(j["summary"].get("fell")), "fall_t": j["summary"].get("fall_t"),
                        "_t": L.get("t"), "_v": window_velocity(L["t"], L["q_base_x"]) if L else None,
                        "_cmd": L.get("cmd_vx")}
        R["probe"][c] = row
    # constant speeds: speed table, actions, PCA inputs
    R["hold"] = {}
    tail = cfg["hold_tail"]
    for c in ok:
        R["hold"][c] = {}
        for v in cfg["sweep"]:
            j = by("hold", c, v=v)
            L = read_csv(j["log"])
            e = {"command": cmd_of(j), "fell": bool(j["summary"].get("fell")), "fall_t": j["summary"].get("fall_t")}
            if L and not e["fell"]:
                sel = L["t"] >= L["t"][-1] - tail
                ts, xs = L["t"][sel], L["q_base_x"][sel]
                e["v_mean"] = float((xs[-1] - xs[0]) / (ts[-1] - ts[0]))
                ys = L["q_base_y"][sel]  # asked 0: the sideways drift
                e["vy_mean"] = float((ys[-1] - ys[0]) / (ts[-1] - ts[0]))
                e["psw_x_mean"] = float(L["a_psw_x"][sel].mean())
                e["psw_x_std"] = float(L["a_psw_x"][sel].std())
                # the landing point's lateral offset by stance (0: left, 1: right; the right foot swings
                # in left stance): a gait that is its own mirror image lands at +-the same width
                for st, key in ((0, "psw_y_left_stance"), (1, "psw_y_right_stance")):
                    m = sel & (L["stance"] == st)
                    e[key] = float(L["a_psw_y"][m].mean()) if m.any() else None
                e["_t"], e["_psw"] = ts - ts[0], L["a_psw_x"][sel]
                e["_log"] = j["log"]
                e["_sel"] = sel
            R["hold"][c][f"{v:+.2f}"] = e
    # base height
    R["height"] = {}
    for c in ok:
        j = by("height", c)
        if j is None:
            continue
        L = read_csv(j["log"])
        if not L:
            continue
        v = window_velocity(L["t"], L["q_base_x"])
        segs = []
        for a, b, h in ((2.5, 4, 1.0), (7, 10, 0.85), (14, 18, 1.1)):
            sel = (L["t"] >= a) & (L["t"] < b)
            if sel.sum() > 2 and L["t"][-1] >= b - PLANNER_DT:
                segs.append({"height_cmd": h, "t": [a, b], "v_mean": float(np.nanmean(v[sel])),
                             "rms": rms(v[sel] - L["cmd_vx"][sel]),
                             "z_mean": float(L["q_base_z"][sel].mean())})
        R["height"][c] = {"command": cmd_of(j), "fell": bool(j["summary"].get("fell")),
                          "fall_t": j["summary"].get("fall_t"), "segments": segs,
                          "rms": rms(v - L["cmd_vx"]),
                          "_t": L["t"], "_v": v, "_cmd": L["cmd_vx"], "_z": L["q_base_z"], "_h": L["cmd_height"]}
    # pushes
    R["push"] = {}
    for c in ok:
        rows = []
        for j in [p for p in pushes if p["ctrl"] == c]:
            L = read_csv(j["log"])
            ph_on = None
            if L:
                k = np.where(np.abs(L["push_fx"]) > 0)[0]
                ph_on = float(L["phase"][k[0]]) if len(k) else None
            rows.append({"force": j["force"], "dur": j["dur"], "phase": j["phase"], "t_on": j["t_on"],
                         "extra": j["extra"],
                         "phase_logged": ph_on, "survived": j["rc"] == 0 and not j["summary"].get("fell"),
                         "fall_t": j["summary"].get("fall_t"), "fault": j.get("fault"), "rc": j["rc"],
                         "command": cmd_of(j)})
        R["push"][c] = rows
    # latent PCA at run time
    R["pca"] = pca_inputs(cfg, ctrls, R["hold"], features_tool, model, tmp, gaitctl)
    R["latent"] = latent_separation(R["pca"])
    return R


def compiled_weights(gaitctl):
    """{network name: (sha256 prefix, trained)} as `gaitctl info` reports the weights compiled into it."""
    r = subprocess.run([gaitctl, "info"], capture_output=True, text=True, timeout=60)
    return {m.group(1): (m.group(3), m.group(2) != "UNTRAINED")
            for m in re.finditer(r"^\s+(\w+_n\d)\s+[\d-]+\s+(\S+)\s+sha256 ([0-9a-f]+)", r.stdout, flags=re.M)}


def encoder_for(n, compiled):
    """(the exported encoder: weights/encoder_nN.h rebuilt in torch, exactly as the C code computes it,
    or None, why not). None when the header is marked untrained or is not the one compiled into gaitctl."""
    from train import export
    path = os.path.join(TOP, "weights", f"encoder_n{n}.h")
    if not export.trained_header(path):
        return None, "untrained"
    sha = header_meta(path).get("sha256", "")
    c = compiled.get(f"encoder_n{n}")
    if c is None or not sha.startswith(c[0]):
        return None, "weights/ header differs from the one compiled into gaitctl (rebuild)"
    return export.module_from_header(path), "ok"


def pca_inputs(cfg, ctrls, hold, tool, model, tmp, gaitctl):
    """Per walking controller: the 61-D encoder input x of its constant-speed runs (log_features, the
    dataset's own definition) and z = encoder(x) for every trained encoder."""
    import torch
    out = {}
    for c in ctrls:
        # a variant's z is the paper's encoder's (its layout aside); the untrimmed run's is N=2's
        if c["status"] != "ok" or c.get("variant") or c.get("untrimmed"):
            continue
        xs, vs, ss = [], [], []
        for key, e in hold[c["name"]].items():
            if "_log" not in e:
                continue
            log = read_csv(e["_log"])
            d = {"t": log["t"]}
            collect.add_features(d, e["_log"], tool, model, tmp)
            xs.append(d["x"][e["_sel"]])
            vs.append(np.full(int(e["_sel"].sum()), float(key)))
            ss.append(log["stance"][e["_sel"]].astype(int))
        if not xs:
            continue
        x, v, side = np.concatenate(xs), np.concatenate(vs), np.concatenate(ss)
        ns = [c["n"]] if c["n"] else list(cfg["latents"])
        z = {}
        compiled = compiled_weights(gaitctl)
        for n in ns:
            enc, why = encoder_for(n, compiled)
            if enc is None:
                z[n] = None
                cfg.setdefault("encoder_skipped", {})[n] = why
                continue
            with torch.no_grad():
                z[n] = enc(torch.from_numpy(x.astype(np.float32))).numpy().astype(np.float64)
        out[c["name"]] = {"x": x, "v": v, "z": z, "side": side}
    return out


LATENT_SEED = 0          # the random 2-D projection of the state
OWN_AREA_BACC = 0.8      # "each speed has its own area": k-NN balanced accuracy of the speed level at least this


def latent_separation(pca):
    """Per walking controller and encoder N, how well each view of its constant-speed samples sorts the
    commanded speeds (train/latent_metrics.py): z itself, its 2-D PCA (N > 2), and the baselines -- the 2-D
    PCA of the standardised 61-D state and a seeded random 2-D projection of it. Fitted on the first 60 %
    of each speed's samples, scored on the rest. Rows carry the 2-D coordinates ('_p2') for the figure."""
    from train import latent_metrics as lm
    rows = []
    for c, e in pca.items():
        v, side = e["v"], e["side"]
        tr, te = lm.split_per_class(v)

        def view(name, f, dims, p2=None, evr=None, axes=None):
            m = lm.separation(f[tr], f[te], v[tr], v[te], v[tr], v[te], side[tr], side[te])
            m.update(view=name, dims=dims)
            if evr is not None:
                m["evr"] = [float(evr[0]), float(evr[1])]
            if p2 is not None:
                m["_p2"], m["_v"], m["_axes"] = p2, v, axes
            return m

        mu, sd = e["x"][tr].mean(0), e["x"][tr].std(0)
        xs = (e["x"] - mu) / np.where(sd > 1e-9, sd, 1)
        pm, comp, evr = lm.pca_fit(xs[tr])
        px = (xs - pm) @ comp.T
        pr = xs @ lm.random_projection(xs.shape[1], 2, LATENT_SEED)
        base = [view("2-D PCA of the state", px, xs.shape[1], px, evr,
                     (f"PC1 ({100 * evr[0]:.0f} %)", f"PC2 ({100 * evr[1]:.0f} %)")),
                view(f"random 2-D projection of the state (seed {LATENT_SEED})", pr, xs.shape[1], pr, None,
                     ("projection 1", "projection 2"))]
        zs = [(n, z) for n, z in e["z"].items() if z is not None]
        for n, z in zs:
            views = []
            if z.shape[1] == 2:
                views.append(view("z", z, 2, z, None, ("$z_1$", "$z_2$")))
            else:
                zm, zc, zevr = lm.pca_fit(z[tr])
                pz = (z - zm) @ zc.T
                views.append(view("z", z, z.shape[1]))
                views.append(view("2-D PCA of z", pz, z.shape[1], pz, zevr,
                                  (f"PC1 of z ({100 * zevr[0]:.0f} %)", f"PC2 of z ({100 * zevr[1]:.0f} %)")))
            rows.append({"controller": c, "n": n, "views": views + base,
                         "speeds": [float(s) for s in np.unique(v)], "samples": [int(len(tr)), int(len(te))]})
        if not zs:
            rows.append({"controller": c, "n": None, "views": base,
                         "speeds": [float(s) for s in np.unique(v)], "samples": [int(len(tr)), int(len(te))]})
    return rows


def row_name(r):
    """ALIP runs seen through each encoder; a policy's runs through its own."""
    return f"ALIP, encoder N={r['n']}" if r["controller"] == "ALIP" and r["n"] else r["controller"]


def latent_plane(row):
    """The 2-D latent view of a row (z for N = 2, its 2-D PCA for N > 2) and the two baselines."""
    two = [w for w in row["views"] if "_p2" in w]
    lat = next((w for w in two if w["view"] in ("z", "2-D PCA of z")), None)
    return lat, [w for w in two if w is not lat]


def latent_own_area(rows):
    """(rows whose 2-D latent plane gives each speed its own area, rows where it does not), by name, or None
    when no row has a latent plane."""
    own, not_own = [], []
    for r in rows:
        lat, _ = latent_plane(r)
        if lat is not None:
            (own if lat["knn_bacc"] >= OWN_AREA_BACC else not_own).append(row_name(r))
    return (own, not_own) if own or not_own else None


def latent_claim(rows):
    """What the numbers say about the paper's claim that each speed takes its own area of the 2-D latent
    plane, as sentences (nothing here is fixed in advance but the thresholds named)."""
    name = row_name
    own, not_own, beats, not_beats, lobes = [], [], [], [], []
    for r in rows:
        lat, base = latent_plane(r)
        if lat is None:
            continue
        (own if lat["knn_bacc"] >= OWN_AREA_BACC else not_own).append(f"{name(r)} ({lat['knn_bacc']:.2f})")
        better = all(lat["knn_bacc"] > b["knn_bacc"] and lat["knn_r2"] > b["knn_r2"] for b in base)
        best = max(base, key=lambda b: b["knn_bacc"])
        (beats if better else not_beats).append(
            f"{name(r)} ({lat['knn_r2']:.2f} / {lat['knn_bacc']:.2f} against {best['knn_r2']:.2f} / "
            f"{best['knn_bacc']:.2f})")
        if r["n"] == 2:
            lobes.append((name(r), lat["affine_r2"], lat["side_affine_r2"]))
    if not own and not not_own:
        return []
    k = next(w["k"] for r in rows for w in r["views"])
    ncls = max(w["classes"] for r in rows for w in r["views"])
    join = lambda l: "; ".join(l) if l else "none"
    out = [f"Each commanded speed takes its own area of the 2-D latent plane (k-NN balanced accuracy of the "
           f"speed level at least {OWN_AREA_BACC:g}, k = {k}, {ncls} levels, chance {1 / ncls:.2f}) for: "
           f"{join(own)}. Not for: {join(not_own)}.",
           f"The 2-D latent plane sorts the speeds better than both baselines (higher k-NN R² of v_x and higher "
           f"balanced accuracy than the state's 2-D PCA and than its random 2-D projection; in brackets k-NN R² / "
           f"balanced accuracy, against the baseline with the higher accuracy) for: {join(beats)}. "
           f"Not for: {join(not_beats)}."]
    if lobes:
        up = [l for l in lobes if l[2] > l[1]]
        out.append("For N = 2, R² of v_x from one affine map over the plane against one affine map per stance side: "
                   + "; ".join(f"{n}: {a:.2f} against {b:.2f}" for n, a, b in lobes) + ". "
                   + (("A single affine map " + ("is" if len(up) == len(lobes) else "is, for " +
                      ", ".join(l[0] for l in up) + ",") +
                      " the wrong read-out of this plane: the speed lies along different directions on the two stance "
                      "sides, and one map averages them.")
                      if up else "Fitting per stance side does not raise it."))
    return out


# ---- figures ------------------------------------------------------------------------------------

COLORS = {"ALIP": "tab:red", "latent N=2": "tab:blue", "latent N=4": "tab:green", "latent N=8": "tab:purple",
          "latent N=2 turn": "tab:orange", "latent N=2 mirror": "tab:cyan", "latent N=2 turn mirror": "tab:brown"}


def figures(R, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    files = []

    # tracking + staircases
    fig, axs = plt.subplots(3, 1, figsize=(9, 8), dpi=110)
    drawn = False
    for c, e in R["tracking"].items():
        if "_t" in e:
            if not drawn:
                axs[0].plot(e["_t"], e["_cmd"], "k-", lw=2, label="$v_x^d$")
                drawn = True
            axs[0].plot(e["_t"], e["_v"], color=COLORS.get(c), lw=1.2,
                        label=f"{c}: RMS {e['rms']:.3f} m/s" + (f", fell at {e['fall_t']:.1f} s" if e["fell"] else ""))
    axs[0].set_title("Velocity-profile tracking (measured: base displacement over the last 0.8 s)", fontsize=9)
    for ax, tag, title in ((axs[1], "fwd", "forward staircase"), (axs[2], "bwd", "backward staircase")):
        drawn = False
        for c, row in R["probe"].items():
            e = row[tag]
            if e["_t"] is None:
                continue
            if not drawn:
                ax.plot(e["_t"], e["_cmd"], "k-", lw=2, label="$v_x^d$")
                drawn = True
            ax.plot(e["_t"], e["_v"], color=COLORS.get(c), lw=1.2,
                    label=f"{c}: holds {_f(e['held'])}, tracks {_f(e['tracked'])} m/s" +
                    (f" (fell at {e['fall_t']:.1f} s)" if e["fell"] else ""))
        ax.set_title(title, fontsize=9)
    for ax in axs:
        ax.set_ylabel("$v_x$, m/s")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axs[-1].set_xlabel("t, s")
    fig.tight_layout()
    files.append(_save(fig, out, "eval_tracking.png"))

    # actions
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.4), dpi=110, sharey=True)
    for ax, v in zip(axs, ("+0.70", "+1.00")):
        for c, hv in R["hold"].items():
            e = hv.get(v, {})
            if "_t" in e:
                sel = e["_t"] <= 2.0 + 1e-9
                ax.plot(e["_t"][sel], e["_psw"][sel], color=COLORS.get(c), lw=1.3,
                        label=f"{c} (mean {e['psw_x_mean']:.3f} m)")
            elif e:
                ax.plot([], [], color=COLORS.get(c), label=f"{c}: fell")
        ax.set_title(f"$v_x^d$ = {float(v):.1f} m/s", fontsize=9)
        ax.set_xlabel("t, s (2 s of the steady hold)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axs[0].set_ylabel("action $p^{sw}_{x,T}$, m (relative to the base)")
    fig.tight_layout()
    files.append(_save(fig, out, "eval_actions.png"))

    # base height
    fig, axs = plt.subplots(2, 1, figsize=(9, 5.5), dpi=110, sharex=True)
    drawn = False
    for c, e in R["height"].items():
        if not drawn:
            axs[0].plot(e["_t"], e["_cmd"], "k-", lw=2, label="$v_x^d$")
            axs[1].plot(e["_t"], e["_h"], "k-", lw=2, label="commanded height")
            drawn = True
        axs[0].plot(e["_t"], e["_v"], color=COLORS.get(c), lw=1.2,
                    label=f"{c}" + (f" (fell at {e['fall_t']:.1f} s)" if e["fell"] else ""))
        axs[1].plot(e["_t"], e["_z"], color=COLORS.get(c), lw=1.2, label=f"{c}: base height")
    axs[0].set_ylabel("$v_x$, m/s")
    axs[1].set_ylabel("base height, m")
    axs[1].set_xlabel("t, s")
    axs[0].set_title("Out-of-distribution base height at constant speed", fontsize=9)
    for ax in axs:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    files.append(_save(fig, out, "eval_height.png"))

    # push survival map
    ctrl = [c for c in R["push"] if R["push"][c]]
    phases = sorted({r["phase"] for c in ctrl for r in R["push"][c]})
    if ctrl:
        fig, axs = plt.subplots(len(ctrl), len(phases), figsize=(4.3 * len(phases), 2.8 * len(ctrl)), dpi=110,
                                squeeze=False)
        for i, c in enumerate(ctrl):
            rows = R["push"][c]
            for k, p in enumerate(phases):
                F = sorted({r["force"] for r in rows if r["phase"] == p})
                D = sorted({r["dur"] for r in rows if r["phase"] == p})
                ax = axs[i][k]
                M = np.full((len(D), len(F)), np.nan)
                for r in rows:
                    if r["phase"] == p:
                        # 1 survived, 0 fell, 0.25 the controller stopped with an error (not survived either)
                        M[D.index(r["dur"]), F.index(r["force"])] = (1.0 if r["survived"] else
                                                                     (0.25 if r.get("fault") else 0.0))
                ax.imshow(M, cmap="RdYlGn", vmin=0, vmax=1, origin="lower", aspect="auto")
                for a in range(len(D)):
                    for b in range(len(F)):
                        if np.isfinite(M[a, b]):
                            ax.text(b, a, {1.0: "ok", 0.0: "fell"}.get(float(M[a, b]), "error"), ha="center",
                                    va="center", fontsize=7)
                ax.set_xticks(range(len(F)), [f"{f:g}" for f in F], fontsize=7)
                ax.set_yticks(range(len(D)), [f"{d:g}" for d in D], fontsize=7)
                ax.set_xlabel("push force $F_x$, N", fontsize=8)
                ax.set_ylabel("duration, s", fontsize=8)
                ax.set_title(f"{c}, onset at step phase {p:g}", fontsize=9)
        fig.suptitle(f"Push survival while walking at {PUSH_SPEED} m/s (green: walked on {R['push_tail']:g} s after; "
                     "error: gaitctl stopped on a controller error)",
                     fontsize=9)
        fig.tight_layout()
        files.append(_save(fig, out, "eval_push.png"))

    # latent space: rows = controller / encoder, columns = the 2-D latent view and the two baselines
    rows = [r for r in R.get("latent", []) if any("_p2" in w for w in r["views"])]
    if rows:
        ncol = max(len([w for w in r["views"] if "_p2" in w]) for r in rows)
        allv = np.concatenate([w["_v"] for r in rows for w in r["views"] if "_p2" in w])
        fig, axs = plt.subplots(len(rows), ncol, figsize=(3.3 * ncol + 1.0, 2.9 * len(rows)), dpi=100,
                                squeeze=False, layout="constrained")
        sc = None
        for i, r in enumerate(rows):
            lat, base = latent_plane(r)
            cells = ([lat] if lat else [None]) + base
            for k in range(ncol):
                ax = axs[i][k]
                w = cells[k] if k < len(cells) else None
                if w is None:
                    ax.axis("off")
                    continue
                p2 = w["_p2"]
                sc = ax.scatter(p2[:, 0], p2[:, 1], c=w["_v"], s=3, cmap="viridis", vmin=allv.min(),
                                vmax=allv.max(), rasterized=True, linewidths=0)
                what = {"z": "z", "2-D PCA of z": "PCA of z", "2-D PCA of the state": "PCA of the state"}.get(
                    w["view"], "random projection of the state")
                ax.set_title(f"{row_name(r)}: {what}\nk-NN R² {w['knn_r2']:.2f}, balanced acc. {w['knn_bacc']:.2f}",
                             fontsize=8)
                # the axes span 99 % of the points (a few stumbling steps would otherwise shrink the rest)
                lo, hi = np.percentile(p2, [0.5, 99.5], axis=0)
                pad = 0.05 * (hi - lo)
                ax.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
                ax.set_ylim(lo[1] - pad[1], hi[1] + pad[1])
                ax.set_xlabel(w["_axes"][0], fontsize=8)
                ax.set_ylabel(w["_axes"][1], fontsize=8)
                ax.tick_params(labelsize=7)
                ax.grid(alpha=0.25)
        cb = fig.colorbar(sc, ax=axs.ravel().tolist(), shrink=0.6, aspect=40)
        cb.set_label("commanded $v_x$, m/s", fontsize=9)
        cb.ax.tick_params(labelsize=8)
        fig.suptitle("Constant-speed runs in 2-D: the latent plane beside two views of the 61-D state "
                     "(one colour scale; each panel's axes span 99 % of its points)", fontsize=10)
        files.append(_save(fig, out, "eval_latent_pca.png"))
    return files


def _save(fig, out, name):
    import matplotlib.pyplot as plt
    path = os.path.join(out, name)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return name


def _f(x, f="%.2f"):
    return "—" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f % x


# ---- report -------------------------------------------------------------------------------------

def machine():
    cpu = "?"
    try:
        for l in open("/proc/cpuinfo"):
            if l.startswith("model name"):
                cpu = l.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "os": platform.platform(), "python": platform.python_version(),
            "loadavg": os.getloadavg()}


def report(R, args, cfg, files, prof, info):
    L = []
    A = L.append
    A("# Results: the paper's simulation experiments, measured\n")
    A(f"Generated by `{info['command']}` (train/evaluate.py); every number and figure below "
      "comes from the runs of that command. `make evaluate` runs exactly it. "
      + ("**This is a --quick run (shortened experiments, tiny push grid): a test of the pipeline, not results.**"
         if args.quick else ""))
    A("")
    A(f"- Machine: {info['machine']['cpu']}, {info['machine']['cores']} cores, {info['machine']['os']}; "
      f"load average {info['load_start'][0]:.1f} at the start and {info['load_end'][0]:.1f} at the end "
      "(the machine is shared, so wall times are not benchmarks).")
    A(f"- Wall time: {info['wall_s']:.0f} s ({info['wall_s'] / 60:.1f} min) for {info['runs']} simulations "
      f"({info['sim_s']:.0f} s simulated), {args.jobs} at a time.")
    A(f"- Code: git {info['git']}; gaitctl `{info['gaitctl']}`; every run uses "
      f"`--seed {args.seed}` (stand keyframe plus seeded noise) and the default model models/digit.xml.")
    A(f"- Profiles: `{os.path.relpath(os.path.join(args.out, 'profiles'), TOP)}/*.txt` (written by the command; "
      "lines `time vx vy [height]`, piecewise linear, equal times = step change).")
    A("- Measured velocity: base x displacement over the last 0.8 s (two 0.4 s steps) / 0.8 s, from the logged "
      "base position (gaitctl's `vwin`).\n")

    A("## Controllers\n")
    A("| controller | status | weights |")
    A("|---|---|---|")
    for c in R["controllers"]:
        if c["n"] is None:
            A("| ALIP (Gong & Grizzle 2022 style foot placement, libgait/src/planner_alip.c) | run | — |")
        else:
            pol, enc = c.get("policy", {}), c.get("encoder", {})
            A(f"| {c['name']} | **{c['status']}** | {c.get('header') or 'policy_n%d.h' % c['n']}: "
              f"{pol.get('training', '?')} "
              f"(sha256 {pol.get('sha256', '?')[:12]}); encoder_n{c['n']}.h: {enc.get('training', '?')} |")
    un = [c["name"] for c in R["controllers"] if c.get("untrimmed")]
    if un:
        A(f"\nEvery latent controller runs with the controller's speed trim (`gaitctl sim --speed-trim`, default "
          f"0.5 1/s; gait_config.speed_trim_rate): an integral on the walked velocity's error that raises the "
          f"command the policy sees, within the policy's command envelope. *{un[0]}* is the same policy with "
          f"`--speed-trim 0`: the policy alone, as the paper has it.")
    nt = [c["name"] for c in R["controllers"] if c["status"] != "ok"]
    if nt:
        A(f"\n{', '.join(nt)}: not run. gaitctl refuses them "
          f"(`{R['controllers'][[c['name'] for c in R['controllers']].index(nt[0])].get('message', '')}`); "
          "their rows below say \"not trained\" rather than showing numbers from random weights. "
          "Every paper claim about the latent policy is therefore **not tested yet** in this report.")
    A("")

    ctrls = [c["name"] for c in R["controllers"]]
    okc = [c["name"] for c in R["controllers"] if c["status"] == "ok"]
    status = {c["name"]: c["status"] for c in R["controllers"]}

    A("## 1. Velocity-profile tracking (paper: tracking figure)\n")
    A("![tracking](eval_tracking.png)\n")
    A("Profile `tracking.txt`: 0 → 0.5 (ramp) → 1.0 (step) → 1.4 (ramp) → 0.8 (step) → 0.2 (step) → −0.5 (ramp) "
      "→ −0.75 (step) → 0 (step) m/s over 36 s.\n")
    A("| controller | RMS error vs v^d, m/s | RMS vs v^d averaged over the same 0.8 s window, m/s | result | "
      "sideways drift (asked 0), m | QP fallback ticks | feet: smallest lateral distance, m | "
      "landing targets clamped | retargets limited |")
    A("|---|---|---|---|---|---|---|---|---|")
    for c in ctrls:
        if c not in okc:
            A(f"| {c} | {status[c]} | | | | | | | |")
            continue
        e = R["tracking"][c]
        res = (f"fell at t = {e['fall_t']:.2f} s (commanded {np.interp(e['fall_t'], e['_t'], e['_cmd']):.2f} m/s)"
               if e["fell"] else f"walked {e['t_end']:.1f} s")
        feet = "" if e.get("feet_min") is None else f"{e['feet_min']:.3f}"
        A(f"| {c} | {e['rms']:.3f} | {e['rms_win']:.3f} | {res} | {e['drift_y']:+.2f} | {e.get('fallbacks')} | {feet} | "
          f"{e.get('clamps')} | {e.get('limits')} |")
    A("\n*Sideways drift*: the base's y displacement from start to end; the profile asks v_y = 0 throughout.\n")
    A("RMS over the run until its end (or fall), from t = 0.8 s (the first full window). The windowed column "
      "removes the measurement's own lag (0.4 s) at step changes.\n")
    A("*Feet*: the left sole centre's lateral distance from the right one, heading frame, over every tick "
      "(gaitctl's `feet_dy`; the soles are 0.08 m wide).\n")
    A("*Landing targets clamped*: landing targets (one per step start and per retarget during the swing) that "
      "the controller moved to keep the swing foot "
      "`min_step_y` (0.12 m) to its own side of the stance foot; the model has no self-collision, so without it "
      "the legs could pass through each other. Over all of this page's runs: " +
      "; ".join(f"{c} {R['clamps'][c]['total']} in {R['clamps'][c]['runs']} of {R['clamps'][c]['of']} runs"
                for c in okc if c in R.get("clamps", {})) + ".\n")
    A("*Retargets limited*: retargets during the swing that the controller shortened so that they add at most "
      "`retarget_accel` (20 m/s^2) to the swing foot's planned acceleration. Over all of this "
      "page's runs: " +
      "; ".join(f"{c} {R['limits'][c]['total']} in {R['limits'][c]['runs']} of {R['limits'][c]['of']} runs"
                for c in okc if c in R.get("limits", {})) + ".\n")
    A("Commands:\n")
    A("```")
    for c in okc:
        A(R["tracking"][c]["command"])
    A("```\n")

    A("### Highest speed held (staircase probes)\n")
    A(f"From standing, 2 s ramp to the first level, then ±0.1 m/s every {cfg['stair_hold']:g} s. *Holds*: the "
      f"highest level completed without a fall; *tracks*: the highest level up to which every level's measured "
      f"mean velocity (last 2 s of the level) is within {TRACK_ERR} m/s of the command.\n")
    A("| controller | forward: holds | forward: tracks | forward: measured at the highest held level | "
      "backward: holds | backward: tracks | backward: measured at the highest held level |")
    A("|---|---|---|---|---|---|---|")
    for c in ctrls:
        if c not in okc:
            A(f"| {c} | {status[c]} | | | | | |")
            continue
        cells = []
        for tag in ("fwd", "bwd"):
            e = R["probe"][c][tag]
            meas = next((v for vd, v in e["levels"] if vd == e["held"]), None)
            cells += [_f(e["held"]) + (f" (fell at {e['fall_t']:.1f} s)" if e["fell"] else " (did not fall)"),
                      _f(e["tracked"]), _f(meas, "%.3f")]
        A(f"| {c} | " + " | ".join(cells) + " |")
    A("\nFastest measured level mean: " + "; ".join(
        f"{c} forward {_f(R['probe'][c]['fwd']['peak'], '%.3f')}, backward {_f(R['probe'][c]['bwd']['peak'], '%.3f')} m/s"
        for c in okc) + ".")
    A("\n```")
    for c in okc:
        A(R["probe"][c]["fwd"]["command"])
        A(R["probe"][c]["bwd"]["command"])
    A("```\n")
    A("Per level (v^d → measured mean v, m/s; `fell` = the run ended within the level):\n")
    for c in okc:
        for tag in ("fwd", "bwd"):
            lv = R["probe"][c][tag]["levels"]
            A(f"- {c} {tag}: " + ", ".join(f"{vd:+.1f} → {'fell' if v is None else '%+.3f' % v}" for vd, v in lv))
    A("")

    A("### Constant speeds (the runs behind the actions and PCA figures)\n")
    A(f"Ramp from standing at 0.35 m/s², hold until {cfg['hold_total']:g} s; mean over the last "
      f"{cfg['hold_tail']:g} s. Each cell: the measured v_x, then the sideways drift v_y (asked 0), m/s.\n")
    A("| v^d, m/s | " + " | ".join(f"{c}: measured v_x / v_y, m/s" for c in okc) + " |")
    A("|---|" + "---|" * len(okc))
    for v in cfg["sweep"]:
        k = f"{v:+.2f}"
        cells = []
        for c in okc:
            e = R["hold"][c][k]
            cells.append(f"fell at {e['fall_t']:.1f} s" if e["fell"] else
                         f"{_f(e.get('v_mean'), '%.3f')} / {_f(e.get('vy_mean'), '%+.3f')}")
        A(f"| {v:+.2f} | " + " | ".join(cells) + " |")
    A("")

    A("## 2. Swing-foot landing action p_sw^x (paper: actions figure)\n")
    A("![actions](eval_actions.png)\n")
    A("| controller | p_sw^x at 0.7 m/s: mean ± std, m | p_sw^x at 1.0 m/s: mean ± std, m |")
    A("|---|---|---|")
    for c in ctrls:
        if c not in okc:
            A(f"| {c} | {status[c]} | |")
            continue
        cells = []
        for k in ("+0.70", "+1.00"):
            e = R["hold"][c].get(k, {})
            cells.append("fell" if e.get("fell") else
                         (f"{e['psw_x_mean']:.3f} ± {e['psw_x_std']:.3f}" if "psw_x_mean" in e else "—"))
        A(f"| {c} | " + " | ".join(cells) + " |")
    A(f"\nThe logged action a_psw_x (every 50 Hz planner step) over the last {cfg['hold_tail']:g} s of the "
      "constant-speed runs above.\n")
    A("Its lateral part p_sw^y (heading frame, mean over the same steps) by stance: the right foot lands at the "
      "first number (left stance), the left foot at the second. A gait that is its own mirror image lands the "
      "two at the same width; a difference walks sideways where v_y = 0 is asked (section 1's drift).\n")
    A("| controller | " + " | ".join(f"p_sw^y at {k} m/s: left / right stance, m" for k in ("+0.25", "+0.70"))
      + " |")
    A("|---|---|---|")
    for c in okc:
        cells = []
        for k in ("+0.25", "+0.70"):
            e = R["hold"][c].get(k, {})
            lo, hi = e.get("psw_y_left_stance"), e.get("psw_y_right_stance")
            cells.append("fell" if e.get("fell") else (f"{lo:+.3f} / {hi:+.3f}" if lo is not None and hi is not None
                                                       else "—"))
        A(f"| {c} | " + " | ".join(cells) + " |")
    A("\nCommands:\n")
    A("```")
    for c in okc:
        for k in ("+0.70", "+1.00"):
            if k in R["hold"][c]:
                A(R["hold"][c][k]["command"])
    A("```\n")

    A("## 3. Out-of-distribution base height (paper: generalisation figure)\n")
    A("![height](eval_height.png)\n")
    A(f"Profile `height.txt`: {HEIGHT_SPEED} m/s throughout; commanded base height 1.0 m, ramp to 0.85 m "
      "(4–6 s), hold, ramp to 1.1 m (10–13 s), hold, back to 1.0 m (18–20 s). Training data (the paper's and "
      "ours) is at 1.0 m only" + ("".join(
          f"; except that the {c['name']} policy was trained with commanded base heights U[{h[0]:g}, {h[1]:g}] m "
          "(its header's metadata), so for it only the heights outside that range are out of distribution"
          for c in R["controllers"] if (h := trained_heights(c.get("policy")))) or "") + ".\n")
    A("| controller | result | RMS vel. error, whole run | at 1.0 m (2.5–4 s): v, z | at 0.85 m (7–10 s): v, z | "
      "at 1.1 m (14–18 s): v, z |")
    A("|---|---|---|---|---|---|")
    for c in ctrls:
        if c not in okc:
            A(f"| {c} | {status[c]} | | | | |")
            continue
        if c not in R["height"]:
            continue
        e = R["height"][c]
        segs = {s["height_cmd"]: s for s in e["segments"]}
        cells = [f"{segs[h]['v_mean']:.3f} m/s, {segs[h]['z_mean']:.3f} m" if h in segs else "—"
                 for h in (1.0, 0.85, 1.1)]
        A(f"| {c} | {'fell at %.2f s' % e['fall_t'] if e['fell'] else 'walked'} | {e['rms']:.3f} m/s | "
          + " | ".join(cells) + " |")
    A("\n```")
    for c in R["height"]:
        A(R["height"][c]["command"])
    A("```\n")

    A("## 4. Pushes (paper: robustness figure)\n")
    if "eval_push.png" in files:
        A("![push](eval_push.png)\n")
    F = sorted({r["force"] for c in R["push"] for r in R["push"][c] if not r["extra"]})
    D = sorted({r["dur"] for c in R["push"] for r in R["push"][c] if not r["extra"]})
    P = sorted({r["phase"] for c in R["push"] for r in R["push"][c] if not r["extra"]})
    A(f"Walking at {PUSH_SPEED} m/s (ramp as in the constant-speed runs), a force F_x on the base (world x: "
      f"forward is +) for each duration, starting when the push-free run of the same seed is at step phase "
      f"{', '.join('%g' % p for p in P)} (0 = touchdown); survived = no fall in the {cfg['push_tail']:g} s after the push "
      f"ends. Grid: forces {', '.join('%g' % f for f in F)} N × durations {', '.join('%g' % d for d in D)} s.\n")
    A("| controller | survived (paper's range) | falls (force N, duration s, phase) |")
    A("|---|---|---|")
    for c in ctrls:
        if c not in okc:
            A(f"| {c} | {status[c]} | |")
            continue
        rows = [r for r in R["push"].get(c, []) if not r["extra"]]
        if not rows:  # the push grid runs ALIP and the --ood-latent policy with its variants only
            A(f"| {c} | not run (only ALIP and the latent N = {cfg['ood_latent']} policies are pushed: `--ood-latent`) | |")
            continue
        falls = [r for r in rows if not r["survived"]]
        A(f"| {c} | {len(rows) - len(falls)}/{len(rows)} | "
          + (", ".join(f"({r['force']:g}, {r['dur']:g}, {r['phase']:g}" + (", controller error" if r.get("fault") else "")
                       + ")" for r in falls) or "none") + " |")
    ext = [r for c in okc for r in R["push"].get(c, []) if r["extra"]]
    if ext:
        A("\nBeyond the paper's range (onset at phase 0; also in the phase-0 map):\n")
        A("| controller | " + " | ".join(f"{r['force']:+g} N, {r['dur']:g} s" for r in R["push"][okc[0]]
                                        if r["extra"]) + " |")
        A("|---|" + "---|" * sum(r["extra"] for r in R["push"][okc[0]]))
        for c in okc:
            ex = [r for r in R["push"].get(c, []) if r["extra"]]
            if ex:
                A(f"| {c} | " + " | ".join("survived" if r["survived"] else
                                           (f"fell at {r['fall_t']:.1f} s" if r["fall_t"] else
                                            (r["fault"] or "failed")) for r in ex) + " |")
    for c in okc:
        rows = R["push"].get(c, [])
        if rows:
            A(f"\n{c}, largest survived impulse (any push run) forward / backward: "
              f"{_f(max([r['force'] * r['dur'] for r in rows if r['survived'] and r['force'] > 0], default=None), '%.0f')} / "
              f"{_f(min([r['force'] * r['dur'] for r in rows if r['survived'] and r['force'] < 0], default=None), '%.0f')} N·s; "
              f"logged phase at onset: {', '.join(sorted({_f(r['phase_logged'], '%.2f') for r in rows}))}.")
            A(f"Example command: `{rows[0]['command']}`")
    A("")

    A("## 5. Latent space while walking (paper: latent PCA figure)\n")
    if "eval_latent_pca.png" in files:
        A("![latent PCA](eval_latent_pca.png)\n")
    lrows = R.get("latent", [])
    k = next((w["k"] for r in lrows for w in r["views"]), None)
    A(f"The paper's claim: each walking speed takes its own area of the 2-D latent plane. Samples: the last "
      f"{cfg['hold_tail']:g} s of each constant-speed run ({', '.join('%g' % v for v in cfg['sweep'])} m/s; fallen "
      "runs left out), the first 60 % of each speed's samples to fit, the rest to score"
      + (f" ({lrows[0]['samples'][0]} and {lrows[0]['samples'][1]} for {lrows[0]['controller']})" if lrows else "")
      + ". x: the 61-D encoder input (base pose in the stance-foot frame, build/log_features on the logged "
      "state); z: the exported encoder (weights/encoder_nN.h rebuilt in torch by train/export.py's "
      "module_from_header, the function the C code computes) applied to x. The target is the run's commanded "
      "v_x; its level is one of the commanded speeds.\n")
    A(f"- *k-NN R²*: R² of v_x predicted as the mean v_x of the k = {k} nearest training samples (Euclidean);")
    A(f"- *balanced accuracy*: the speed level by a vote of the k = {k} nearest training samples, the fraction "
      "right averaged over the levels (chance: one over the number of levels);")
    A("- *affine R²*: one affine least-squares map from the view to v_x;")
    A("- *per-stance affine R²*: one affine map per stance side (the logged stance foot), scored together.\n")
    A("Views: z itself, its 2-D PCA when N > 2 (for N = 2, z is the plane), and two baselines, the 2-D PCA of the "
      f"state x standardised with the fitting samples' mean and std, and a random orthonormal 2-D projection of "
      f"the same standardised x (seed {LATENT_SEED}). PCAs are fitted on the fitting samples. The metrics: "
      "train/latent_metrics.py. The figure: rows = the runs and the encoder, columns = the 2-D latent plane and the "
      "two baselines, one colour scale.\n")
    A("| runs | view | dims | PC1, PC2 variance | k-NN R² v_x | balanced accuracy | affine R² | per-stance affine R² |")
    A("|---|---|---|---|---|---|---|---|")
    for r in lrows:
        for w in r["views"]:
            ev = f"{100 * w['evr'][0]:.0f} %, {100 * w['evr'][1]:.0f} %" if "evr" in w else "—"
            A(f"| {row_name(r)} | {w['view']} | {w['dims']} | {ev} | {w['knn_r2']:.3f} | {w['knn_bacc']:.3f} | "
              f"{w['affine_r2']:.3f} | {w['side_affine_r2']:.3f} |")
    said = latent_claim(lrows)
    if said:
        A("\n**What holds.** " + " ".join(said))
    for n, why in sorted(cfg.get("encoder_skipped", {}).items()):
        A(f"\nEncoder N = {n}: no z panel -- {why}" +
          (" (a random encoder's PCA would mean nothing)." if why == "untrained" else "."))
    A("")

    L += turning_report(R.get("turning", {}), args.quick)

    A("## Where the paper's claims stand\n")
    for line in claims(R, okc, status):
        A(f"- {line}")
    A("")
    A("## Reproduce\n")
    A("```")
    A("make evaluate            # = python -m train evaluate --out docs (needs the build: make)")
    A(info["command"])
    A("```")
    with open(os.path.join(args.out, "RESULTS.md"), "w") as f:
        f.write("\n".join(L) + "\n")


def claims(R, okc, status):
    out = []
    a = "ALIP"
    pf = R["probe"].get(a, {}).get("fwd")
    if pf:
        out.append(f"*The ALIP planner fails above 1.2 m/s* (paper). Ours, forward staircase: walks without falling "
                   f"up to a commanded {_f(pf['held'])} m/s" +
                   (f" and falls at the next level (t = {pf['fall_t']:.1f} s)" if pf["fell"] else "") +
                   f"; the fastest measured level mean is {_f(pf['peak'], '%.2f')} m/s, and "
                   f"it tracks within {TRACK_ERR} m/s up to {_f(pf['tracked'])} m/s. Against the paper's 1.2 m/s: "
                   + ("higher" if (pf["held"] or 0) > 1.2 else "not higher") + " in commanded speed, "
                   + ("higher" if (pf["peak"] or 0) > 1.2 else "not higher") + " in measured speed.")
    hv = [(float(k), e["v_mean"]) for k, e in R["hold"].get(a, {}).items() if "v_mean" in e]
    if hv:
        worst = max(hv, key=lambda p: abs(p[1] - p[0]))
        out.append(f"ALIP at constant speeds: mean |measured - commanded| {np.mean([abs(v - vd) for vd, v in hv]):.3f} m/s "
                   f"over {len(hv)} speeds; the largest, {worst[1] - worst[0]:+.3f} m/s, at v^d = {worst[0]:+.2f} m/s "
                   "(measured " f"{worst[1]:+.3f})." +
                   "".join(f" Fell holding {float(k):+.2f} m/s (at t = {e['fall_t']:.1f} s)." for k, e in R["hold"][a].items()
                           if e.get("fell")))
    tr = R["tracking"].get(a)
    if tr:
        out.append(f"ALIP on the −0.75..1.4 m/s tracking profile: " +
                   (f"fell at {tr['fall_t']:.1f} s" if tr["fell"] else "completed") +
                   f", RMS {tr['rms']:.3f} m/s.")
    lat = [c for c in okc if c != a]
    if not lat:
        out.append("*The latent policy tracks −0.75..1.4 m/s, outperforms ALIP, tolerates unseen base heights, "
                   "survives −100..60 N pushes, and its latent PCA separates speeds* (paper): **not tested** -- no "
                   "trained latent policy (" + ", ".join(f"{c}: {s}" for c, s in status.items() if c != a) + ").")
    else:
        for c in lat:
            e = R["tracking"][c]
            out.append(f"{c} on the tracking profile: " + (f"fell at {e['fall_t']:.1f} s" if e["fell"] else "completed")
                       + f", RMS {e['rms']:.3f} m/s" + (f" (ALIP {tr['rms']:.3f})." if tr else "."))
        for c in lat:
            rows = [r for r in R["push"].get(c, []) if not r["extra"]]
            if rows:
                n_ok = sum(r["survived"] for r in rows)
                out.append(f"Pushes, {c}: survived {n_ok}/{len(rows)} (paper: all of −100..60 N, 0.1..1.5 s)."
                           + (" Claim met on this grid." if n_ok == len(rows) else " Claim **not met**."))
            h = R["height"].get(c)
            if h:
                th = next((trained_heights(x.get("policy")) for x in R["controllers"] if x["name"] == c), None)
                out.append(f"Base height, {c}: " + ("fell" if h["fell"] else "walked through 0.85..1.1 m")
                           + (f" (its policy trained on {th[0]:g}..{th[1]:g} m)" if th else "") + ".")
    own = latent_own_area(R.get("latent", []))
    if own:
        out.append("*Each walking speed takes its own area of the 2-D latent plane* (paper): holds for "
                   + (", ".join(own[0]) or "none") + "; not for " + (", ".join(own[1]) or "none")
                   + f" (k-NN balanced accuracy of the speed level at least {OWN_AREA_BACC:g}; section 5).")
    rows = [r for r in R["push"].get(a, []) if not r["extra"]]
    if rows:
        ext = [r for r in R["push"].get(a, []) if r["extra"]]
        out.append(f"Pushes, ALIP: survived {sum(r['survived'] for r in rows)}/{len(rows)} of the paper's range "
                   "(the paper shows only its policy there)" +
                   (f"; beyond it, {sum(r['survived'] for r in ext)}/{len(ext)} (falls: " +
                    (", ".join(f"{r['force']:+g} N for {r['dur']:g} s" for r in ext if not r["survived"]) or "none")
                    + ")" if ext else "") + ".")
    h = R["height"].get(a)
    if h:
        out.append(f"Base height, ALIP: " + (f"fell at {h['fall_t']:.1f} s" if h["fell"] else "walked through 0.85..1.1 m")
                   + f", RMS velocity error {h['rms']:.3f} m/s.")
    return out


# ---- turning (beyond the paper: the yaw-rate command) ------------------------------------------

TURN_CTRLS = ("ALIP", "latent N=2")  # and every variant (VARIANTS)
TURN_RAMP = 1.5                # s: speed and yaw rate ramp up together from standing (the radius stays)
TURN_CIRCLE = (0.5, 0.25, 30.0)  # v m/s, w_z rad/s, s: a 2 m-radius circle
TURN_INPLACE = (0.5, 10.0)     # w_z rad/s, s: turning in place (after a 0.5 s ramp)
TURN_EIGHT = (0.5, 0.5)        # v m/s, |w_z| rad/s: a full 1 m-radius circle left, then one right
TURN_QUICK_S = 3.0             # --quick: each turning run this long


def write_turn_profile(path, pts, comment):
    """pts: (time, vx, vy, wz); the header names the columns, as gaitctl requires for wz."""
    with open(path, "w") as f:
        f.write(f"# {comment}\n# columns: time vx vy wz\n")
        for p in pts:
            f.write(" ".join(f"{x:.6g}" for x in p) + "\n")


def turning_profiles():
    """{case: (points, description)}. Speed and yaw rate ramp together, so the radius is the nominal one
    from the first step; each lobe of the figure eight turns exactly 2 pi."""
    v, w, T = TURN_CIRCLE
    wi, Ti = TURN_INPLACE
    ve, we = TURN_EIGHT
    th_ramp = 0.5 * we * TURN_RAMP
    t1 = TURN_RAMP + (2 * np.pi - th_ramp) / we
    t2 = t1 + (2 * np.pi - th_ramp) / we
    eight = [(0, 0, 0, 0), (TURN_RAMP, ve, 0, we), (t1, ve, 0, we), (t1, ve, 0, -we), (t2, ve, 0, -we),
             (t2 + TURN_RAMP, 0, 0, 0), (t2 + TURN_RAMP + 1.0, 0, 0, 0)]
    return {"circle": ([(0, 0, 0, 0), (TURN_RAMP, v, 0, w), (T, v, 0, w)],
                       f"circle: {v:g} m/s at {w:g} rad/s (radius {v / w:g} m) for {T:g} s"),
            "in place": ([(0, 0, 0, 0), (0.5, 0, 0, wi), (Ti, 0, 0, wi)], f"turning in place at {wi:g} rad/s"),
            "figure eight": (eight, f"figure eight: {ve:g} m/s, {we:g} rad/s left for a full circle, then right "
                                    f"(radius {ve / we:g} m)")}


def profile_eval(pts, t):
    """The piecewise-linear command (vx, vy, wz) at times t, as gaitctl reads a profile (at equal times the
    later point wins after that time)."""
    P = np.array(pts, float)
    out = np.empty((len(t), 3))
    for k, tt in enumerate(t):
        if tt <= P[0, 0]:
            out[k] = P[0, 1:]
        elif tt >= P[-1, 0]:
            out[k] = P[-1, 1:]
        else:
            i = np.searchsorted(P[:, 0], tt, side="right") - 1
            a, b = P[i], P[i + 1]
            out[k] = a[1:] + (tt - a[0]) / (b[0] - a[0]) * (b[1:] - a[1:])
    return out


def commanded_path(pts, t_end, p0, dt=0.001):
    """The path the command asks for: (vx, vy) in the frame the yaw rate turns (world axes at the start),
    integrated from p0 at the controller's tick. Returns (t, xy)."""
    t = np.arange(0, t_end + dt / 2, dt)
    c = profile_eval(pts, t)
    th = np.concatenate([[0.0], np.cumsum(c[1:, 2] * dt)])  # the frame turns from the second tick on
    vw = np.c_[np.cos(th) * c[:, 0] - np.sin(th) * c[:, 1], np.sin(th) * c[:, 0] + np.cos(th) * c[:, 1]]
    xy = np.asarray(p0, float) + np.concatenate([[[0.0, 0.0]], np.cumsum(vw[:-1] * dt, axis=0)])
    return t, xy


def fit_circle(xy):
    """Least-squares circle (Kasa): (centre, radius)."""
    x, y = xy[:, 0], xy[:, 1]
    A = np.c_[2 * x, 2 * y, np.ones(len(x))]
    cx, cy, c = np.linalg.lstsq(A, x * x + y * y, rcond=None)[0]
    return np.array([cx, cy]), float(np.sqrt(c + cx * cx + cy * cy))


def cross_track(xy, path):
    """Distance of each point of xy to the nearest point of the (densely sampled) path."""
    d = np.empty(len(xy))
    for k in range(0, len(xy), 256):
        blk = xy[k:k + 256]
        d[k:k + 256] = np.sqrt(((blk[:, None, :] - path[None, :, :]) ** 2).sum(-1)).min(1)
    return d


def heading_summary(text):
    """gaitctl sim's heading line: (RMS, max, turned, commanded) rad, or None."""
    m = re.search(r"heading error: ([0-9.]+) rad RMS, max ([0-9.]+) rad .*turned (-?[0-9.]+) rad, commanded "
                  r"(-?[0-9.]+) rad", text)
    return tuple(float(g) for g in m.groups()) if m else None


def turning_plan(cfg, ctrls, pdir, tmp, seed):
    """The turning runs of ALIP, the latent N = 2 policy and the variants, and their profile files."""
    jobs = []
    for case, (pts, comment) in turning_profiles().items():
        path = os.path.join(pdir, "turn_" + case.replace(" ", "_") + ".txt")
        write_turn_profile(path, pts, comment)
        for c in ctrls:
            if c["status"] != "ok" or (c["name"] not in TURN_CTRLS and not c.get("variant")):
                continue
            name = f"turn {c['name']} {case}"
            args = [*c["args"], "--profile", path, "--seed", str(seed)]
            if cfg.get("turn_dur"):
                args += ["--duration", f"{cfg['turn_dur']:g}"]
            jobs.append(dict(kind="turn", ctrl=c["name"], case=case, pts=pts, args=args, name=name,
                             log=os.path.join(tmp, re.sub(r"[^A-Za-z0-9_.-]+", "_", name) + ".csv")))
    return jobs


def turning_analyse(jobs):
    """Per controller and case: heading error (gaitctl's), the path against the commanded one, the circle's
    fitted radius, the turn in place's drift."""
    R = {}
    for j in [j for j in jobs if j["kind"] == "turn"]:
        L = read_csv(j["log"])
        s = j.get("summary", {})
        text = open(j["log"] + ".out").read() if os.path.exists(j["log"] + ".out") else ""
        e = {"command": " ".join(["gaitctl", "sim", *[os.path.relpath(a, TOP) if os.path.isabs(a) else a
                                                     for a in j["args"]], "--log", "LOG.csv"]),
             "fell": bool(s.get("fell")), "fall_t": s.get("fall_t"), "fault": j.get("fault"),
             "clamps": s.get("clamps"), "feet_min": s.get("feet_min"), "fallbacks": s.get("fallbacks")}
        hd = heading_summary(text)
        if hd:
            e["heading_rms"], e["heading_max"], e["turned"], e["turned_cmd"] = hd
        if L and len(L["t"]) > 10:
            t, xy = L["t"], np.c_[L["q_base_x"], L["q_base_y"]]
            tc, pc = commanded_path(j["pts"], float(t[-1]), xy[0])
            ct = cross_track(xy, pc)
            e["t_end"] = float(t[-1])
            e["cross_track_rms"] = rms(ct)
            e["cross_track_max"] = float(ct.max())
            e["end_error"] = float(np.hypot(*(xy[-1] - pc[-1])))
            yaw_cmd = L["yaw"][0] + np.concatenate([[0.0], np.cumsum(L["cmd_wz"][:-1] * PLANNER_DT)])
            e["_t"], e["_xy"], e["_path"], e["_yaw"] = t, xy, pc, L["yaw"]
            e["_herr"] = np.angle(np.exp(1j * (L["yaw"] - yaw_cmd)))
            if j["case"] == "circle":
                v, w, _ = TURN_CIRCLE
                sel = t >= TURN_RAMP + 2.0
                if sel.sum() > 50:
                    ctr, rad = fit_circle(xy[sel])
                    r = np.hypot(*(xy[sel] - ctr).T)
                    e["radius_cmd"] = v / w
                    e["radius_fit"] = rad
                    e["radius_error"] = rad - v / w
                    e["radius_rms_about_fit"] = rms(r - rad)
                    nominal = xy[0] + np.array([0.0, v / w])
                    e["radius_rms_about_nominal"] = rms(np.hypot(*(xy[sel] - nominal).T) - v / w)
                    e["speed_mean"] = float(np.mean(np.hypot(*np.diff(xy[sel], axis=0).T)) / PLANNER_DT)
            if j["case"] == "in place":
                e["drift_max"] = float(np.hypot(*(xy - xy[0]).T).max())
        R.setdefault(j["ctrl"], {})[j["case"]] = e
    return R


def turning_figure(R, out):
    if not R:
        return []
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axs = plt.subplots(1, 4, figsize=(16, 4.2), dpi=110)
    titles = {"circle": "circle, 2 m radius, 0.5 m/s", "figure eight": "figure eight, 1 m radius, 0.5 m/s",
              "in place": "turning in place, 0.5 rad/s (base drift)"}
    for ax, case in zip(axs[:3], ("circle", "figure eight", "in place")):
        drawn = False
        for c, cases in R.items():
            e = cases.get(case)
            if not e or "_xy" not in e:
                continue
            if not drawn and case != "in place":
                ax.plot(e["_path"][:, 0], e["_path"][:, 1], "k--", lw=1.5, label="commanded")
                drawn = True
            lab = c + (f" (fell at {e['fall_t']:.1f} s)" if e["fell"] else "")
            ax.plot(e["_xy"][:, 0], e["_xy"][:, 1], color=COLORS.get(c), lw=1.1, label=lab)
            ax.plot(*e["_xy"][0], "o", color=COLORS.get(c), ms=4)
            if case == "in place":  # the heading every second
                k = np.arange(0, len(e["_t"]), int(round(1.0 / PLANNER_DT)))
                ax.quiver(e["_xy"][k, 0], e["_xy"][k, 1], np.cos(e["_yaw"][k]), np.sin(e["_yaw"][k]),
                          color=COLORS.get(c), angles="xy", scale_units="xy", scale=20, width=0.004, alpha=0.7)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(titles[case], fontsize=9)
        ax.set_xlabel("x, m", fontsize=8)
        ax.set_ylabel("y, m", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
    ax = axs[3]
    for c, cases in R.items():
        for case, ls in (("circle", "-"), ("figure eight", "--"), ("in place", ":")):
            e = cases.get(case)
            if e and "_herr" in e:
                ax.plot(e["_t"], e["_herr"], ls, color=COLORS.get(c), lw=1, label=f"{c}, {case}")
    ax.set_title("heading error: base yaw minus commanded heading", fontsize=9)
    ax.set_xlabel("t, s", fontsize=8)
    ax.set_ylabel("rad", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=6, ncol=2)
    ax.grid(alpha=0.3)
    fig.suptitle("Turning, seen from above (dot: start; the command frame starts on the world axes)", fontsize=9)
    fig.tight_layout()
    return [_save(fig, out, "eval_turning.png")]


def turning_report(R, quick):
    """The turning section of RESULTS.md, as lines."""
    L = ["## 6. Turning (beyond the paper: a yaw-rate command)\n"]
    if not R:
        return L + ["Not run: neither ALIP nor the latent N = 2 policy ran.\n"]
    L.append("![turning](eval_turning.png)\n")
    L.append("The command is (v_x, v_y, ω_z): (v_x, v_y) in the command frame, the world axes turned by the "
             "integral of ω_z; the torso's held heading turns with it (gaitctl sim `--yaw-rate`, profile column "
             "`wz`). Profiles `turn_circle.txt`, `turn_in_place.txt`, `turn_figure_eight.txt`: speed and yaw rate "
             f"ramp up together over {TURN_RAMP:g} s from standing (the in-place turn over 0.5 s)"
             + (f"; **--quick: each run {TURN_QUICK_S:g} s, not the full cases**" if quick else "") + ".\n")
    L.append("| controller | case | result | heading error RMS / max, rad | turned / commanded, rad | "
             "cross-track RMS / max, m | end position error, m | circle: fitted radius (error), m | "
             "in place: drift, m | landing targets clamped |")
    L.append("|---|---|---|---|---|---|---|---|---|---|")
    for c, cases in R.items():
        for case in ("circle", "in place", "figure eight"):
            e = cases.get(case)
            if not e:
                continue
            res = (f"fell at {e['fall_t']:.2f} s" if e["fell"] else
                   (e["fault"] if e.get("fault") else f"walked {_f(e.get('t_end'), '%.1f')} s"))
            rad = (f"{e['radius_fit']:.3f} ({e['radius_error']:+.3f})" if "radius_fit" in e else "")
            L.append(f"| {c} | {case} | {res} | {_f(e.get('heading_rms'), '%.4f')} / {_f(e.get('heading_max'), '%.3f')} | "
                     f"{_f(e.get('turned'), '%.2f')} / {_f(e.get('turned_cmd'), '%.2f')} | "
                     f"{_f(e.get('cross_track_rms'), '%.3f')} / {_f(e.get('cross_track_max'), '%.3f')} | "
                     f"{_f(e.get('end_error'), '%.3f')} | {rad} | {_f(e.get('drift_max'), '%.3f') if case == 'in place' else ''} | "
                     f"{e.get('clamps')} |")
    L.append("\n*Heading error*: gaitctl's, over every tick: base yaw minus the commanded heading (start yaw plus "
             "the integral of ω_z), wrapped. *Cross-track*: the base's distance to the nearest point of the "
             "commanded path (the command integrated from the start position, the frame starting on the world "
             "axes). *End position error*: against where the command would have put it, so it also counts the "
             "lag along the path. *Fitted radius*: a least-squares circle through the base positions from "
             f"t = {TURN_RAMP + 2:g} s.\n")
    L.append("*latent N=2* is the paper's policy, trained without turning. Its inputs (velocity error, "
             "desired velocity, the previous action) and its action are heading-frame quantities, so the "
             "turning command frame steers it with no change of input layout; how far it follows is what "
             "its rows measure.\n")
    variants = [c for c in VARIANTS if c in R]
    for c in variants:
        L.append(f"*{c}* (`--policy {VARIANTS[c]}`): {VARIANT_TEXT[VARIANTS[c]]}.\n")
    if not any(VARIANTS[c].startswith("policy_n2_turn") for c in variants):
        L.append("No policy that reads the yaw rate (`--policy policy_n2_turn_mirror`, `policy_n2_turn`) is "
                 "compiled into this gaitctl.\n")
    L.append("Commands:\n")
    L.append("```")
    for c, cases in R.items():
        for case in ("circle", "in place", "figure eight"):
            if case in cases:
                L.append(cases[case]["command"])
    L.append("```\n")
    return L


# ---- command ------------------------------------------------------------------------------------

def config(args):
    if args.quick:
        return dict(stair_fwd=(0.6, 0.8), stair_bwd=(-0.4, -0.5), stair_hold=1.5, stair_dur=None,
                    track_dur=4.0, sweep=(0.7, 1.0), hold_total=4.0, hold_tail=1.5, height_total=22.0,
                    height_dur=3.0, turn_dur=TURN_QUICK_S, push_forces=(-40, 40), push_durs=(0.1,), push_phases=(0.0,),
                    push_after_t=2.0, push_tail=1.0, push_extra=[(-150, 0.1, 0.0)], latents=args.latent,
                    ood_latent=args.ood_latent)
    return dict(stair_fwd=(0.6, 2.0), stair_bwd=(-0.4, -1.5), stair_hold=4.0, stair_dur=None,
                track_dur=None, sweep=SWEEP, hold_total=10.0, hold_tail=5.0, height_total=22.0, height_dur=None,
                push_forces=PUSH_FORCES, push_durs=PUSH_DURS, push_phases=PUSH_PHASES, push_after_t=3.0,
                push_tail=PUSH_AFTER, latents=args.latent, ood_latent=args.ood_latent,
                push_extra=[(f, d, 0.0) for f in PUSH_EXTRA_FORCES for d in PUSH_EXTRA_DURS])


def add_args(p):
    p.add_argument("--out", default=os.path.join(TOP, "docs"), help="where the figures and RESULTS.md go (default docs/)")
    p.add_argument("--gaitctl", default=None, help="gaitctl binary (default $GAITCTL, else build/gaitctl)")
    p.add_argument("--jobs", type=int, default=2, help="simulations at a time (default 2: this machine's cores)")
    p.add_argument("--seed", type=int, default=0, help="--seed of every gaitctl sim run (default 0)")
    p.add_argument("--latent", type=lambda s: [int(v) for v in s.split(",") if v], default=[2, 4, 8],
                   help="latent policies to evaluate when trained (default 2,4,8)")
    p.add_argument("--ood-latent", type=int, default=2,
                   help="the latent policy of the base-height and push experiments (default 2)")
    p.add_argument("--quick", action="store_true", help="seconds-long experiments and a 2-point push grid (tests)")
    p.add_argument("--keep-logs", default=None, metavar="DIR", help="keep every CSV log in DIR")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run the simulations as Ray tasks on the cluster at ADDRESS (host:port or auto; 'local': "
                        "a new instance here, a CPU per core, no dashboard), --jobs at a time; the same "
                        "eval_results.json as a run here but for its wall-time and load fields")


def main(args):
    import signal
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # so the running simulations are stopped too
    gaitctl = os.path.abspath(args.gaitctl or collect.default_gaitctl())
    if not (os.path.isfile(gaitctl) and os.access(gaitctl, os.X_OK)):
        print(f"evaluate: gaitctl not found at {gaitctl} (build it: make, or pass --gaitctl)", file=sys.stderr)
        return 2
    tool = os.path.join(os.path.dirname(gaitctl), "log_features")
    if not os.access(tool, os.X_OK):
        print(f"evaluate: {tool} missing (make builds it next to gaitctl)", file=sys.stderr)
        return 2
    if args.jobs < 1 or any(n not in (2, 4, 8) for n in args.latent):
        print("evaluate: --jobs must be >= 1 and --latent values 2, 4 or 8", file=sys.stderr)
        return 2
    if args.ray:
        try:
            sweep.connect(args.ray)
        except Exception as e:  # one line, not Ray's traceback
            print(f"evaluate: --ray {args.ray}: {str(e).splitlines()[0] if str(e) else type(e).__name__}",
                  file=sys.stderr)
            return 2
    try:
        return _main(args, gaitctl, tool)
    except sweep.BuildMismatch as e:
        print(f"evaluate: --ray {args.ray}: {e}", file=sys.stderr)
        return 2
    finally:
        if args.ray:
            sweep.connect(None)


def _main(args, gaitctl, tool):
    model = os.path.join(TOP, "models", "digit.xml")
    args.out = os.path.abspath(args.out)
    pdir = os.path.join(args.out, "profiles")
    os.makedirs(pdir, exist_ok=True)
    cfg = config(args)
    t0 = time.perf_counter()
    load0 = os.getloadavg()
    git0 = ds.git_rev()  # before this run rewrites its own (tracked) outputs in docs/
    tmp = tempfile.mkdtemp(prefix="gait-eval-")
    try:
        ctrls = controllers(gaitctl, args.latent, tmp)
        jobs, prof = plan(cfg, ctrls, pdir, tmp, args.seed)
        jobs += turning_plan(cfg, ctrls, pdir, tmp, args.seed)
        okc = [c for c in ctrls if c["status"] == "ok"]
        push_ctrl = [c for c in okc if c["n"] is None or c["n"] == args.ood_latent]
        npush = len(push_ctrl) * (len(cfg["push_forces"]) * len(cfg["push_durs"]) * len(cfg["push_phases"]) +
                                  len(cfg["push_extra"]))
        runner = Runner(gaitctl, args.jobs, len(jobs) + npush, args.quiet)
        runner.progress("")
        runner.run(jobs)
        # pushes: onset times from each controller's push-free run at PUSH_SPEED (same seed and profile)
        pushes = []
        ref_key = f"{PUSH_SPEED:+.2f}" if PUSH_SPEED in cfg["sweep"] else None
        for c in push_ctrl:
            if ref_key is None:
                hp = os.path.join(pdir, f"hold_{PUSH_SPEED:+.2f}.txt")
                write_profile(hp, hold_profile(PUSH_SPEED, cfg["hold_total"]), f"ramp to {PUSH_SPEED} m/s, hold")
            else:
                hp = prof[f"hold {ref_key}"]
            ref = next((j for j in jobs if j["kind"] == "hold" and j["ctrl"] == c["name"] and j.get("v") == PUSH_SPEED),
                       None)
            L = read_csv(ref["log"]) if ref else {}
            times = push_times(L, cfg["push_after_t"], cfg["push_phases"]) if L else {}
            if not times:  # no reference run (quick mode): nominal times
                times = {p: round(cfg["push_after_t"] + p * STEP_S, 3) for p in cfg["push_phases"]}
            grid = [(f, d, p, False) for p in times for f in cfg["push_forces"] for d in cfg["push_durs"]]
            grid += [(f, d, p, True) for f, d, p in cfg["push_extra"] if p in times]
            for f, d, p, extra in grid:
                ton = times[p]
                name = f"push {c['name']} {f:+g}N {d:g}s ph{p:g}"
                pushes.append(dict(kind="push", ctrl=c["name"], force=f, dur=d, phase=p, t_on=ton, name=name,
                                   extra=extra,
                                   args=[*c["args"], "--profile", hp, "--duration", f"{ton + d + cfg['push_tail']:g}",
                                         "--push", f"{ton:g},{f:g},0,{d:g}", "--seed", str(args.seed)],
                                   log=os.path.join(tmp, re.sub(r"[^A-Za-z0-9_.-]+", "_", name) + ".csv")))
        runner.total = len(jobs) + len(pushes)
        runner.run(pushes)
        if not args.quiet and sys.stderr.isatty():
            print(file=sys.stderr)
        bad = [j for j in jobs + pushes if j["rc"] not in (0, 1)]
        if bad:
            j = bad[0]
            print(f"evaluate: {j['name']} failed (gaitctl exit {j['rc']}): {' '.join(j['tail'])}\n"
                  f"  command: {' '.join(j['cmd'])}", file=sys.stderr)
            return 1
        R = analyse(cfg, ctrls, jobs, pushes, tool, model, tmp, gaitctl)
        R["turning"] = turning_analyse(jobs)
        files = figures(R, args.out)
        files += turning_figure(R["turning"], args.out)
        wall = time.perf_counter() - t0
        info = {"command": "python -m train evaluate " + " ".join(_argv(args)),
                "machine": machine(), "load_start": load0, "load_end": os.getloadavg(), "wall_s": wall,
                "runs": len(jobs) + len(pushes), "sim_s": runner.sim_s, "git": git0, "gaitctl": shown_path(gaitctl)}
        report(R, args, cfg, files, prof, info)
        with open(os.path.join(args.out, "eval_results.json"), "w") as f:
            json.dump(_public({"info": info, "config": cfg, **R}), f, indent=1, sort_keys=True, default=_jsonable)
        if args.keep_logs:
            os.makedirs(args.keep_logs, exist_ok=True)
            for fn in os.listdir(tmp):
                shutil.copy(os.path.join(tmp, fn), args.keep_logs)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"evaluate: {info['runs']} runs ({info['sim_s']:.0f} s simulated) in {wall:.0f} s -> "
          f"{os.path.join(args.out, 'RESULTS.md')}, {', '.join(files)}")
    return 0


def _argv(args):
    a = ["--out", os.path.relpath(args.out, TOP), "--seed", str(args.seed), "--jobs", str(args.jobs)]
    if args.latent != [2, 4, 8]:
        a += ["--latent", ",".join(map(str, args.latent))]
    if args.ood_latent != 2:
        a += ["--ood-latent", str(args.ood_latent)]
    if args.quick:
        a.append("--quick")
    return a


def _public(o):
    """Drops the arrays kept for plotting (keys starting with '_') and the PCA sample arrays."""
    if isinstance(o, dict):
        return {str(k): _public(v) for k, v in o.items() if not str(k).startswith("_") and k != "pca"}
    if isinstance(o, (list, tuple)):
        return [_public(v) for v in o]
    return o


def _jsonable(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(prog="python -m train.evaluate", description=__doc__.splitlines()[0])
    add_args(ap)
    sys.exit(main(ap.parse_args()))
