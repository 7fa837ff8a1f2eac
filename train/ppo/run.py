"""python -m train ppo --latent N: the latent-state gait policy, trained with PPO in libgait's environment.

The environment is libgait's own (libgait/include/gait/env.h through train/env.py): the controller of
`gaitctl sim` with the policy's action at each planner step, the observation s = (z, e_vbar, v^d, a_prev)
with z from the compiled encoder header, the paper's reward and termination. PPO (Schulman et al. 2017)
as Siekmann et al. 2020 use it, in three parts:
  train/ppo/sampler.py  rollouts over the C batch environment -> arrays (a function of the environments'
                        state, the policy's weights and a seed)
  train/ppo/learner.py  GAE(lambda), the observation normaliser, the clipped-surrogate update
  train/ppo/run.py      this command: options, resume, logs, snapshots
With --ray ADDRESS --workers K the rollouts are sampled by K Ray actors (train/ppo/ray_sampler.py), the
same batch for the same seeds; workers.csv logs each worker's throughput, queue and overhead per iteration
(docs/TRAINING.md, "On a cluster").
Input normalisation: running mean/std of s over every rollout sample, kept in the policy's in_mean/in_std
buffers (so it is exported with the weights), normalised inputs clipped to +-10 in training (--obs-clip).
The policy: a fixed (not learnt) Gaussian covariance around the tanh-times-scale mean; the environment
clips actions to its action_bound, and the log-probability is that of the clipped action (tail mass at a
bound). Experience from parallel environments (C threads), a separate value network.

Velocity commands: uniform over [-0.75, 1.4] x [-0.2, 0.2] m/s at each reset, redrawn within episodes
(gait_env_config.cmd_change_prob). Everything is seeded (--seed): torch, numpy and the environments; iteration K's rollout starts from
environments reset with a seed of (--seed, K) (episodes do not carry over from one iteration to the
next: one still running at the rollout's end bootstraps from its last state), and its noise and
minibatch order follow from (--seed, K). So --resume, which continues from the last finished iteration
with the learner's whole state (networks, optimisers, normalisers, curriculum), gives what an
uninterrupted run would, bit for bit.

--init CKPT starts from a policy checkpoint (in practice `python -m train imitate`'s DAgger imitation
of ALIP: not in the paper, a warm start because this machine gives a few hundred environment steps
per second). The policy's input normalisation then stays the checkpoint's (the network was fitted
to it), and --critic-warmup K first trains only the value network for K iterations, so the first
policy updates see sensible advantages. Both are recorded in the checkpoint's metadata. CKPT may
also be a policy header that `python -m train export` wrote (weights/policy_nN.h, or a candidate in
weights/scratch/): the same float32 network, so a run from scratch can be continued from its
committed header, with a fresh critic (--critic-warmup) and its normalisation fixed.

A checkpoint counts as trained (the header's TRAINED flag, which gaitctl checks) when it started from
a trained --init or has seen --min-trained-samples samples of PPO: a smoke run from scratch is not.

Output in --out (default train/runs/ppo_nN, git-ignored): state.pt (everything to --resume), model.pt
(the best policy so far by mean episode return, in the checkpoint format `python -m train export`
reads), last.pt (the latest policy), model_iK.pt every K-th iteration with --snapshot-every K, log.csv
(one row per iteration), workers.csv (one row per sampler worker per iteration) and tb/ (the same
scalars as TensorBoard event files). A progress line per
iteration, and a tqdm bar with ETA on a terminal (or with --progress).
"""
import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]

LOG_FIELDS = ["iter", "samples", "wall_s", "episodes", "ep_return", "ep_len", "vel_err", "step_reward",
              "r_v", "r_L", "r_a", "fell_frac", "pi_loss", "v_loss", "kl", "clip_frac", "critic_only", "sps",
              "epochs", "clamp_frac", "limit_frac", "qp_iter", "cmd_w", "bound_frac", "obs_clip_frac", "sample_s",
              "learn_s"]
# workers.csv: one row per sampler worker per iteration (worker_rows)
WORKER_FIELDS = ["iter", "worker", "node", "envs", "sample_s", "cpu_s", "sps", "queue_s", "overhead_s", "idle_s"]
# the producer named in a checkpoint's metadata (a header's PRODUCER); "train/ppo.py PPO" in older ones
WHAT = "train/ppo PPO"



def add_args(p):
    from train.env import LAYOUTS
    p.add_argument("--latent", type=int, default=2, choices=(2, 4, 8), help="latent size N (encoder_nN)")
    p.add_argument("--envs", type=int, default=2,
                   help="parallel environments (at most the build's QP workspaces per process, make TSC_NWORK=N, 8 "
                        "by default: with --ray that many per worker), stepped on one C thread per CPU")
    p.add_argument("--threads", type=int, default=0,
                   help="C threads stepping the environments, the caller's included (0: one per CPU, at most --envs)")
    p.add_argument("--steps", type=int, default=1024, help="environment steps per environment per iteration")
    p.add_argument("--iters", type=int, default=1000000, help="iterations to run (stop with Ctrl-C / kill: "
                                                             "state.pt is written after every iteration)")
    p.add_argument("--max-samples", type=int, default=0, help="stop after this many samples (0: no limit)")
    p.add_argument("--max-wall", type=float, default=0, help="stop after this many seconds of this run (0: no limit)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="run folder (default train/runs/ppo_nN)")
    p.add_argument("--resume", action="store_true", help="continue from --out/state.pt")
    p.add_argument("--lib", default=None, help="libgait_env.so (default $GAIT_BUILD/libgait_env.so or build/libgait_env.so)")
    p.add_argument("--weights", default=None, metavar="DIR",
                   help="the weight headers --lib was built from (default weights/): its encoder_nN.h is recorded")
    p.add_argument("--std", type=float, nargs="+", default=[0.05],
                   help="fixed action standard deviation (one value, or four: p_sw x, y (m), v x, y (m/s))")
    p.add_argument("--lr", type=float, default=None,
                   help="policy learning rate (default 1e-4, or the resumed run's)")
    p.add_argument("--critic-lr", type=float, default=None,
                   help="value network learning rate (default 3x the policy's, or the resumed run's; a fine-tune's "
                        "small --lr would leave a fresh critic far from the returns)")
    p.add_argument("--epochs", type=int, default=4, help="optimisation epochs per iteration")
    p.add_argument("--minibatch", type=int, default=256)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--lam", type=float, default=0.95)
    p.add_argument("--clip", type=float, default=0.2)
    p.add_argument("--target-kl", type=float, default=0.0,
                   help="stop an iteration's epochs once their mean KL to the rollout policy exceeds 1.5x this "
                        "(0: always run --epochs); keeps a fine-tuned policy near its start between iterations")
    p.add_argument("--max-steps", type=int, default=600, help="planner steps per episode (paper: 600)")
    p.add_argument("--layout", choices=tuple(LAYOUTS), default=None,
                   help="the policy's input layout (train/env.py LAYOUTS): the paper's N + 8 inputs (the default); "
                        "turn, which appends the yaw-rate command (N + 9); mirror, whose encoder reads the state "
                        "mirrored in right stance; turn_mirror, both. An --init policy of the paper's layout starts "
                        "the run with its weights (train/nets.py widen: a zero-weight column for the yaw rate). "
                        "Kept on --resume")
    p.add_argument("--wz-range", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                   help="also command yaw rates: each command draw draws wz uniform over [LO, HI] rad/s "
                        "(gait_env_config.wz_min/max, within +-GAIT_YAW_RATE_MAX; 0 0: none, the paper's and the "
                        "default); for a --layout turn policy. Kept on --resume unless given; a change is recorded "
                        "in the metadata")
    p.add_argument("--init", default=None, metavar="CKPT",
                   help="start from this policy checkpoint (e.g. train/runs/imitate_nN/model.pt) or exported "
                        "policy header (.h); its input normalisation is kept fixed")
    p.add_argument("--init-action", type=float, nargs=4, default=None, metavar=("PX", "PY", "OX", "OY"),
                   help="from scratch: start with this mean action whatever the input (policy frame: PY > 0 lands "
                        "the swing foot outward), by the output layer's bias, its weights scaled by 0.01; "
                        "e.g. 0 0.135 0 0 steps at the nominal 0.27 m width")
    p.add_argument("--action-scale", type=float, nargs=4, default=None, metavar=("PX", "PY", "OX", "OY"),
                   help="the policy's action bounds (tanh output scale; the environment clips to the same): "
                        "default train/nets.py POLICY_SCALE, or the resumed/--init policy's. A change on --resume or "
                        "--init is recorded in the metadata")
    p.add_argument("--v-sigma", type=float, default=None, metavar="S",
                   help="width of the reward's velocity term, m/s: exp(-|vbar - v^d|^2 / S^2) (the paper's: 1; "
                        "default 1, or the resumed run's). A change on --resume is recorded in the metadata")
    p.add_argument("--reward-weights", type=float, nargs=3, default=None, metavar=("WV", "WL", "WA"),
                   help="the reward's weights of its velocity, angular-momentum and action-change terms "
                        "(gait_env_config.w_v, w_L, w_a; the paper's and the default: 0.6 0.3 0.1). Kept on --resume "
                        "unless given; a change is recorded in the metadata")
    p.add_argument("--clamp-penalty", type=float, default=None, metavar="W",
                   help="take W off a step's reward for each landing target the controller moved during it to keep "
                        "the feet from crossing (gait_env_config.w_clamp; 0: the paper's reward, and the default). "
                        "Kept on --resume unless given; a change is recorded in the metadata")
    p.add_argument("--height-range", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                   help="also command base heights: each command draw draws a goal uniform over [LO, HI] m (within "
                        "(0.5, 1.3)), which the commanded height approaches at 0.1 m/s (gait_env_config.height_min/"
                        "max; 0 0: the controller's 1.0 m, the paper's and the default). Kept on --resume unless "
                        "given; a change is recorded in the metadata")
    p.add_argument("--cmd-curriculum", type=float, default=None, metavar="FLOOR",
                   help="draw v_x^d by its fall rate: the command range in 8 equal bins, each weighted FLOOR/8 + "
                        "(1 - FLOOR) x its share of the falls per step (an average over iterations); 1: uniform "
                        "(the paper's, and the default). Kept on --resume unless given; logged as cmd_w")
    p.add_argument("--rand", default=None, metavar="JSON",
                   help="per-episode pushes and worlds: a JSON object of train/env.py set_rand's fields, and "
                        "\"world\": fixed gait_world fields (docs/TRAINING.md); its ramp_samples counts this "
                        "run's samples from the iteration it was given, so a resumed run ramps on exactly; '{}': "
                        "none. Each finished episode's draws go to OUT/draws.csv")
    p.add_argument("--alip-start", type=int, default=None, metavar="K",
                   help="start episodes after ALIP has walked U{0..K} planner steps at the episode's command "
                        "(gait_env_config.init_alip_steps; 0: standing, the paper's and the default). Kept on "
                        "--resume unless given; recorded in the metadata")
    p.add_argument("--priv-critic", action="store_true",
                   help="the value network also sees the privileged state (the 61-D x, the step phase and the "
                        "stance side: GAIT_ENV_PRIV_DIM), which the policy never does. Given on --resume of a run "
                        "without it, or with --init, the critic starts fresh (use --critic-warmup)")
    p.add_argument("--critic-warmup", type=int, default=0, metavar="K",
                   help="this invocation's first K iterations train only the value network (after --init, or a reward "
                        "change on --resume)")
    p.add_argument("--min-trained-samples", type=int, default=100000,
                   help="PPO samples after which a run from scratch counts as trained")
    p.add_argument("--obs-clip", type=float, default=None, metavar="C",
                   help="clip the normalised observation (policy and critic inputs) to +-C in training (default 10, "
                        "or the resumed run's; 0: no clip). Recorded in the checkpoint: the exported header's C planner clips the same")
    p.add_argument("--progress", action="store_true", help="a progress bar with ETA (tqdm) even when stderr is not a terminal")
    p.add_argument("--snapshot-every", type=int, default=0, metavar="K",
                   help="also keep the policy of every K-th iteration as model_iK.pt (0: none), to evaluate later")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="sample on a Ray cluster (train/ppo/ray_sampler.py): its head's ADDRESS (host:port, or auto), "
                        "or local (a new instance on this machine, dashboard off); the learner stays here. The batch "
                        "is the one the in-process sampler draws for the same seeds")
    p.add_argument("--workers", type=int, default=1, metavar="K",
                   help="with --ray: sampler actors, each owning a C batch of its share of --envs")
    p.add_argument("--worker-cpus", type=int, default=1, metavar="C",
                   help="with --ray: CPUs each actor reserves, and its environments' C threads unless --threads")
    p.add_argument("--ray-ship", action="store_true",
                   help="with --ray: send the repository and its build to the nodes as the job's working_dir (else "
                        "every node must have the build at the learner's path)")
    p.add_argument("--quiet", action="store_true")


def encoder_meta(latent, weights=None):
    """(sha256, trained) of the compiled encoder header the environment uses (in weights/, or the folder
    the library was built from)."""
    text = (Path(weights or REPO / "weights") / f"encoder_n{latent}.h").read_text()
    sha = re.search(rf"GAIT_W_ENCODER_N{latent}_SHA256 \"([0-9a-f]+)\"", text).group(1)
    trained = re.search(rf"GAIT_W_ENCODER_N{latent}_TRAINED (\d)", text).group(1) == "1"
    return sha, trained


def git_rev():
    try:
        return subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=10).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"



def main(args):
    import torch
    from train import env as genv
    from train import nets
    from train.runfiles import RunError, load_checkpoint, load_policy, open_log
    from train.ppo.learner import Learner, RunningNorm, make_critic
    from train.ppo.sampler import Sampler, make_envs
    from train.ppo.ray_sampler import BuildMismatch, WeightsMismatch, WorkerError

    N = args.latent
    out = Path(args.out or REPO / "train" / "runs" / f"ppo_n{N}")
    out.mkdir(parents=True, exist_ok=True)
    state_path, log_path = out / "state.pt", out / "log.csv"
    std = np.array(args.std * 4 if len(args.std) == 1 else args.std, dtype=np.float64)
    if std.size != 4 or np.any(std <= 0):
        print("ppo: --std takes one or four positive values", file=sys.stderr)
        return 2
    if args.threads < 0:
        print("ppo: --threads takes T >= 0", file=sys.stderr)
        return 2
    if args.ray is None and (args.workers != 1 or args.worker_cpus != 1 or args.ray_ship):
        print("ppo: --workers, --worker-cpus and --ray-ship are for --ray", file=sys.stderr)
        return 2
    if args.ray is not None and not (1 <= args.workers <= args.envs and args.worker_cpus >= 1):
        print("ppo: --workers takes 1..--envs actors and --worker-cpus C >= 1", file=sys.stderr)
        return 2
    if args.envs < 1:
        print("ppo: --envs takes N >= 1", file=sys.stderr)
        return 2

    import signal
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))  # kill: stop cleanly
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)
    st0 = None
    if args.resume and state_path.exists():
        st0 = torch.load(state_path, map_location="cpu", weights_only=False)
    layout = (st0.get("layout", "paper") if st0 else None) or args.layout or "paper"
    if st0 is not None and args.layout is not None and args.layout != layout:
        print(f"ppo: --layout {args.layout}: the resumed run's policy is of the {layout} layout", file=sys.stderr)
        return 2
    D = genv.obs_dim(N, layout)
    pol, critic = nets.Policy(N, layout=layout), make_critic(torch, D)
    if args.action_scale is not None and not all(x > 0 for x in args.action_scale):
        print("ppo: --action-scale takes four positive bounds", file=sys.stderr)
        return 2
    if args.cmd_curriculum is not None and not 0 < args.cmd_curriculum <= 1:
        print("ppo: --cmd-curriculum takes a floor in (0, 1]", file=sys.stderr)
        return 2
    if args.v_sigma is not None and not args.v_sigma > 0:
        print("ppo: --v-sigma must be positive", file=sys.stderr)
        return 2
    if args.height_range is not None and tuple(args.height_range) != (0, 0) and not (
            0.5 < args.height_range[0] <= args.height_range[1] < 1.3):
        print("ppo: --height-range takes 0.5 < LO <= HI < 1.3 m (or 0 0)", file=sys.stderr)
        return 2
    if args.clamp_penalty is not None and not 0 <= args.clamp_penalty < 1e6:
        print("ppo: --clamp-penalty takes W >= 0", file=sys.stderr)
        return 2
    if args.obs_clip is not None and not 0 <= args.obs_clip < 1e6:
        print("ppo: --obs-clip takes C >= 0", file=sys.stderr)
        return 2
    if args.action_scale is not None and not (args.resume or args.init):
        pol.scale.copy_(torch.tensor(args.action_scale, dtype=torch.float32))  # before --init-action uses it
    lr = args.lr or 1e-4
    opt_pi = torch.optim.Adam(pol.net.parameters(), lr=lr)
    opt_v = torch.optim.Adam(critic.parameters(), lr=args.critic_lr or lr * 3)
    norm = RunningNorm(D)
    it0, samples, wall_done, best, init_info = 0, 0, 0.0, -math.inf, None
    if args.resume:
        try:
            st = load_checkpoint(torch, state_path, N, "ppo: --resume")
        except RunError as e:
            print(e, file=sys.stderr)
            return 2
        pol.load_state_dict(st["policy"])
        opt_pi.load_state_dict(st["opt_pi"])
        if st.get("priv_critic"):
            critic = make_critic(torch, D + genv.PRIV_DIM)
            opt_v = torch.optim.Adam(critic.parameters(), lr=args.critic_lr or lr * 3)
        if st.get("priv_critic") or not args.priv_critic:
            critic.load_state_dict(st["critic"])
            opt_v.load_state_dict(st["opt_v"])
        # the optimisers' states carry the run's rates; a rate given now replaces them
        for opt, given, name in ((opt_pi, args.lr, "policy"), (opt_v, args.critic_lr, "critic")):
            was = opt.param_groups[0]["lr"]
            if given is not None and given != was:
                print(f"ppo: {name} learning rate {was:g} -> {given:g} from iteration {st['iter'] + 1}")
                for g in opt.param_groups:
                    g["lr"] = given
        norm.load(st["norm"])
        it0, samples, wall_done, best = st["iter"], st["samples"], st["wall_s"], st["best"]
        init_info = st.get("init")
    else:
        if log_path.exists():
            log_path.unlink()
        if args.init:
            try:
                init_pol, im = load_policy(torch, args.init, N, "ppo: --init")
            except RunError as e:
                print(e, file=sys.stderr)
                return 2
            if init_pol.layout != layout:
                try:
                    init_pol = nets.widen(init_pol, layout)
                except ValueError as e:
                    print(f"ppo: --init: {e}", file=sys.stderr)
                    return 2
                print(f"ppo: --init: {args.init} in the {layout} layout"
                      + (" (its new inputs' weights 0)" if genv.obs_dim(N, layout) > genv.obs_dim(N, "paper") else ""))
            pol.load_state_dict(init_pol.state_dict())
            init_info = {"path": str(args.init), "what": im.get("what", "?"), "samples": int(im.get("samples_train", 0)),
                         "wall_s": float(im.get("wall_s", 0)), "trained": bool(im.get("trained", False)),
                         "encoder_sha256": im.get("encoder_sha256"), "data": im.get("data", "")}
        if args.init_action is not None:
            if args.init:
                print("ppo: --init-action is for a start from scratch, not with --init", file=sys.stderr)
                return 2
            a0 = torch.tensor(args.init_action, dtype=torch.float32)
            if not bool((a0.abs() < 0.95 * pol.scale).all()):
                print(f"ppo: --init-action must lie within 0.95 of the action scale {pol.scale.tolist()}",
                      file=sys.stderr)
                return 2
            last = nets.linears(pol.net)[-1]
            with torch.no_grad():
                last.weight.mul_(0.01)
                last.bias.copy_(torch.atanh(a0 / pol.scale))

    # the privileged critic: kept once a run has it; a fresh one when it is asked for on a run without
    priv_critic = bool(args.resume and st.get("priv_critic")) or args.priv_critic
    priv_norm = RunningNorm(genv.PRIV_DIM)
    priv_from = st.get("priv_from", 0) if args.resume and st.get("priv_critic") else it0
    if priv_critic and args.resume and st.get("priv_critic"):
        priv_norm.load(st["priv_norm"])
    elif priv_critic:
        critic = make_critic(torch, D + genv.PRIV_DIM)
        opt_v = torch.optim.Adam(critic.parameters(), lr=args.critic_lr or lr * 3)
        if it0 or args.init:
            print(f"ppo: a fresh privileged critic from iteration {it0 + 1}")
    # the ALIP warm-up of episode starts over the run: [{"iter": from_iteration - 1, "steps": K}, ...]
    alip_starts = list(st.get("alip_starts", [])) if args.resume else []
    if args.alip_start is not None and args.alip_start < 0:
        print("ppo: --alip-start takes K >= 0", file=sys.stderr)
        return 2
    if args.alip_start is not None and args.alip_start != (alip_starts[-1]["steps"] if alip_starts else 0):
        if it0:
            print(f"ppo: ALIP warm-up of episode starts {alip_starts[-1]['steps'] if alip_starts else 0} -> "
                  f"{args.alip_start} planner steps from iteration {it0 + 1}")
        alip_starts.append({"iter": it0, "steps": int(args.alip_start)})
    alip_start = alip_starts[-1]["steps"] if alip_starts else 0
    scale_changes = list(st.get("scale_changes", [])) if args.resume else []
    # the velocity term's width over the run: [{"iter": from_iteration - 1, "v_sigma": S}, ...]
    v_sigmas = list(st.get("v_sigmas", [{"iter": 0, "v_sigma": 1.0}])) if args.resume else []
    if not v_sigmas:
        v_sigmas = [{"iter": 0, "v_sigma": float(args.v_sigma or 1.0)}]
    elif args.v_sigma is not None and args.v_sigma != v_sigmas[-1]["v_sigma"]:
        print(f"ppo: velocity reward width {v_sigmas[-1]['v_sigma']} -> {args.v_sigma} m/s from iteration {it0 + 1}")
        v_sigmas.append({"iter": it0, "v_sigma": float(args.v_sigma)})
        best = -math.inf  # returns under another reward do not compare
    v_sigma = v_sigmas[-1]["v_sigma"]
    # the clamp penalty over the run: [{"iter": from_iteration - 1, "w_clamp": W}, ...] (empty: never one)
    w_clamps = list(st.get("w_clamps", [])) if args.resume else []
    if args.clamp_penalty is not None and args.clamp_penalty != (w_clamps[-1]["w_clamp"] if w_clamps else 0.0):
        if it0:
            print(f"ppo: clamp penalty {w_clamps[-1]['w_clamp'] if w_clamps else 0.0:g} -> {args.clamp_penalty:g} "
                  f"per moved landing target from iteration {it0 + 1}")
        w_clamps.append({"iter": it0, "w_clamp": float(args.clamp_penalty)})
        best = -math.inf  # returns under another reward do not compare
    w_clamp = w_clamps[-1]["w_clamp"] if w_clamps else 0.0
    # the reward's term weights over the run: [{"iter": from_iteration - 1, "w": [WV, WL, WA]}, ...] (empty: the paper's)
    dflt = genv.config(args.lib)
    paper_w = [dflt.w_v, dflt.w_L, dflt.w_a]  # gait_env_config_default's: the paper's weights
    w_terms = list(st.get("w_terms", [])) if args.resume else []
    if args.reward_weights is not None:
        wr = [float(x) for x in args.reward_weights]
        if not all(math.isfinite(x) and x >= 0 for x in wr) or not sum(wr) > 0:
            print("ppo: --reward-weights takes three finite weights >= 0, not all 0", file=sys.stderr)
            return 2
        if wr != (w_terms[-1]["w"] if w_terms else paper_w):
            if it0:
                print(f"ppo: reward weights {w_terms[-1]['w'] if w_terms else paper_w} -> {wr} from iteration {it0 + 1}")
            w_terms.append({"iter": it0, "w": wr})
            best = -math.inf  # returns under another reward do not compare
    w_v, w_L, w_a = w_terms[-1]["w"] if w_terms else paper_w
    # commanded base heights over the run: [{"iter": from_iteration - 1, "range": [LO, HI]}, ...]
    heights = list(st.get("heights", [])) if args.resume else []
    if args.height_range is not None and list(args.height_range) != (heights[-1]["range"] if heights else [0, 0]):
        if it0:
            print(f"ppo: commanded base heights {heights[-1]['range'] if heights else [0, 0]} -> "
                  f"{list(args.height_range)} m from iteration {it0 + 1}")
        heights.append({"iter": it0, "range": [float(x) for x in args.height_range]})
        best = -math.inf
    height_range = heights[-1]["range"] if heights else [0.0, 0.0]
    # commanded yaw rates over the run: [{"iter": from_iteration - 1, "range": [LO, HI]}, ...]
    wzs = list(st.get("wzs", [])) if args.resume else []
    if args.wz_range is not None and not (-genv.YAW_RATE_MAX <= args.wz_range[0] <= args.wz_range[1] <= genv.YAW_RATE_MAX):
        print(f"ppo: --wz-range takes -{genv.YAW_RATE_MAX:g} <= LO <= HI <= {genv.YAW_RATE_MAX:g} rad/s", file=sys.stderr)
        return 2
    if args.wz_range is not None and list(args.wz_range) != (wzs[-1]["range"] if wzs else [0, 0]):
        if it0:
            print(f"ppo: commanded yaw rates {wzs[-1]['range'] if wzs else [0, 0]} -> {list(args.wz_range)} rad/s "
                  f"from iteration {it0 + 1}")
        wzs.append({"iter": it0, "range": [float(x) for x in args.wz_range]})
        best = -math.inf
    wz_range = wzs[-1]["range"] if wzs else [0.0, 0.0]
    # the command curriculum: {"floor", "hazard" (falls per step per bin, averaged), "from_iter"}
    cur = dict(st["cmd_curriculum"]) if args.resume and st.get("cmd_curriculum") else None
    if args.cmd_curriculum is not None and args.cmd_curriculum < 1:
        if cur is None or cur["floor"] != args.cmd_curriculum:
            print(f"ppo: command curriculum, floor {args.cmd_curriculum}, from iteration {it0 + 1}")
            cur = {"floor": float(args.cmd_curriculum), "hazard": (cur or {}).get("hazard"), "from_iter": it0}
    elif args.cmd_curriculum == 1:
        cur = None
    if args.action_scale is not None:
        new_scale = torch.tensor(args.action_scale, dtype=torch.float32)
        if not torch.equal(new_scale, pol.scale):
            if args.resume or args.init:
                # the network is kept: its outputs shrink or grow with the bound
                was, now = [round(float(x), 4) for x in pol.scale], [round(float(x), 4) for x in new_scale]
                scale_changes.append({"iter": it0, "from": was, "to": now})
                print(f"ppo: action scale {was} -> {now} from iteration {it0 + 1}")
            pol.scale.copy_(new_scale)
    enc_sha, enc_trained = encoder_meta(N, args.weights)
    if init_info and init_info["encoder_sha256"] not in (None, enc_sha):
        print(f"ppo: --init: {args.init} was trained on another encoder_n{N} than the compiled one", file=sys.stderr)
        return 2
    fixed_norm = init_info is not None
    # a PPO run's own policy (e.g. its committed header): a continuation, not a warm start
    from_ppo = bool(init_info and str(init_info["what"]).startswith(("train/ppo.py PPO", WHAT)))
    # the clip of the normalised inputs (the exported header records it; the C planner clips the same): kept on --resume
    obs_clip = float(args.obs_clip if args.obs_clip is not None else (st.get("obs_clip", 10.0) if args.resume else 10.0))
    rands = list(st.get("rands", [])) if args.resume else []
    if args.rand is not None:
        try:
            rd, world = genv.parse_rand(args.rand)
        except ValueError as e:
            print(f"ppo: --rand: {e}", file=sys.stderr)
            return 2
        if world:
            rd["world"] = world  # the run's record holds both
        if rd != (rands[-1]["rand"] if rands else {}):
            print(f"ppo: randomisation {json.dumps(rd)} from iteration {it0 + 1}")
            rands.append({"iter": it0, "samples": samples, "rand": rd})
    rand = dict(rands[-1]["rand"]) if rands else {}
    ramp = float(rand.pop("ramp_samples", 0) or 0)  # ramped here, on this run's samples (resumes exactly)
    world = rand.pop("world", {})  # fixed world fields beside the draws (the heightfield's extent and cell)
    env_cfg = dict(max_steps=args.max_steps, threads=args.threads, action_bound=tuple(float(x) for x in pol.scale),
                   v_sigma=v_sigma, w_v=w_v, w_L=w_L, w_a=w_a, init_alip_steps=alip_start, w_clamp=w_clamp,
                   height_min=height_range[0], height_max=height_range[1], rand=rand, world=world)
    if layout != "paper":
        env_cfg["layout"] = layout
    if wz_range != [0.0, 0.0]:
        env_cfg.update(wz_min=wz_range[0], wz_max=wz_range[1])
    try:
        ecfg = genv.config(args.lib, **env_cfg)
    except ValueError as e:
        print(f"ppo: {e}", file=sys.stderr)
        return 2
    if args.ray is not None:
        from train.ppo.ray_sampler import RaySampler
        try:
            sampler = RaySampler(args.ray, args.workers, args.envs, N, args.lib,
                                 dict(env_cfg, threads=args.threads or args.worker_cpus), priv=priv_critic,
                                 worker_cpus=args.worker_cpus, ship=args.ray_ship)
        except (BuildMismatch, WorkerError, ValueError, ConnectionError) as e:
            print(f"ppo: --ray {args.ray}: {e}", file=sys.stderr)
            return 2
        if not args.quiet:
            print("ppo: ray workers " + ", ".join(f"{w['worker']}: {w['envs']} envs on {w['node']}"
                                                  for w in sampler.workers))
    else:
        try:
            sampler = Sampler(make_envs(genv, args.envs, N, lib=args.lib, **env_cfg), N, priv=priv_critic)
        except RuntimeError as e:  # past the build's QP workspaces (make TSC_NWORK=N), a --rand range, say
            print(f"ppo: {args.envs} environments: {e}", file=sys.stderr)
            return 2
    draws_path = out / "draws.csv"
    vx_lo, vx_hi = ecfg.vx_min, ecfg.vx_max
    from train.export import DEFAULT_HEIGHT
    B = genv.VX_BINS

    def vx_bin(vx):
        return np.clip(((vx - vx_lo) / (vx_hi - vx_lo) * B).astype(int), 0, B - 1)

    def cmd_weights():
        h = np.asarray(cur["hazard"]) if cur and cur.get("hazard") is not None else None
        if cur is None or h is None or h.sum() <= 0:
            return np.full(B, 1.0 / B)
        return cur["floor"] / B + (1 - cur["floor"]) * h / h.sum()

    if cur:
        sampler.set_vx_weights(cmd_weights())
    norm_state = None if fixed_norm else norm
    learner = Learner(torch, pol, critic, opt_pi, opt_v, std, obs_clip, norm=norm_state,
                      priv_norm=priv_norm if priv_critic else None)
    reset_seed = lambda it: args.seed * 1000003 + it * 7919
    obs = sampler.reset(reset_seed(it0))
    if not fixed_norm and norm.n == 0:
        norm.update(obs)  # the first rollout's statistics: the reset states (every sample merges in after it)
    learner.sync_norm()
    if priv_critic and priv_norm.n == 0:
        priv_norm.update(sampler.cur_priv)

    # --- PPO ----------------------------------------------------------------------------------
    T, n = args.steps, args.envs
    logf, logw = open_log(log_path, LOG_FIELDS)
    workf, workw = open_log(out / "workers.csv", WORKER_FIELDS)
    tb = tb_writer(out / "tb", it0)
    total = args.max_samples or (samples + args.iters * T * n)
    bar = progress(total, samples, "ppo samples", args)
    t_start = time.time()
    status = 0
    try:
        for it in range(it0, it0 + args.iters):
            t_it, c_it = time.time(), time.process_time()
            warmup = it - it0 < args.critic_warmup  # this invocation's first K
            if ramp > 0:
                sampler.set_rand_scale(min(1.0, (samples - rands[-1]["samples"]) / ramp))
            # every rollout starts from a reset of its own seed: a function of (seed, iteration)
            roll = sampler.sample(pol.state_dict(), std, T, reset_seed(it), seed=[args.seed, it], obs_clip=obs_clip)
            t_roll, c_roll = time.time() - t_it, time.process_time() - c_it
            adv, ret, _ = learner.advantages(roll, args.gamma, args.lam)
            obs_clipped = learner.clip_frac_obs(roll["obs"])
            up = learner.update(roll, adv, ret, args.epochs, args.minibatch, args.clip, target_kl=args.target_kl,
                                update_policy=not warmup, seed=args.seed * 1000003 + it)
            learner.observe(roll)  # every sample merges into the normalisers, for the next rollout
            samples += T * n
            ep = roll["episodes"]
            rets, lens = ep["ret"], ep["len"]
            alive = ~roll["fell"]
            ve = np.hypot(*(roll["vbar"] - roll["cmd"]).transpose(2, 0, 1))[alive]
            tm = roll["r_terms"][alive]
            wall = wall_done + time.time() - t_start
            row = {"iter": it + 1, "samples": samples, "wall_s": round(wall, 1), "episodes": len(rets),
                   "ep_return": round(float(np.mean(rets)), 3) if len(rets) else "",
                   "ep_len": round(float(np.mean(lens)), 1) if len(lens) else "",
                   "vel_err": round(float(ve.mean()), 4) if ve.size else "",
                   "step_reward": round(float(roll["rew"].mean()), 4),
                   "r_v": round(float(tm[:, 0].mean()), 4) if len(tm) else "",
                   "r_L": round(float(tm[:, 1].mean()), 4) if len(tm) else "",
                   "r_a": round(float(tm[:, 2].mean()), 4) if len(tm) else "",
                   "fell_frac": round(float(np.mean(ep["fell"])), 3) if len(lens) else "",
                   "pi_loss": round(up["pi_loss"], 5), "v_loss": round(up["v_loss"], 5),
                   "kl": round(up["kl"], 6), "clip_frac": round(up["clip_frac"], 4),
                   "critic_only": int(warmup),
                   "sps": round(T * n / (time.time() - t_it), 1), "epochs": up["epochs"],
                   # landing targets the controller moved so the feet do not cross, per planner step
                   "clamp_frac": round(float(ep["target_clamps"].sum() / lens.sum()), 4) if len(lens) else "",
                   "limit_frac": round(float(ep["retarget_limits"].sum() / lens.sum()), 4) if len(lens) else "",
                   # the environment's cost: a learning policy's QPs take more iterations than ALIP's
                   "qp_iter": round(float(ep["qp_iters"].sum() / ep["ticks"].sum()), 2) if ep["ticks"].sum() else "",
                   # the command bins' weights this iteration's episodes were drawn with
                   "cmd_w": "/".join(f"{w:.3f}" for w in cmd_weights()) if cur else "",
                   # applied actions at a bound, observations with a component past the input clip
                   "bound_frac": round(float((roll["side"] != 0).mean()), 4),
                   "obs_clip_frac": round(obs_clipped, 4),
                   "sample_s": round(t_roll, 2), "learn_s": round(time.time() - t_it - t_roll, 2)}
            if cur:
                # falls per step in each command bin, averaged over iterations (time constant ~10)
                b = vx_bin(roll["cmd"][..., 0])  # the step's command (a finished episode's own)
                bin_steps, bin_falls = np.zeros(B), np.zeros(B)
                np.add.at(bin_steps, b.ravel(), 1)
                np.add.at(bin_falls, b.ravel(), roll["term"].ravel())
                rate = bin_falls / np.maximum(bin_steps, 1)
                h = cur.get("hazard")
                cur["hazard"] = (rate if h is None else 0.9 * np.asarray(h) + 0.1 * rate).tolist()
                sampler.set_vx_weights(cmd_weights())
            logw.writerow(row)
            logf.flush()
            wrows = worker_rows(sampler, it + 1, t_roll, c_roll, T)
            for w in wrows:
                workw.writerow(w)
            workf.flush()
            if roll["draws"]:
                write_draws(draws_path, it + 1, roll["draws"], ep)
            if tb is not None:
                for k, v in row.items():
                    if k not in ("iter", "samples") and isinstance(v, (int, float)):
                        tb.add_scalar(f"ppo/{k}", v, it + 1)
                for w in wrows:
                    for k in ("sps", "queue_s", "overhead_s", "idle_s"):
                        tb.add_scalar(f"workers/{w['worker']}/{k}", w[k], it + 1)
                tb.flush()
            # the score that picks model.pt: mean return per episode when episodes ended, else the
            # return rate of the (all surviving) rollout scaled to a full episode
            score = float(np.mean(rets)) if len(rets) else float(roll["rew"].mean()) * args.max_steps
            trained = bool(init_info and init_info["trained"]) or samples >= args.min_trained_samples
            meta = {"what": f"{WHAT}, N={N}", "command": "python -m train ppo " + " ".join(sys.argv[2:]),
                    "git": git_rev(),
                    "data": f"environment libgait gait_env (encoder sha256 {enc_sha}, encoder "
                            f"{'trained' if enc_trained else 'UNTRAINED: z is a random projection'})"
                            + (f"; started from {init_info['what']} ({init_info['samples']} samples, "
                               f"{init_info['wall_s']:.0f} s{'' if from_ppo else ' of fitting'}"
                               + (f"; its data: {init_info['data']}" if init_info.get("data") else "")
                               + "), input normalisation kept" if init_info else
                               "; input normalisation: running statistics of every rollout sample")
                            + (f"; normalised inputs clipped to +-{obs_clip:g} in training" if obs_clip else "")
                            + "; log-probability of the clipped action"
                            + (f"; critic-only warm-up {args.critic_warmup} iterations" if args.critic_warmup else "")
                            + "".join(f"; action scale {c['from']} -> {c['to']} from iteration {c['iter'] + 1}"
                                      for c in scale_changes)
                            + ("" if v_sigmas == [{"iter": 0, "v_sigma": 1.0}] else "".join(
                                f"; velocity reward width {c['v_sigma']:g} m/s from iteration {c['iter'] + 1}"
                                for c in v_sigmas))
                            + "".join(f"; reward weights (velocity, angular momentum, action change) "
                                      f"{c['w'][0]:g} {c['w'][1]:g} {c['w'][2]:g} from iteration {c['iter'] + 1}"
                                      for c in w_terms)
                            + "".join(f"; clamp penalty {c['w_clamp']:g} per moved landing target from iteration "
                                      f"{c['iter'] + 1}" for c in w_clamps)
                            + "".join(f"; commanded base heights U[{c['range'][0]:g}, {c['range'][1]:g}] m from "
                                      f"iteration {c['iter'] + 1}" if c["range"][1] else f"; base height 1.0 m from "
                                      f"iteration {c['iter'] + 1}" for c in heights)
                            + "".join(f"; commanded yaw rates U[{c['range'][0]:g}, {c['range'][1]:g}] rad/s from "
                                      f"iteration {c['iter'] + 1}" if c["range"] != [0, 0] else f"; no yaw rate from "
                                      f"iteration {c['iter'] + 1}" for c in wzs)
                            + (f"; policy input layout {layout} (train/env.py LAYOUTS)" if layout != "paper" else "")
                            + (f"; command curriculum (v_x^d bins by fall rate, floor {cur['floor']:g}) from "
                               f"iteration {cur['from_iter'] + 1}" if cur else "")
                            + "".join(f"; episodes start after U{{0..{c['steps']}}} ALIP planner steps from iteration "
                                      f"{c['iter'] + 1}" if c["steps"] else f"; episodes start standing from "
                                      f"iteration {c['iter'] + 1}" for c in alip_starts)
                            + (f"; privileged critic (x, step phase, stance) from iteration {priv_from + 1}"
                               if priv_critic else "")
                            + "".join(f"; per-episode randomisation {json.dumps(c['rand'], sort_keys=True)} from "
                                      f"iteration {c['iter'] + 1}" for c in rands),
                    "encoder_sha256": enc_sha, "samples_train": samples, "iterations_done": it + 1,
                    "lr": opt_pi.param_groups[0]["lr"],
                    "wall_s": round(wall, 1), "device": "cpu",
                    "final_loss": f"mean episode return {score:.4g} (iteration {it + 1})",
                    "stage": ("imitation+ppo" if init_info and not from_ppo else "ppo"), "trained": trained,
                    # what the header records: the input clip and the commands drawn (train/export.py)
                    "obs_clip": obs_clip, "command_envelope": {
                        "vx": [ecfg.vx_min, ecfg.vx_max], "vy": [ecfg.vy_min, ecfg.vy_max],
                        "height": [min([DEFAULT_HEIGHT] + [c["range"][0] for c in heights if c["range"][1]]),
                                   max([DEFAULT_HEIGHT] + [c["range"][1] for c in heights if c["range"][1]])]}}
            nets.save_policy_checkpoint(out / "last.pt", pol, meta)
            if args.snapshot_every and (it + 1) % args.snapshot_every == 0:
                nets.save_policy_checkpoint(out / f"model_i{it + 1}.pt", pol, meta)
            if score > best:
                best = score
                nets.save_policy_checkpoint(out / "model.pt", pol, meta)
            st = {"latent": N, "policy": pol.state_dict(), "critic": critic.state_dict(),
                  "opt_pi": opt_pi.state_dict(), "opt_v": opt_v.state_dict(), "norm": norm.state(),
                  "iter": it + 1, "samples": samples, "wall_s": wall, "best": best, "init": init_info,
                  "args": vars(args), "scale_changes": scale_changes, "obs_clip": obs_clip,
                  "v_sigmas": v_sigmas, "w_clamps": w_clamps, "w_terms": w_terms, "heights": heights, "cmd_curriculum": cur,
                  "rands": rands, "wzs": wzs, "layout": layout,
                  "alip_starts": alip_starts, "priv_critic": priv_critic, "priv_from": priv_from,
                  "priv_norm": priv_norm.state() if priv_critic else None}
            torch.save(st, str(state_path) + ".tmp")
            os.replace(str(state_path) + ".tmp", state_path)
            if bar is not None:
                bar.update(T * n)
            if not args.quiet:
                say(bar, f"ppo it {it + 1:4d}  samples {samples:8d}  wall {wall:7.0f} s  ret {row['ep_return']!s:>8}  "
                         f"len {row['ep_len']!s:>6}  verr {row['vel_err']!s:>7}  fell {row['fell_frac']!s:>5}  "
                         f"clamped {row['clamp_frac']!s:>6}  kl {row['kl']:.4f}{'  critic only' if warmup else ''}  "
                         f"{row['sps']} steps/s")
            if (args.max_samples and samples >= args.max_samples) or (args.max_wall and time.time() - t_start >= args.max_wall):
                break
    except KeyboardInterrupt:
        status = 130
    except (BuildMismatch, WeightsMismatch, WorkerError) as e:
        print(f"ppo: --ray {args.ray}: {e}", file=sys.stderr)
        status = 2
    finally:
        logf.close()
        workf.close()
        sampler.close()
        if tb is not None:
            tb.close()
        if bar is not None:
            bar.close()
    return status


def worker_rows(sampler, it, t_roll, c_roll, steps):
    """workers.csv's rows of an iteration: per sampler worker its slice, its own sampling's wall time,
    CPU time (its process's, all threads) and throughput, queue_s (from the learner's send to its start),
    overhead_s (its round trip less its sampling: transfers, queueing, (de)serialisation) and idle_s (its
    result's wait for the slowest worker's). The in-process sampler is worker 0, without overhead."""
    st = getattr(sampler, "stats", None)
    if st is None:
        st = [{"worker": 0, "node": "local", "envs": sampler.envs.n, "sample_s": t_roll, "cpu_s": c_roll,
               "queue_s": 0.0, "rtt_s": t_roll, "idle_s": 0.0}]
    return [{"iter": it, "worker": w["worker"], "node": w["node"], "envs": w["envs"],
             "sample_s": round(w["sample_s"], 4), "cpu_s": round(w["cpu_s"], 4),
             "sps": round(w["envs"] * steps / max(w["sample_s"], 1e-9), 1), "queue_s": round(w["queue_s"], 4),
             "overhead_s": round(w["rtt_s"] - w["sample_s"], 4), "idle_s": round(w["idle_s"], 4)} for w in st]


def write_draws(path, it, draws, ep):
    """Appends what each finished episode drew (sampler's roll["draws"]) with its return, length and fall."""
    import csv
    new = not path.exists()
    with open(path, "a", newline="") as f:
        w = csv.writer(f)
        keys = list(draws[0])
        if new:
            w.writerow(["iter", "ep_return", "ep_len", "fell"] + keys)
        for k, d in enumerate(draws):
            w.writerow([it, round(float(ep["ret"][k]), 4), int(ep["len"][k]), int(ep["fell"][k])] +
                       [f"{d[x]:.6g}" if isinstance(d[x], float) else d[x] for x in keys])


def tb_writer(path, it0):
    """TensorBoard event files beside the CSV log (scalars per iteration); on --resume the steps past
    the resumed iteration (a run stopped between its event and its state) are purged."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        print("ppo: tensorboard is not installed (train/requirements.txt): no event files", file=sys.stderr)
        return None
    return SummaryWriter(str(path), purge_step=it0 + 1 if it0 else None)


def progress(total, done, desc, args):
    """A tqdm bar with ETA on stderr (a terminal, or --progress), else None."""
    if args.quiet or not (args.progress or sys.stderr.isatty()):
        return None
    from tqdm import tqdm
    return tqdm(total=total, initial=done, desc=desc, unit="sample", unit_scale=True, mininterval=2.0,
                dynamic_ncols=True)


def say(bar, text):
    if bar is not None:
        bar.write(text)
    else:
        print(text, flush=True)
