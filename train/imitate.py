"""python -m train imitate --latent N: a latent-state policy that imitates the ALIP planner (DAgger).

Not in the paper: a warm start for `python -m train ppo --init`, because this 2-core machine gives a
few hundred environment steps per second, far too few for PPO from a random policy in hours.

The policy has the paper's inputs only, s = (z, e_vbar, v^d, u_prev) from libgait's environment
(train/env.py), and learns ALIP's actions in the policy's frame (gait/latent.h: landing point
relative to the stance foot, lateral towards the swing side; velocity offsets). DAgger (Ross et al.
2011): round 0 drives the robot with ALIP's actions; in round r the executed action is ALIP's with
probability beta^r (per step) and the policy's otherwise, all with Gaussian noise (--noise, DART,
Laskey et al. 2017), every visited state is labelled and added to the aggregate, and the policy is
refitted on it. So the policy learns to act on the states its own mistakes lead to.

Hindsight landing labels: ALIP re-plans the landing point every planner step from the pendulum
state, and its early guesses drift by ~0.2 m through a step as the controller's velocity task moves
the robot; only the target in force when the controller freezes it (at --label-phase of the step)
is where the foot lands. That drift depends on the phase, which the policy's inputs only hint at,
so the landing label of every sample of a step is ALIP's landing point at the step's freeze (on
that step's own states, whoever acted). The velocity offsets are labelled 0 by default (--offsets
zero): ALIP's own offsets are an integral correction whose state is the previous action, and a policy
that copies it with small errors integrates them into a sideways drift that the slow correction
cannot hold (measured: the lateral offset ran to 0.3 m/s and the robot fell sideways). Loss: mean squared error in units
of the action bounds.

ALIP's integral correction: its velocity offsets are the state of an integral on the velocity error,
and it reads that state back from the executed a_{k-1}. With zero offsets executed, that state is
reset every step, and ALIP's landing points alone walk 0.88 m/s at a 1.0 m/s hold and -0.90 at -0.75
(with its integral: 1.00 and -0.75), an error a policy that imitates them copies. --expert-integral
gives the labeller an integral of its own over the episode; a state the policy cannot see, so labels
after a command change hold the old command's correction for seconds. --expert-ff gives it the
correction as a function of the command instead, measured first (expert_ff) where that integral
settles at each of 17 held commands, so every label is a function of what the policy sees.

Output in --out (default train/runs/imitate_nN, git-ignored): model.pt (policy checkpoint, the
format `python -m train export` and `ppo --init` read; the latest round) and model_rK.pt (round K), log.csv (one row per round), data.npz (the
aggregate, so --rounds can be extended with --resume).
"""
import csv
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
LOG_FIELDS = ["round", "samples", "dropped", "wall_s", "beta", "policy_frac", "falls", "falls_per_1k", "mean_ep_len",
              "vel_err", "fit_rmse", "fit_rmse_heldout", "takeovers"]


def add_args(p):
    p.add_argument("--latent", type=int, default=2, choices=(2, 4, 8), help="latent size N (encoder_nN)")
    p.add_argument("--layout", choices=("paper", "mirror"), default="paper",
                   help="the policy's input layout (train/env.py LAYOUTS): the paper's, or mirror, whose encoder "
                        "reads the state mirrored in right stance; the aggregate records it, and a --refit of it "
                        "must give the same")
    p.add_argument("--envs", type=int, default=2, help="parallel environments (<= 8), stepped on one C thread per CPU")
    p.add_argument("--steps", type=int, default=2000, help="batch steps per round (samples = steps * envs)")
    p.add_argument("--rounds", type=int, default=12, help="DAgger rounds after the ALIP round 0")
    p.add_argument("--beta", type=float, default=0.5, help="ALIP executes with probability beta^round")
    p.add_argument("--noise", type=float, default=0.02,
                   help="std of Gaussian noise on every executed action, in action-bound units")
    p.add_argument("--label-phase", type=float, default=0.32,
                   help="s after touchdown at which the controller freezes the landing target "
                        "(retarget_until x step_duration: 0.8 x 0.4 s); the landing label is ALIP's then")
    p.add_argument("--drop-before-fall", type=int, default=25, metavar="K",
                   help="leave out the last K samples before each fall (states past recovery, whose "
                        "labels no policy can follow)")
    p.add_argument("--offsets", choices=("zero", "alip"), default="zero",
                   help="velocity-offset labels: zero (the base tracks v^d itself; default) or ALIP's "
                        "integral correction, whose state is the previous action: a policy that copies it "
                        "with small errors integrates them into a drift")
    p.add_argument("--aprev-noise", type=float, default=0.0, metavar="S",
                   help="while fitting, add N(0, S) (action-bound units) to the landing components of a_prev "
                        "in the observation, so that the policy cannot just copy its previous output")
    p.add_argument("--z-noise", type=float, default=0.0, metavar="S",
                   help="while fitting, add N(0, S) (in units of z's std on ALIP's states) to z in the "
                        "observation: the policy cannot lean on fine detail of z, which takes values off "
                        "ALIP's states that an unregularised fit extrapolates into falls")
    p.add_argument("--takeover", type=float, default=0.0, metavar="D",
                   help="expert takeover (HG-DAgger): when the policy's landing point is more than D "
                        "(action-bound units) from ALIP's, ALIP acts for --takeover-steps steps (0: off)")
    p.add_argument("--takeover-steps", type=int, default=25)
    p.add_argument("--rand", default=None, metavar="JSON",
                   help="per-episode pushes and worlds in every round, at full scale (no ramp): a JSON object "
                        "of train/env.py set_rand's fields and \"world\", as ppo --rand; ALIP labels the pushed "
                        "states, which an imitation of unpushed walking never visits")
    p.add_argument("--cmd-change-prob", type=float, default=None, metavar="P",
                   help="the probability per planner step that the rollouts' command is drawn again (default the "
                        "environment's, 1/150: a command holds 3 s on average, and a gait rarely settles at speed)")
    p.add_argument("--expert-integral", type=float, default=0.0, metavar="MAX",
                   help="ALIP, the labeller, keeps its own velocity integral over the episode, bounded by MAX "
                        "m/s (gait_env_config expert_integral; ALIP's own bound is 0.4). 0 (the default): the "
                        "integral's state is the executed offsets, which --offsets zero resets every step, "
                        "and that ALIP walks 0.88 m/s at a 1.0 m/s hold (its own integral: 1.00), an error "
                        "the policy copies")
    p.add_argument("--expert-ff", action="store_true",
                   help="ALIP's integral correction as a function of the command instead of a state (gait_env_config "
                        "expert_vx_ff), measured first (expert_ff): where --expert-integral 0.4's state settles at "
                        "each of 17 held commands; so the labels depend only on what the policy sees")
    p.add_argument("--cmd-hold-prob", type=float, default=0.0, metavar="P",
                   help="the probability that an episode keeps its first command throughout (gait_env_config "
                        "cmd_hold_prob): steady gaits at speed beside the command changes (default 0)")
    p.add_argument("--epochs", type=int, default=30, help="epochs over the aggregate per round")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--weight-decay", type=float, default=0.0, help="AdamW's decoupled weight decay (0: Adam)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="run folder (default train/runs/imitate_nN)")
    p.add_argument("--resume", action="store_true", help="continue from --out (more rounds)")
    p.add_argument("--refit", default=None, metavar="DATA",
                   help="no rollouts: fit a fresh policy on the aggregate DATA (a run's data.npz) for "
                        "--epochs, its input normalisation from DATA, and write --out/model.pt")
    p.add_argument("--lib", default=None, help="libgait_env.so (default $GAIT_BUILD/libgait_env.so or build/libgait_env.so)")
    p.add_argument("--weights", default=None, metavar="DIR",
                   help="the weight headers --lib was built from (default weights/): its encoder_nN.h is recorded")
    p.add_argument("--min-trained-samples", type=int, default=20000,
                   help="samples after which the checkpoint counts as trained (smoke runs do not)")
    p.add_argument("--quiet", action="store_true")


def expert_ff(lib=None, latent=2, bound=0.4, hold_s=8.0, accel=0.35, **cfg):
    """ALIP's integral correction at each knot of gait_env_config expert_vx_ff (the GAIT_ENV_FF_KNOTS
    commands from vx_min to vx_max): with its own integral (expert_integral = bound) and its landing
    points executed with zero offsets, as imitate executes them, it ramps to the knot at accel m/s^2
    from standing and holds it hold_s s; the value is the integral's mean over the last 3 s. A knot
    where it falls, or where the integral runs to its bound, is filled in as the comment below says.
    Returns (knots, values, walked, mean v_x)."""
    from train import env as genv
    c = genv.config(lib, **cfg)
    knots = np.linspace(c.vx_min, c.vx_max, genv.FF_KNOTS)
    vals, walked, vbar = np.zeros(len(knots)), np.zeros(len(knots), dtype=bool), np.zeros(len(knots))
    for i, v in enumerate(knots):
        ramp = abs(v) / accel
        steps = int(round((ramp + hold_s) / 0.02))
        e = genv.Env(latent=latent, lib=lib, cmd_change_prob=0.0, max_steps=steps + 10, expert_integral=bound, **cfg)
        try:
            obs, info = e.reset(0, command=[0.0, 0.0])
            I, V = [], []
            for k in range(steps):
                e.set_command([np.sign(v) * min(abs(v), accel * 0.02 * k), 0.0])
                a = info["expert"].copy()
                a[2:] = 0.0
                obs, info = e.step(a)
                if info["done"]:
                    break
                if k >= steps - 150:
                    I.append(float(info["expert"][2]))
                    V.append(float(info["vbar"][0]))
            else:  # a knot whose integral ran to its bound is one ALIP could not reach: left out like a fall
                vals[i], vbar[i] = np.mean(I), np.mean(V)
                walked[i] = abs(vals[i]) < 0.98 * bound
        finally:
            e.close()
    if not walked.any():
        raise RuntimeError("expert_ff: ALIP fell at every knot")
    ok = np.nonzero(walked)[0]
    for i in np.nonzero(~walked)[0]:
        if ok[0] < i < ok[-1]:  # missed between two it walked: their mean
            vals[i] = 0.5 * (vals[ok[ok < i][-1]] + vals[ok[ok > i][0]])
        else:  # past the fastest it walked that way: that knot's velocity target v + c, no faster
            j = ok[-1] if i > ok[-1] else ok[0]
            vals[i] = vals[j] - (knots[i] - knots[j])
    return knots, vals, walked, vbar


def fit(torch, pol, opt, X, Y, scale, epochs, rng, minibatch=256, aprev_noise=0.0, z_noise=0.0):
    """Minibatch Adam on the aggregate; returns RMSE (action-bound units) on a 10 % held-out split
    and on the training part. aprev_noise: std of the noise on a_prev's landing components (the
    observation's columns -4, -3), in action-bound units. z_noise: std of the noise on z (the first
    pol.latent columns), in units of the policy's fixed input normalisation."""
    n = len(X)
    idx = rng.permutation(n)
    ho, tr = idx[: n // 10], idx[n // 10:]
    Xt, Yt = torch.from_numpy(X), torch.from_numpy(Y)
    for _ in range(epochs):
        perm = torch.from_numpy(rng.permutation(tr))
        for i in range(0, len(perm), minibatch):
            j = perm[i:i + minibatch]
            xb = Xt[j]
            if aprev_noise > 0 or z_noise > 0:
                xb = xb.clone()
                xb[:, -4:-2] += aprev_noise * scale[:2] * torch.randn(len(j), 2)
                xb[:, :pol.latent] += z_noise * pol.in_std[:pol.latent] * torch.randn(len(j), pol.latent)
            loss = (((pol(xb) - Yt[j]) / scale) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        e_tr = float((((pol(Xt[tr]) - Yt[tr]) / scale) ** 2).mean().sqrt())
        e_ho = float((((pol(Xt[ho]) - Yt[ho]) / scale) ** 2).mean().sqrt())
    return e_tr, e_ho


def set_normalisation(torch, pol, X):
    """The policy's fixed input normalisation from the observations X (exported with its weights);
    a column that hardly varies keeps unit scale."""
    pol.in_mean.copy_(torch.from_numpy(X.mean(0)))
    pol.in_std.copy_(torch.from_numpy(np.where(X.std(0) > 1e-3, X.std(0), 1.0).astype(np.float32)))


def hindsight_labels(E, stance, step_t, phase):
    """Per environment sequence (T, 4) of ALIP actions E with the stance and the step time of each
    sample (stance -1: an episode's first state): the landing label (columns 0, 1) of every sample
    is E's at the last sample of its step with step_t < phase (the step's last sample if none)."""
    Y = E.copy()
    T = len(E)
    s = 0
    while s < T:
        e = s + 1
        while e < T and stance[e] == stance[s] and stance[s] >= 0 and step_t[e] > step_t[e - 1]:
            e += 1
        before = [t for t in range(s, e) if step_t[t] < phase]
        f = before[-1] if before else e - 1
        Y[s:e, :2] = E[f, :2]
        s = e
    return Y


def fit_meta(args, what, data, git, enc_sha, n, wall, e_ho, **progress):
    """A policy checkpoint's metadata, the same fields for a DAgger round and a refit; progress is
    rounds_done or epochs_done."""
    return {"what": what, "command": "python -m train imitate " + " ".join(sys.argv[2:]), "git": git,
            "data": data, "encoder_sha256": enc_sha, "samples_train": int(n), **progress,
            "wall_s": round(wall, 1), "device": "cpu", "lr": args.lr,
            "final_loss": f"held-out action RMSE {e_ho:.4g} (bound units)",
            "trained": bool(n >= args.min_trained_samples), "stage": "imitation"}


def refit(args, torch, nets, pol, opt, scale, rng, model_path, enc_sha, enc_trained, git_rev):
    """--refit: one fit from scratch on a finished DAgger aggregate. A policy refined round by round
    carries every round's fit; a fresh one sees only the final aggregate, normalised over all of it."""
    if args.resume:
        print("imitate: --refit and --resume exclude each other", file=sys.stderr)
        return 2
    if not Path(args.refit).exists():
        print(f"imitate: --refit: {args.refit} not found", file=sys.stderr)
        return 2
    d = np.load(args.refit)
    X, Y = d["X"].astype(np.float32), d["Y"].astype(np.float32)
    layout = str(d["layout"]) if "layout" in d else "paper"  # an aggregate that records none is the paper's
    if layout != pol.layout:
        print(f"imitate: --refit: {args.refit} was collected in the {layout} layout, not --layout {pol.layout}",
              file=sys.stderr)
        return 2
    if X.shape[1] != pol.in_mean.numel() or Y.shape[1] != 4:
        print(f"imitate: --refit: {args.refit} has observations of {X.shape[1]} columns, not N + 8 = "
              f"{pol.in_mean.numel()}", file=sys.stderr)
        return 2
    t0 = time.time()
    set_normalisation(torch, pol, X)
    e_tr, e_ho = fit(torch, pol, opt, X, Y, scale, args.epochs, rng, aprev_noise=args.aprev_noise,
                     z_noise=args.z_noise)
    wall = time.time() - t0
    src = ""  # what collecting the aggregate took, from the DAgger run's log beside it
    src_log = Path(args.refit).with_name("log.csv")
    if src_log.exists():
        with open(src_log, newline="") as f:
            rows = list(csv.DictReader(f))
        if rows and rows[-1].get("wall_s"):
            src = f", collected by DAgger rounds 0-{rows[-1]['round']} in {float(rows[-1]['wall_s']):.0f} s"
    meta = fit_meta(args, f"train/imitate.py fresh fit on a DAgger aggregate of ALIP labels, N={pol.latent}",
                    f"{args.refit}: {len(X)} samples{src} (environment libgait gait_env, encoder sha256 {enc_sha}, "
                    f"encoder {'trained' if enc_trained else 'UNTRAINED'}); {args.epochs} epochs"
                    f"{f', a_prev noise {args.aprev_noise:g}' if args.aprev_noise else ''}"
                    f"{f', z noise {args.z_noise:g}' if args.z_noise else ''}"
                    f"{f', weight decay {args.weight_decay:g}' if args.weight_decay else ''} in the fit",
                    git_rev(), enc_sha, len(X), wall, e_ho, epochs_done=args.epochs)
    nets.save_policy_checkpoint(model_path, pol, meta)
    if not args.quiet:
        print(f"imitate refit  samples {len(X):7d}  wall {wall:6.0f} s  rmse {e_tr:.3f} / held-out {e_ho:.3f}  "
              f"-> {model_path}", flush=True)
    return 0


def main(args):
    import torch
    from train import env as genv
    from train import nets
    from train.ppo import encoder_meta, git_rev
    from train.runfiles import RunError, load_checkpoint, open_log

    N = args.latent
    out = Path(args.out or REPO / "train" / "runs" / f"imitate_n{N}")
    out.mkdir(parents=True, exist_ok=True)
    if not 1 <= args.envs <= 8:
        print("imitate: --envs must be 1..8", file=sys.stderr)
        return 2
    if not 0 <= args.beta < 1:
        print("imitate: --beta must be in [0, 1)", file=sys.stderr)
        return 2
    if not 0 <= args.expert_integral <= 10:
        print("imitate: --expert-integral must be in [0, 10] m/s", file=sys.stderr)
        return 2
    if not 0 <= args.cmd_hold_prob <= 1:
        print("imitate: --cmd-hold-prob must be in [0, 1]", file=sys.stderr)
        return 2
    if args.expert_ff and args.expert_integral:
        print("imitate: --expert-ff and --expert-integral exclude each other", file=sys.stderr)
        return 2
    if args.cmd_change_prob is not None and not 0 <= args.cmd_change_prob <= 1:
        print("imitate: --cmd-change-prob must be in [0, 1]", file=sys.stderr)
        return 2
    rand, world = {}, {}
    if args.rand:
        try:
            rand, world = genv.parse_rand(args.rand)
            if "ramp_samples" in rand or "scale" in rand:
                raise ValueError("imitation draws at full scale: no ramp_samples or scale")
        except ValueError as e:
            print(f"imitate: --rand: {e}", file=sys.stderr)
            return 2
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    rng = np.random.default_rng(args.seed)
    pol = nets.Policy(N, layout=args.layout)
    opt = (torch.optim.AdamW(pol.net.parameters(), lr=args.lr, weight_decay=args.weight_decay) if args.weight_decay > 0
           else torch.optim.Adam(pol.net.parameters(), lr=args.lr))
    scale = pol.scale.clone()
    enc_sha, enc_trained = encoder_meta(N, args.weights)
    log_path, data_path, model_path = out / "log.csv", out / "data.npz", out / "model.pt"
    if args.refit:
        return refit(args, torch, nets, pol, opt, scale, rng, model_path, enc_sha, enc_trained, git_rev)
    r0, X, Y, wall_done = 0, None, None, 0.0
    if args.resume:
        try:
            ck = load_checkpoint(torch, model_path, N, "imitate: --resume", kind="policy")
            if not data_path.exists():
                raise RunError(f"imitate: --resume: {data_path} not found")
        except RunError as e:
            print(e, file=sys.stderr)
            return 2
        pol.load_state_dict(ck["state_dict"])
        if ck.get("layout", "paper") != args.layout:
            print(f"imitate: --resume: the run's policy is of the {ck.get('layout', 'paper')} layout, not "
                  f"--layout {args.layout}", file=sys.stderr)
            return 2
        d = np.load(data_path)
        X, Y = d["X"], d["Y"]
        r0, wall_done = int(ck["meta"]["rounds_done"]), float(ck["meta"]["wall_s"])
        rng = np.random.default_rng(args.seed + 7919 * r0)
    elif log_path.exists():
        log_path.unlink()
    logf, logw = open_log(log_path, LOG_FIELDS)
    ff = {}
    if args.expert_ff:
        knots, vals, walked, vbar = expert_ff(args.lib, N)
        ff = {"expert_vx_ff": vals.tolist()}
        if not args.quiet:
            print("imitate: ALIP's settled integral (command -> correction, its mean v_x): " + ", ".join(
                f"{k:+.2f} -> {c:+.3f} ({f'{v:+.3f}' if w else 'not reached'})" for k, c, v, w in zip(knots, vals, vbar, walked)),
                flush=True)
    envs = genv.Envs(n=args.envs, latent=N, lib=args.lib, rand=rand, world=world, **ff,
                     expert_integral=args.expert_integral, cmd_hold_prob=args.cmd_hold_prob,  # 0: the defaults
                     **({"cmd_change_prob": args.cmd_change_prob} if args.cmd_change_prob is not None else {}),
                     **({"layout": args.layout} if args.layout != "paper" else {}))
    t0 = time.time()
    status = 0
    try:
        for r in range(r0, r0 + args.rounds + (1 if r0 == 0 else 0)):
            beta = args.beta ** r
            obs = envs.reset(args.seed * 1000003 + r)
            Xr, Er = np.zeros((args.steps, args.envs, obs.shape[1])), np.zeros((args.steps, args.envs, 4))
            ST, TT = np.zeros((args.steps, args.envs), dtype=np.int64), np.zeros((args.steps, args.envs))
            stance, step_t = np.full(args.envs, -1), np.zeros(args.envs)
            n_pol, falls, ep_lens, verr, ep_len = 0, 0, [], [], np.zeros(args.envs, dtype=np.int64)
            keep, ep_start = np.ones((args.steps, args.envs), dtype=bool), np.zeros(args.envs, dtype=np.int64)
            hold, takeovers = np.zeros(args.envs, dtype=np.int64), 0
            for t in range(args.steps):
                exp = envs.expert.copy()
                Xr[t], Er[t], ST[t], TT[t] = obs, exp, stance, step_t
                a = exp.copy()
                if beta < 1:
                    with torch.no_grad():
                        ap = pol(torch.as_tensor(obs, dtype=torch.float32)).numpy().astype(np.float64)
                    use_pol = rng.random(args.envs) >= beta
                    if args.takeover > 0:
                        far = np.abs((ap[:, :2] - exp[:, :2]) / scale.numpy()[:2]).max(1) > args.takeover
                        hold[far] = args.takeover_steps
                        use_pol &= hold <= 0
                        hold -= 1
                        takeovers += int(far.sum())
                    a[use_pol] = ap[use_pol]
                    n_pol += int(use_pol.sum())
                if args.offsets == "zero":
                    a[:, 2:] = 0.0
                a += args.noise * scale.numpy() * rng.standard_normal(a.shape)
                obs, _, done, _, info = envs.step(a)
                stance, step_t = info["stance"].copy(), info["step_t"].copy()
                stance[done] = -1  # obs is a new episode's first state
                ep_len += 1
                ok = info["fell"] == 0
                verr.append(np.hypot(*(info["vbar"] - info["cmd"]).T)[ok])
                for i in np.nonzero(done)[0]:
                    if info["fell"][i] != 0:
                        falls += 1
                        keep[max(ep_start[i], t + 1 - args.drop_before_fall):t + 1, i] = False
                    ep_lens.append(ep_len[i])
                    ep_len[i], ep_start[i] = 0, t + 1
            Yr = np.stack([hindsight_labels(Er[:, i], ST[:, i], TT[:, i], args.label_phase)
                           for i in range(args.envs)], 1)
            if args.offsets == "zero":
                Yr[..., 2:] = 0.0
            Xr, Yr = Xr[keep].astype(np.float32), Yr[keep].astype(np.float32)
            X = Xr if X is None else np.concatenate([X, Xr])
            Y = Yr if Y is None else np.concatenate([Y, Yr])
            if r == 0:  # the input normalisation is fixed from ALIP's own states (exported with the policy)
                set_normalisation(torch, pol, X)
            e_tr, e_ho = fit(torch, pol, opt, X, Y, scale, args.epochs if r else 3 * args.epochs, rng,
                             aprev_noise=args.aprev_noise, z_noise=args.z_noise)
            wall = wall_done + time.time() - t0
            ve = np.concatenate(verr)
            row = {"round": r, "samples": len(X), "dropped": int((~keep).sum()), "wall_s": round(wall, 1), "beta": round(beta, 4),
                   "policy_frac": round(n_pol / (args.steps * args.envs), 3), "falls": falls,
                   "falls_per_1k": round(1000 * falls / (args.steps * args.envs), 3),
                   "mean_ep_len": round(float(np.mean(ep_lens)), 1) if ep_lens else "",
                   "vel_err": round(float(ve.mean()), 4) if ve.size else "",
                   "fit_rmse": round(e_tr, 4), "fit_rmse_heldout": round(e_ho, 4), "takeovers": takeovers}
            logw.writerow(row)
            logf.flush()
            meta = fit_meta(args, f"train/imitate.py DAgger imitation of the ALIP planner, N={N}",
                            f"environment libgait gait_env (encoder sha256 {enc_sha}, encoder "
                            f"{'trained' if enc_trained else 'UNTRAINED'}); labels: ALIP planner actions "
                            f"(hindsight landing at {args.label_phase:g} s, offsets {args.offsets}"
                            f"{f', its own velocity integral to {args.expert_integral:g} m/s' if args.expert_integral else ''}"
                            f"{', its integral correction by the command ' + json.dumps([round(x, 4) for x in ff['expert_vx_ff']]) if ff else ''}), noise {args.noise:g}"
                            f"{f', a_prev noise {args.aprev_noise:g} in the fit' if args.aprev_noise else ''}"
                            f"{f', z noise {args.z_noise:g} in the fit' if args.z_noise else ''}"
                            f"{f', ALIP takeover beyond {args.takeover:g} for {args.takeover_steps} steps' if args.takeover else ''}"
                            f"{f', per-episode randomisation {json.dumps(rand, sort_keys=True)}' if rand else ''}"
                            f"{f', world {json.dumps(world, sort_keys=True)}' if world else ''}"
                            f"{f', command redrawn with probability {args.cmd_change_prob:g} per step' if args.cmd_change_prob is not None else ''}"
                            f"{f', an episode keeping its command with probability {args.cmd_hold_prob:g}' if args.cmd_hold_prob else ''}; "
                            f"{len(X)} samples over {r + 1} rounds",
                            git_rev(), enc_sha, len(X), wall, e_ho, rounds_done=r + 1)
            nets.save_policy_checkpoint(model_path, pol, meta)
            nets.save_policy_checkpoint(out / f"model_r{r}.pt", pol, meta)  # DAgger's best round is not always the last
            np.savez(str(data_path) + ".tmp.npz", X=X, Y=Y,
                     **({"layout": args.layout} if args.layout != "paper" else {}))
            os.replace(str(data_path) + ".tmp.npz", data_path)
            if not args.quiet:
                print(f"imitate round {r:3d}  beta {beta:.3f}  samples {len(X):7d}  wall {wall:6.0f} s  "
                      f"policy steps {row['policy_frac']:.2f}  falls {falls:3d}  ep len {row['mean_ep_len']!s:>6}  "
                      f"verr {row['vel_err']!s:>6}  rmse {e_tr:.3f} / held-out {e_ho:.3f}"
                      f"{f'  takeovers {takeovers}' if args.takeover else ''}", flush=True)
    except KeyboardInterrupt:
        status = 130
    finally:
        logf.close()
        envs.close()
    return status
