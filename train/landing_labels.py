"""ALIP's landing points on the training environment's states: the autoencoder's auxiliary target
(`python -m train ae --landing-steps`) and the probe of what the policy's inputs carry
(`python -m train.probe_labels`).

ALIP drives libgait's batch environment (train/env.py) with Gaussian noise on its actions (DART), the
velocity offsets at 0, episodes starting after up to --alip-start ALIP steps at commands drawn over
the training range, and, with `rand`, per-episode pushes. Every planner step gives
- x: the encoder's 61-D input (the privileged state's first 61 values, gait_features);
- rest: the policy's inputs beyond z without the landing part of a_prev, (e_vbar, v^d, a_prev offsets):
  what a policy has besides z, leaving out a copy of the action it is asked for;
- y: ALIP's landing point (policy frame, gait/latent.h) at the swing's freeze of the step the sample
  is in (imitate.hindsight_labels): where the foot really lands;
- phase, stance: the step phase and side; pushed: the sample lies between a push's start and 1 s
  after its end.
The 25 samples before a fall are dropped, as in imitation.
"""
import numpy as np

from train.imitate import hindsight_labels

PUSH_RAND = {"push_prob": 1.0, "push_force": [-100, 60], "push_dir": 0, "push_onset": [1, 8],
             "push_dur": [0.1, 1.5]}  # the paper's push range on every episode, at any phase
LABEL_PHASE = 0.32  # s after touchdown: the controller's freeze (retarget_until x step_duration)
ACTION_NOISE = (0.016, 0.016, 0.0, 0.0)  # m: DART noise on the executed landing point (0.02 of the bounds)


def collect(steps, envs=4, seed=0, rand=None, lib=None, alip_start=100, drop_before_fall=25, progress=None):
    """dict of numpy arrays x (M, 61), rest (M, 6), y (M, 2), phase, stance, pushed (M,), and the
    counts falls and samples; M = steps * envs less the samples dropped before falls. The arrays are
    in time order per environment, environment after environment (so a split at a fraction of the
    time axis is one per environment: see split())."""
    from train import env as genv
    e = genv.Envs(n=envs, latent=2, lib=lib, rand=rand or {}, init_alip_steps=alip_start)
    rng = np.random.default_rng(seed)
    try:
        obs = e.reset(seed)
        X = np.zeros((steps, envs, 61))
        R = np.zeros((steps, envs, 6))
        E = np.zeros((steps, envs, 4))
        PH, PU = np.zeros((steps, envs)), np.zeros((steps, envs), dtype=bool)
        ST, TT = np.zeros((steps, envs), dtype=np.int64), np.zeros((steps, envs))
        FELL = np.zeros((steps, envs), dtype=bool)
        stance, step_t = np.full(envs, -1), np.zeros(envs)
        noise = np.asarray(ACTION_NOISE)
        for t in range(steps):
            priv = e.priv()[0]
            cur, _ = e.drawn()
            X[t], PH[t] = priv[:, :61], priv[:, 61]
            R[t] = np.c_[obs[:, 2:6], obs[:, -2:]]
            E[t], ST[t], TT[t] = e.expert, stance, step_t
            a = e.expert.copy()
            a[:, 2:] = 0.0
            a += noise * rng.standard_normal(a.shape)
            obs, _, done, _, info = e.step(a)
            ts = info["t"] - 0.02  # the sample's own time
            start, dur = cur["push_start"], cur["push_dur"]
            PU[t] = (cur["push"] != 0) & (ts >= start) & (ts <= start + dur + 1.0)
            stance, step_t = info["stance"].copy(), info["step_t"].copy()
            stance[done] = -1  # obs is a new episode's first state
            FELL[t] = done & (info["fell"] != 0)
            if progress:
                progress(1)
    finally:
        e.close()
    keep = np.ones((steps, envs), dtype=bool)
    for i in range(envs):
        for t in np.nonzero(FELL[:, i])[0]:
            keep[max(0, t + 1 - drop_before_fall):t + 1, i] = False
    Y = np.stack([hindsight_labels(E[:, i], ST[:, i], TT[:, i], LABEL_PHASE) for i in range(envs)], 1)[..., :2]
    # environment-major order: each environment's samples in time order
    out = {k: np.concatenate([A[:, i][keep[:, i]] for i in range(envs)])
           for k, A in (("x", X), ("rest", R), ("y", Y), ("phase", PH), ("stance", ST), ("pushed", PU))}
    out["env"] = np.concatenate([np.full(int(keep[:, i].sum()), i) for i in range(envs)])
    out["falls"] = int(FELL.sum())
    return out


def split(d, holdout=0.2):
    """(train, held-out) indices: the last `holdout` of each environment's samples (in time) held out."""
    tr, ho = [], []
    for i in np.unique(d["env"]):
        idx = np.nonzero(d["env"] == i)[0]
        k = int(round(len(idx) * (1 - holdout)))
        tr.append(idx[:k])
        ho.append(idx[k:])
    return np.concatenate(tr), np.concatenate(ho)
