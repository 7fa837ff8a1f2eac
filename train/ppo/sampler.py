"""PPO's sampler: rollouts of a policy in a batch of libgait environments, returned as arrays.

A Sampler owns one C batch environment (train/env.py's Envs) and the state that carries from one
rollout to the next (the current observations, the returns of the episodes in progress). A rollout is
a function of that state, the policy's weights (a nets.Policy state_dict, normalisation and action
scale included) and a seed: nothing else is read, so a sampler in another process, fed the same
weights and seed, returns the same arrays.

    s = Sampler(envs, latent=2)
    roll = s.sample(policy_state, std=[...], steps=T, reset_seed=r, seed=[run_seed, iteration], obs_clip=10)
    (sample = reset(r), then rollout(...); rollout alone continues the episodes in progress)

roll holds (T, n, ...) arrays:
  obs       the observations the actions were taken at
  next_obs  the observation each step led to: the next one, or where the step ended an episode its own
            final observation (so the last step and truncations have a state to bootstrap from)
  mu        the policy's mean action; act the applied action (the Gaussian sample clipped to the
            environment's action_bound); side +1 / -1 where the sample was at or past the upper / lower
            bound, 0 inside
  rew, done (fall or truncation), term (fall), cmd, vbar, r_terms (r_v, r_L, r_a), fell
  priv, next_priv (only with priv=True): the critic's privileged state of obs and next_obs
and roll["episodes"]: per finished episode its return, length, fell, the C counters (target
clamps, retarget limits, ticks, QP iterations), the step it ended at (t) and its environment (env); and
roll["draws"]: with the environment's per-episode randomisation, what each finished episode drew
(train/env.py draw_rows, in the episodes' order), else [].

A batch may be a slice of a larger one (first, total: environments first..first+n-1 of total, each
sampler in its own process, train/ppo/ray_sampler.py): every environment then draws what it would in
the whole batch, so merge() of the slices' rollouts equals the whole batch's, array for array:
  - episode seeds and worlds by the environment's index in the whole batch (gait_envs_reset_slice,
    world.seed + first: make_envs), and with them each episode's randomisation draws;
  - the action noise: step t's (total, 4) draws of one generator, each slice taking its columns;
  - the policy's mean on blocks of BLOCK rows, each row at its whole-batch position (index mod BLOCK),
    the rest zeros: a row's float result depends on the shape of the matrix product it is part of and
    its place there, so every row is computed in the same product whatever the split.
"""
import ctypes as C

import numpy as np

from train.ppo.learner import clip_action

BLOCK = 8
EPISODE_KEYS = ("ret", "len", "fell", "target_clamps", "retarget_limits", "ticks", "qp_iters", "t", "env")


def make_envs(genv, n, latent, lib=None, first=0, **cfg):
    """The C batch of environments first..first+n-1 of a larger batch (genv: train/env.py): their worlds
    seeded as that batch's would be (world.seed + index)."""
    if first:  # cfg's world: a World, fields over the default one (a dict) or none
        w = genv.World.from_buffer_copy(genv.config(lib, **({"world": cfg["world"]} if "world" in cfg else {})).world)
        w.seed += first
        cfg = dict(cfg, world=w)
    return genv.Envs(n=n, latent=latent, lib=lib, **cfg)


def reset_slice(envs, seed, first, total):
    """Resets the batch as environments first.. of `total` (gait_envs_reset_slice): (n, obs_dim) observations."""
    L = envs.L
    if not getattr(L, "_slice_bound", False):
        D = C.POINTER(C.c_double)
        L.gait_envs_reset_slice.argtypes = [C.c_void_p, C.c_uint64, C.c_int, C.c_int, D, D]
        L._slice_bound = True
    obs = np.zeros((envs.n, envs.obs_dim))
    rc = L.gait_envs_reset_slice(envs.h, C.c_uint64(int(seed)), int(first), int(total),
                                 obs.ctypes.data_as(C.POINTER(C.c_double)), None)
    if rc:
        raise RuntimeError(f"gait_envs_reset_slice: {L.gait_strerror(rc).decode()}")
    return obs


def merge(rolls):
    """The rollout of the whole batch from its slices' (in the order of their environments): arrays joined
    along the environment axis, episodes in the order the whole batch finishes them (by step, then
    environment), and their draws in the same order."""
    if len(rolls) == 1:
        return rolls[0]
    out = {k: np.concatenate([r[k] for r in rolls], axis=1) for k in rolls[0] if k not in ("episodes", "draws")}
    eps = {k: np.concatenate([r["episodes"][k] for r in rolls]) for k in EPISODE_KEYS}
    order = np.lexsort((eps["env"], eps["t"]))
    out["episodes"] = {k: v[order] for k, v in eps.items()}
    draws = [d for r in rolls for d in r["draws"]]  # each slice's: one per episode, in its episodes' order
    out["draws"] = [draws[k] for k in order] if draws else []
    return out


class Sampler:
    def __init__(self, envs, latent, priv=False, first=0, total=None):
        import torch
        from train import nets
        self.torch, self.envs, self.priv = torch, envs, bool(priv)
        self.first, self.total = int(first), int(total or envs.n)
        if not (0 <= self.first and self.first + envs.n <= self.total):
            raise ValueError(f"environments {first}..{first + envs.n - 1} are not in a batch of {self.total}")
        self.pol = nets.Policy(latent, layout=getattr(envs, "layout", "paper"))
        self.bound = np.array(envs.cfg.action_bound[:], dtype=np.float64)
        self.obs = self.cur_priv = None
        self.ep_ret, self.ep_len = np.zeros(envs.n), np.zeros(envs.n, dtype=np.int64)
        from train import env as genv
        self.rand = genv.randomised(envs.cfg)

    def set_vx_weights(self, w):
        self.envs.set_vx_weights(w)

    def set_rand_scale(self, s):
        self.envs.set_rand_scale(s)

    def close(self):
        self.envs.close()

    def reset(self, seed):
        self.obs = reset_slice(self.envs, seed, self.first, self.total)
        self.cur_priv = self.envs.priv()[0] if self.priv else None
        self.ep_ret[:], self.ep_len[:] = 0, 0
        return self.obs

    def sample(self, policy_state, std, steps, reset_seed, seed, obs_clip):
        """reset(reset_seed), then rollout(...): a pure function of the weights and the two seeds (what
        train/ppo/run.py draws each iteration with, and what a sampler in another process is asked for)."""
        self.reset(reset_seed)
        return self.rollout(policy_state, std, steps, seed, obs_clip)

    def mean(self, obs, obs_clip):
        """The policy's mean action for each row of obs, computed in blocks of BLOCK rows at the rows'
        whole-batch positions (the module docstring)."""
        torch = self.torch
        n, d = obs.shape
        off = self.first % BLOCK
        x = np.zeros((-(-(off + n) // BLOCK) * BLOCK, d), dtype=np.float32)
        x[off:off + n] = obs
        x = torch.from_numpy(x)
        with torch.no_grad():
            mu = torch.cat([self.pol(x[i:i + BLOCK], clip=obs_clip) for i in range(0, len(x), BLOCK)])
        return mu.numpy()[off:off + n].astype(np.float64)

    def rollout(self, policy_state, std, steps, seed, obs_clip):
        self.pol.load_state_dict(policy_state)
        std = np.asarray(std, dtype=np.float64)
        # the whole batch's noise, step by step from one generator; this slice's columns
        noise = np.random.default_rng(seed).standard_normal((steps, self.total, 4))[:, self.first:self.first + self.envs.n]
        T, n, d = steps, self.envs.n, self.obs.shape[1]
        z = lambda *s, dt=np.float64: np.zeros((T, n) + s, dtype=dt)
        r = {"obs": z(d), "next_obs": z(d), "mu": z(4), "act": z(4), "side": z(4, dt=np.int8), "rew": z(),
             "done": z(dt=bool), "term": z(dt=bool), "fell": z(dt=bool), "cmd": z(2), "vbar": z(2), "r_terms": z(3)}
        if self.priv:
            r["priv"], r["next_priv"] = z(self.cur_priv.shape[1]), z(self.cur_priv.shape[1])
        eps = {k: [] for k in EPISODE_KEYS}
        draws = []
        for t in range(T):
            mu = self.mean(self.obs, obs_clip)
            a = mu + std * noise[t]
            act, side = clip_action(a, self.bound)  # the environment applies the same clip; stored: what it applied
            r["obs"][t], r["mu"][t], r["act"][t], r["side"][t] = self.obs, mu, act, side
            if self.priv:
                r["priv"][t] = self.cur_priv
            obs, rew, done, fin, info = self.envs.step(act)
            nxt = np.where(done[:, None], fin, obs)
            r["next_obs"][t] = nxt
            if self.priv:
                p, fp = self.envs.priv()
                r["next_priv"][t] = np.where(done[:, None], fp, p)
                self.cur_priv = p
            fell = info["fell"] != 0
            r["rew"][t], r["done"][t], r["term"][t], r["fell"][t] = rew, done, done & fell, fell
            r["cmd"][t], r["vbar"][t] = info["cmd"], info["vbar"]
            r["r_terms"][t] = np.stack([info["r_v"], info["r_L"], info["r_a"]], 1)
            self.ep_ret += rew
            self.ep_len += 1
            if self.rand and done.any():
                from train import env as genv
                draws += genv.draw_rows(self.envs.drawn()[1], np.nonzero(done)[0])
            for i in np.nonzero(done)[0]:
                eps["ret"].append(float(self.ep_ret[i]))
                eps["len"].append(int(self.ep_len[i]))
                eps["fell"].append(int(fell[i]))
                for k in ("target_clamps", "retarget_limits", "ticks", "qp_iters"):
                    eps[k].append(int(info[k][i]))
                eps["t"].append(t)
                eps["env"].append(self.first + int(i))
                self.ep_ret[i], self.ep_len[i] = 0, 0
            self.obs = obs
        r["episodes"] = {k: np.asarray(v, dtype=np.float64 if k == "ret" else np.int64) for k, v in eps.items()}
        r["draws"] = draws
        return r
