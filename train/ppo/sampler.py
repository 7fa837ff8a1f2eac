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
and roll["episodes"]: per finished episode its return, length, fell, and the C counters (target
clamps, retarget limits, ticks, QP iterations); and roll["draws"]: with the environment's per-episode
randomisation, what each finished episode drew (train/env.py draw_rows, in the episodes' order), else [].
"""
import numpy as np

from train.ppo.learner import clip_action


class Sampler:
    def __init__(self, envs, latent, priv=False):
        import torch
        from train import nets
        self.torch, self.envs, self.priv = torch, envs, bool(priv)
        self.pol = nets.Policy(latent)
        self.bound = np.array(envs.cfg.action_bound[:], dtype=np.float64)
        self.obs = self.cur_priv = None
        self.ep_ret, self.ep_len = np.zeros(envs.n), np.zeros(envs.n, dtype=np.int64)
        from train import env as genv
        self.rand = genv.randomised(envs.cfg)

    def reset(self, seed):
        self.obs = self.envs.reset(seed)
        self.cur_priv = self.envs.priv()[0] if self.priv else None
        self.ep_ret[:], self.ep_len[:] = 0, 0
        return self.obs

    def sample(self, policy_state, std, steps, reset_seed, seed, obs_clip):
        """reset(reset_seed), then rollout(...): a pure function of the weights and the two seeds (what
        train/ppo/run.py draws each iteration with, and what a sampler in another process is asked for)."""
        self.reset(reset_seed)
        return self.rollout(policy_state, std, steps, seed, obs_clip)

    def rollout(self, policy_state, std, steps, seed, obs_clip):
        torch = self.torch
        self.pol.load_state_dict(policy_state)
        std = np.asarray(std, dtype=np.float64)
        rng = np.random.default_rng(seed)
        T, n, d = steps, self.envs.n, self.obs.shape[1]
        z = lambda *s, dt=np.float64: np.zeros((T, n) + s, dtype=dt)
        r = {"obs": z(d), "next_obs": z(d), "mu": z(4), "act": z(4), "side": z(4, dt=np.int8), "rew": z(),
             "done": z(dt=bool), "term": z(dt=bool), "fell": z(dt=bool), "cmd": z(2), "vbar": z(2), "r_terms": z(3)}
        if self.priv:
            r["priv"], r["next_priv"] = z(self.cur_priv.shape[1]), z(self.cur_priv.shape[1])
        eps = {k: [] for k in ("ret", "len", "fell", "target_clamps", "retarget_limits", "ticks", "qp_iters")}
        draws = []
        for t in range(T):
            with torch.no_grad():
                mu = self.pol(torch.as_tensor(self.obs, dtype=torch.float32), clip=obs_clip).numpy().astype(np.float64)
            a = mu + std * rng.standard_normal(mu.shape)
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
                self.ep_ret[i], self.ep_len[i] = 0, 0
            self.obs = obs
        r["episodes"] = {k: np.asarray(v) for k, v in eps.items()}
        r["draws"] = draws
        return r
