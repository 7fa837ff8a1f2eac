"""python -m train.eval_policy: velocity tracking of a policy checkpoint beside ALIP, in libgait's environment.

Both planners drive the same controller (the training environment, gait/env.h) through the same
velocity profile with abrupt changes spanning [-0.75, 1.4] m/s: the policy (its mean action, torch,
on the observation the C encoder makes) and ALIP (the action the environment reports for each
observation). Prints, per planner: time survived, RMS of (vbar - v^d) over the run (vbar the
controller's average velocity over the last step; the second after each command change left out),
and the same per profile segment.

    python -m train.eval_policy --ckpt train/runs/ppo_n2/model.pt [--lib build/libgait_env.so] [--seed 0]
    python -m train.eval_policy --ckpt CKPT --no-alip --profile docs/profiles/tracking.txt --seed 3,4,5
    python -m train.eval_policy --ckpt CKPT --train-dist 3600 --seed 4242

--train-dist STEPS scores the checkpoint on PPO's own objective instead of a profile: 4 environments
(train/env.py Envs) with PPO's command distribution, changes within episodes, initial-state noise and
resets, STEPS planner steps each, driven by the policy's mean action (no exploration noise), and then
ALIP on the same seed (unless --no-alip): the reference any policy there can be held to. Prints, per
planner, the falls, the mean reward per step and its terms, the velocity error while walking, and the falls by the
v_x^d in force when the episode ended. --alip-start and --height-range give the environment options of
the run being scored (a policy trained with them meets its own distribution).

How the deployed policies were picked among fits and PPO snapshots (docs/TRAINING.md): all of --seed 3,4,5 on
--profile docs/profiles/tracking.txt walked (seeds other than make evaluate's), then the most of
--seed 0,1,2 on the built-in profile, then the lowest tracking RMS. `python -m train.screen` applies
that rule to every snapshot of a run.
"""
import argparse
import sys

import numpy as np

# (start time s, v_x m/s): abrupt steps over the paper's range, v_y = 0
BUILTIN = [(0.0, 0.3), (3.0, 0.8), (6.0, 1.2), (9.0, 1.4), (12.0, 0.0), (15.0, -0.5), (18.0, -0.75), (21.0, 0.5)]
BUILTIN_END = 24.0


def load_profile(path):
    """A gaitctl --profile file (docs/profiles/*.txt): rows "time_s vx vy", '#' comments; the command
    is linear between rows, and two rows at one time make a step."""
    k = np.loadtxt(path, comments="#", ndmin=2)
    if k.shape[1] < 3 or len(k) < 2 or np.any(np.diff(k[:, 0]) < 0):
        raise ValueError(f"{path}: needs rows of time vx vy with non-decreasing times")
    return k[:, :3]


class Profile:
    """A velocity command over time. segments: (start time, v_x) per piece, for the per-segment RMS;
    settle: seconds after each segment start left out of the RMS; knots: a profile file's rows (the
    command linear between them), or None for steps between the segments."""

    def __init__(self, segments, t_end, settle=1.0, knots=None):
        self.segments, self.t_end, self.settle, self.knots = segments, t_end, settle, knots

    @classmethod
    def builtin(cls):
        return cls(BUILTIN, BUILTIN_END)

    @classmethod
    def constant(cls, vx, duration=10.0):
        return cls([(0.0, vx)], duration)

    @classmethod
    def from_file(cls, path):
        k = load_profile(path)
        # one segment per row pair; the file's last time ends the run; no settling time left out
        segs = [(float(k[i, 0]), float(k[i, 1])) for i in range(len(k) - 1) if k[i + 1, 0] > k[i, 0]]
        return cls(segs, float(k[-1, 0]), 0.0, k)

    def cmd_at(self, t):
        k = self.knots
        if k is not None:
            i = int(np.searchsorted(k[:, 0], t, side="right"))
            if i >= len(k):
                return k[-1, 1:3].copy()
            t0, t1 = k[i - 1, 0], k[i, 0]
            w = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
            return (1 - w) * k[i - 1, 1:3] + w * k[i, 1:3]
        v = self.segments[0][1]
        for t0, vx in self.segments:
            if t >= t0:
                v = vx
        return np.array([v, 0.0])


def run(env, act, seed, prof):
    """One run of planner act(obs, info) -> action through prof: (time reached, fell, rows of
    t, cmd_x, cmd_y, vbar_x, vbar_y)."""
    obs, info = env.reset(seed, command=prof.cmd_at(0.0))
    t, rows = 0.0, []
    while t < prof.t_end:
        a = act(obs, info)
        obs, info = env.step(a)
        t = float(info["t"])
        rows.append((t, *info["cmd"], *info["vbar"]))
        if info["done"]:
            break
        env.set_command(prof.cmd_at(t))
    r = np.array(rows)
    return t, bool(info["fell"]), r


def score(r, prof):
    """RMS of |vbar - v^d| over the run and per segment (nan where nothing was kept)."""
    tt, err = r[:, 0], np.hypot(r[:, 3] - r[:, 1], r[:, 4] - r[:, 2])
    keep = np.ones(len(tt), bool)
    for t0, _ in prof.segments[1:]:
        keep &= ~((tt >= t0) & (tt < t0 + prof.settle))
    rms = float(np.sqrt(np.mean(err[keep] ** 2))) if keep.any() else float("nan")
    segs = []
    for i, (t0, vx) in enumerate(prof.segments):
        t1 = prof.segments[i + 1][0] if i + 1 < len(prof.segments) else prof.t_end
        m = keep & (tt >= t0) & (tt < t1)
        segs.append((vx, float(np.sqrt(np.mean(err[m] ** 2))) if m.any() else float("nan")))
    return rms, segs


def summary(name, t, fell, r, prof):
    rms, segs = score(r, prof)
    seg_txt = " ".join(f"{vx:+.2f}:-" if np.isnan(e) else f"{vx:+.2f}:{e:.2f}" for vx, e in segs)
    print(f"{name:7s} survived {t:5.2f} s of {prof.t_end:.0f}{' (FELL)' if fell else ''}; RMS |vbar - v^d| "
          f"{rms:.3f} m/s; per segment (v^d:RMS) {seg_txt}")
    return rms


def policy_actor(torch, pol):
    """The policy's mean action on an observation, as the environment takes it."""
    def act(obs, info):
        with torch.no_grad():
            return pol(torch.as_tensor(obs, dtype=torch.float32)).numpy().astype(np.float64)
    return act


VX_BINS = (-0.75, -0.25, 0.25, 0.75, 1.1, 1.4)  # bins of the v_x^d in force at an episode's end


def train_dist(act, n, lib, steps, seed, name, cfg):
    """One planner, act(obs, envs) -> actions (policy_actor's, or ALIP's envs.expert), on PPO's command
    distribution (cfg: the environment's options beyond the defaults): falls, reward per step, velocity
    error while walking, and the falls by the v_x^d (and |v_y^d|) in force when the episode ended."""
    from train.env import Envs
    envs = Envs(n=4, latent=n, lib=lib, **cfg)
    obs = envs.reset(seed)
    reward, falls, ends, verr = 0.0, 0, 0, []
    end_vx, end_vy, end_fell = [], [], []
    terms = np.zeros(3)
    for _ in range(steps):
        obs, rew, done, _, info = envs.step(act(obs, envs))
        reward += float(rew.sum())
        terms += [info["r_v"].sum(), info["r_L"].sum(), info["r_a"].sum()]
        falls += int((done & (info["fell"] != 0)).sum())
        ends += int(done.sum())
        ok = info["fell"] == 0
        verr.append(np.hypot(*(info["vbar"] - info["cmd"]).T)[ok])
        for i in np.nonzero(done)[0]:
            end_vx.append(info["cmd"][i, 0]); end_vy.append(abs(info["cmd"][i, 1])); end_fell.append(info["fell"][i] != 0)
    envs.close()
    ve = np.concatenate(verr)
    print(f"{name:7s} falls {falls} of {ends} episode ends; reward per step {reward / (4 * steps):.4f}; "
          f"|vbar - v^d| mean {ve.mean():.4f}, RMS {np.sqrt(np.mean(ve ** 2)):.4f} m/s")
    tv, tl, ta = terms / (4 * steps)
    print(f"{'':7s} the reward's unweighted terms per step: velocity {tv:.4f}, angular momentum {tl:.4f}, "
          f"action change {ta:.4f}")
    vx, vy, fe = np.array(end_vx), np.array(end_vy), np.array(end_fell, bool)
    cells = []
    for lo, hi in zip(VX_BINS[:-1], VX_BINS[1:]):
        m = (vx >= lo) & (vx < hi) if hi < VX_BINS[-1] else (vx >= lo)
        cells.append(f"[{lo:+.2f},{hi:+.2f}) {fe[m].sum()}/{m.sum()}")
    m = vy >= 0.1
    cells.append(f"|v_y^d| >= 0.1: {fe[m].sum()}/{m.sum()}")
    print(f"{'':7s} falls / ends by v_x^d at the end: " + ", ".join(cells))


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m train.eval_policy", description=__doc__.splitlines()[0])
    p.add_argument("--ckpt", required=True, help="policy checkpoint (.pt) or exported policy header (.h)")
    p.add_argument("--lib", default=None)
    p.add_argument("--seed", default="0", help="environment seed, or a comma list run one after another (3,4,5)")
    p.add_argument("--no-alip", action="store_true")
    p.add_argument("--speed", type=float, default=None, help="a constant v_x^d instead of the profile")
    p.add_argument("--duration", type=float, default=None, help="s (with --speed; default 10)")
    p.add_argument("--train-dist", type=int, default=0, metavar="STEPS",
                   help="score on PPO's training distribution for STEPS steps per environment (4 environments)")
    p.add_argument("--alip-start", type=int, default=0, metavar="K",
                   help="with --train-dist: episodes start after ALIP has walked up to K planner steps "
                        "(ppo --alip-start; default 0)")
    p.add_argument("--height-range", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                   help="with --train-dist: commanded base heights drawn over [LO, HI] m (ppo --height-range)")
    p.add_argument("--profile", default=None, metavar="FILE",
                   help="a gaitctl profile file (e.g. docs/profiles/tracking.txt) instead of the built-in one; "
                        "the RMS then leaves out no settling time")
    a = p.parse_args(argv)
    try:
        seeds = [int(x) for x in a.seed.split(",")]
    except ValueError:
        p.error(f"--seed takes an integer or a comma list of integers, got {a.seed!r}")
    if sum([a.speed is not None, bool(a.profile), a.train_dist > 0]) > 1:
        p.error("--speed, --profile and --train-dist exclude each other")
    if a.train_dist < 0:
        p.error("--train-dist takes a positive number of steps")
    if not a.train_dist and (a.alip_start or a.height_range):
        p.error("--alip-start and --height-range are options of --train-dist")
    if a.alip_start < 0:
        p.error("--alip-start takes a number of planner steps >= 0")
    prof = Profile.builtin()
    if a.speed is not None:
        prof = Profile.constant(a.speed, a.duration or 10.0)
    if a.profile:
        try:
            prof = Profile.from_file(a.profile)
        except (OSError, ValueError) as e:
            p.error(str(e))
    import torch
    from train.env import Env
    from train.runfiles import RunError, load_policy, policy_latent
    try:
        n = policy_latent(torch, a.ckpt)
        pol, _ = load_policy(torch, a.ckpt, n, "eval: --ckpt")
    except RunError as e:
        print(e, file=sys.stderr)
        return 2
    pol.eval()
    if a.train_dist:
        cfg = {"init_alip_steps": a.alip_start}
        if a.height_range:
            cfg.update(height_min=a.height_range[0], height_max=a.height_range[1])
        for seed in seeds:
            print(f"eval: {a.ckpt} (N = {n}), training distribution, 4 x {a.train_dist} steps, seed {seed}")
            train_dist(policy_actor(torch, pol), n, a.lib, a.train_dist, seed, "policy", cfg)
            if not a.no_alip:
                train_dist(lambda obs, envs: envs.expert, n, a.lib, a.train_dist, seed, "ALIP", cfg)
        return 0
    env = Env(latent=n, lib=a.lib, cmd_change_prob=0.0, max_steps=100000)
    act = policy_actor(torch, pol)
    for seed in seeds:
        print(f"eval: {a.ckpt} (N = {n}), profile {prof.segments}, seed {seed}")
        summary("policy", *run(env, act, seed, prof), prof)
        if not a.no_alip:
            summary("ALIP", *run(env, lambda obs, info: info["expert"], seed, prof), prof)
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
