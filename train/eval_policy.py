"""python -m train.eval_policy: velocity tracking of a policy checkpoint beside ALIP, in libgait's environment.

Both planners drive the same controller (the training environment, gait/env.h) through the same
velocity profile with abrupt changes spanning [-0.75, 1.4] m/s: the policy (its mean action, torch,
on the observation the C encoder makes) and ALIP (the action the environment reports for each
observation). Prints, per planner: time survived, RMS of (vbar - v^d) over the run (vbar the
controller's average velocity over the last step; the second after each command change left out),
and the same per profile segment.

    python -m train.eval_policy --ckpt train/runs/ppo_n2/model.pt [--lib build/libgait.so] [--seed 0]
    python -m train.eval_policy --ckpt CKPT --no-alip --profile docs/profiles/tracking.txt --seed 3,4,5
    python -m train.eval_policy --ckpt CKPT --train-dist 3600 --seed 4242

--train-dist STEPS scores the checkpoint on PPO's own objective instead of a profile: 4 environments
(train/env.py Envs) with PPO's command distribution, changes within episodes, initial-state noise and
resets, STEPS planner steps each, driven by the policy's mean action (no exploration noise). Prints
the falls, the mean reward per step and the velocity error while walking.

How the deployed policies were picked among fits and PPO snapshots (docs/PPO.md): all of --seed 3,4,5 on
--profile docs/profiles/tracking.txt walked (seeds other than make evaluate's), then the most of
--seed 0,1,2 on the built-in profile, then the lowest tracking RMS.
"""
import argparse
import sys

import numpy as np

# (start time s, v_x m/s): abrupt steps over the paper's range, v_y = 0
PROFILE = [(0.0, 0.3), (3.0, 0.8), (6.0, 1.2), (9.0, 1.4), (12.0, 0.0), (15.0, -0.5), (18.0, -0.75), (21.0, 0.5)]
T_END = 24.0
SETTLE = 1.0


KNOTS = None  # --profile: (time, vx, vy) rows of a gaitctl profile file, linear between rows


def load_profile(path):
    """A gaitctl --profile file (docs/profiles/*.txt): rows "time_s vx vy", '#' comments; the command
    is linear between rows, and two rows at one time make a step."""
    k = np.loadtxt(path, comments="#", ndmin=2)
    if k.shape[1] < 3 or len(k) < 2 or np.any(np.diff(k[:, 0]) < 0):
        raise ValueError(f"{path}: needs rows of time vx vy with non-decreasing times")
    return k[:, :3]


def cmd_at(t):
    if KNOTS is not None:
        i = int(np.searchsorted(KNOTS[:, 0], t, side="right"))
        if i >= len(KNOTS):
            return KNOTS[-1, 1:3].copy()
        t0, t1 = KNOTS[i - 1, 0], KNOTS[i, 0]
        w = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
        return (1 - w) * KNOTS[i - 1, 1:3] + w * KNOTS[i, 1:3]
    v = PROFILE[0][1]
    for t0, vx in PROFILE:
        if t >= t0:
            v = vx
    return np.array([v, 0.0])


def run(env, act, seed):
    obs, info = env.reset(seed, command=cmd_at(0.0))
    t, rows = 0.0, []
    while t < T_END:
        a = act(obs, info)
        obs, info = env.step(a)
        t = float(info["t"])
        rows.append((t, *info["cmd"], *info["vbar"]))
        if info["done"]:
            break
        env.set_command(cmd_at(t))
    r = np.array(rows)
    return t, bool(info["fell"]), r


def summary(name, t, fell, r):
    tt, err = r[:, 0], np.hypot(r[:, 3] - r[:, 1], r[:, 4] - r[:, 2])
    keep = np.ones(len(tt), bool)
    for t0, _ in PROFILE[1:]:
        keep &= ~((tt >= t0) & (tt < t0 + SETTLE))
    rms = float(np.sqrt(np.mean(err[keep] ** 2))) if keep.any() else float("nan")
    segs = []
    for i, (t0, vx) in enumerate(PROFILE):
        t1 = PROFILE[i + 1][0] if i + 1 < len(PROFILE) else T_END
        m = keep & (tt >= t0) & (tt < t1)
        segs.append(f"{vx:+.2f}:{np.sqrt(np.mean(err[m] ** 2)):.2f}" if m.any() else f"{vx:+.2f}:-")
    print(f"{name:7s} survived {t:5.2f} s of {T_END:.0f}{' (FELL)' if fell else ''}; RMS |vbar - v^d| "
          f"{rms:.3f} m/s; per segment (v^d:RMS) {' '.join(segs)}")
    return rms


def train_dist(pol, torch, n, lib, steps, seed, name):
    from train.env import Envs
    envs = Envs(n=4, latent=n, lib=lib)
    obs = envs.reset(seed)
    reward, falls, ends, verr = 0.0, 0, 0, []
    for _ in range(steps):
        with torch.no_grad():
            a = pol(torch.as_tensor(obs, dtype=torch.float32)).numpy().astype(np.float64)
        obs, rew, done, _, info = envs.step(a)
        reward += float(rew.sum())
        falls += int((done & (info["fell"] != 0)).sum())
        ends += int(done.sum())
        ok = info["fell"] == 0
        verr.append(np.hypot(*(info["vbar"] - info["cmd"]).T)[ok])
    envs.close()
    ve = np.concatenate(verr)
    print(f"eval: {name} (N = {n}), training distribution, 4 x {steps} steps, seed {seed}")
    print(f"policy  falls {falls} of {ends} episode ends; reward per step {reward / (4 * steps):.4f}; "
          f"|vbar - v^d| mean {ve.mean():.4f}, RMS {np.sqrt(np.mean(ve ** 2)):.4f} m/s")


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
    p.add_argument("--profile", default=None, metavar="FILE",
                   help="a gaitctl profile file (e.g. docs/profiles/tracking.txt) instead of the built-in one; "
                        "the RMS then leaves out no settling time")
    a = p.parse_args(argv)
    try:
        seeds = [int(x) for x in a.seed.split(",")]
    except ValueError:
        p.error(f"--seed takes an integer or a comma list of integers, got {a.seed!r}")
    global PROFILE, T_END, KNOTS, SETTLE
    if sum([a.speed is not None, bool(a.profile), a.train_dist > 0]) > 1:
        p.error("--speed, --profile and --train-dist exclude each other")
    if a.train_dist < 0:
        p.error("--train-dist takes a positive number of steps")
    if a.speed is not None:
        PROFILE, T_END = [(0.0, a.speed)], a.duration or 10.0
    if a.profile:
        try:
            KNOTS = load_profile(a.profile)
        except (OSError, ValueError) as e:
            p.error(str(e))
        # one segment per row pair for the per-segment RMS; the file's last time ends the run
        PROFILE = [(float(KNOTS[i, 0]), float(KNOTS[i, 1])) for i in range(len(KNOTS) - 1)
                   if KNOTS[i + 1, 0] > KNOTS[i, 0]]
        T_END, SETTLE = float(KNOTS[-1, 0]), 0.0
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
        for seed in seeds:
            train_dist(pol, torch, n, a.lib, a.train_dist, seed, a.ckpt)
        return 0
    env = Env(latent=n, lib=a.lib, cmd_change_prob=0.0, max_steps=100000)

    def policy(obs, info):
        with torch.no_grad():
            return pol(torch.as_tensor(obs, dtype=torch.float32)).numpy().astype(np.float64)

    for seed in seeds:
        print(f"eval: {a.ckpt} (N = {n}), profile {PROFILE}, seed {seed}")
        summary("policy", *run(env, policy, seed))
        if not a.no_alip:
            summary("ALIP", *run(env, lambda obs, info: info["expert"], seed))
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
