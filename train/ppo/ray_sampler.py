"""PPO's sampler on Ray: the batch of environments split over K actors, each owning a C batch of its slice.

    rs = RaySampler("local", workers=2, n=16, latent=2, lib=..., env_cfg={...})   # Envs' config, rand included
    roll = rs.sample(policy_state, std, T, reset_seed, seed, obs_clip)   # as Sampler.sample, whole batch
    rs.stats                                                             # per worker, the last sample's

Each actor runs train/ppo/sampler.py's Sampler on environments first..first+m-1 of the n (Sampler's
docstring: the slices' rollouts merge into the whole batch's, bit for bit), so the batch depends on the
weights and the seeds only, not on K or on where the actors run. The learner (train/ppo/run.py) stays in
the calling process: it puts the weights in Ray's object store once per iteration (every actor reads the
same object) with their sha256, and gets back the slices' arrays.

A node must run the learner's build: at start each actor hashes the libraries it loads (libgait_env.so
and the libgait_sim.so, libgait.so beside it) and the model file its environments read, and refuses
(BuildMismatch, naming the node, the file and both hashes) when they differ from the learner's; each
rollout checks the weights it received against the learner's hash (WeightsMismatch).

The library path is sent relative to the repository when it lies inside it, and each actor resolves
it against its own copy of train/ (a shared path, or a runtime environment's working_dir: docs/TRAINING.md,
"On a cluster").
"""
import hashlib
import os
import socket
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]


class BuildMismatch(RuntimeError):
    """A worker's libgait or model differs from the learner's."""


class WorkerError(RuntimeError):
    """A worker could not make its environments (past its build's QP workspaces, say)."""


class WeightsMismatch(RuntimeError):
    """The weights a worker received differ from those the learner sent."""


def lib_files(lib):
    """The files a training environment runs: libgait_env.so and the two libraries beside it."""
    lib = Path(lib).resolve()
    return [lib] + [lib.parent / f for f in ("libgait_sim.so", "libgait.so")]


def file_sha(path):
    """sha256 of the file (None where there is none)."""
    if not os.path.isfile(path):
        return None
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def build_hashes(lib, model):
    """{name: sha256} of the libraries and the model file (by base name: paths differ between nodes)."""
    out = {p.name: file_sha(p) for p in lib_files(lib)}
    out["model:" + Path(model).name] = file_sha(model)
    return out


def weights_sha(state):
    """sha256 of a state_dict's tensors (names, dtypes, shapes and bytes, in key order)."""
    h = hashlib.sha256()
    for k in sorted(state):
        t = state[k].detach().cpu().contiguous()
        h.update(f"{k}:{t.dtype}:{tuple(t.shape)};".encode())
        h.update(t.numpy().tobytes())
    return h.hexdigest()


def split(n, k):
    """(first, count) of each of k slices of n environments, as equal as can be (the first ones larger)."""
    q, r = divmod(n, k)
    out, first = [], 0
    for i in range(k):
        m = q + (i < r)
        out.append((first, m))
        first += m
    return out


def rel_lib(lib):
    lib = Path(lib).resolve()
    try:
        return str(lib.relative_to(REPO))
    except ValueError:
        return str(lib)


def with_model(cfg):
    """cfg with its model_path made explicit: the repository's models/digit.xml (the one the library's
    compiled-in default names on the learner's machine; a shipped copy lives elsewhere)."""
    m = cfg.get("model_path")
    m = m.decode() if isinstance(m, bytes) else m
    return dict(cfg, model_path=str(m if m and os.path.isabs(m) else REPO / (m or "models/digit.xml")))


class SamplerWorker:
    """A Ray actor's state: one Sampler on its slice. Made by RaySampler through ray.remote."""

    def __init__(self, index, first, count, total, latent, lib, env_cfg, priv, expected):
        import torch
        torch.set_num_threads(1)
        from train import env as genv
        from train.ppo.sampler import Sampler, make_envs
        self.index, self.node = index, socket.gethostname()
        lib = lib if os.path.isabs(lib) else str(REPO / lib)
        env_cfg = with_model(env_cfg)
        mine = build_hashes(lib, env_cfg["model_path"])
        bad = [k for k in sorted(set(mine) | set(expected)) if mine.get(k) != expected.get(k)]
        # refused in every call rather than in the constructor: Ray passes a method's exception on as
        # itself, a constructor's only as text
        self.refusal, self.failed = None, BuildMismatch
        if bad:
            k = bad[0]
            path = Path(lib).parent / k if k.endswith(".so") else env_cfg["model_path"]
            has = f"has sha256 {mine[k][:12]}" if mine.get(k) else "is missing"
            self.refusal = (f"ray worker {index} on {self.node}: {path} {has}, the learner's sha256 "
                            f"{str(expected.get(k))[:12]}: every node must run the learner's build "
                            "(docs/TRAINING.md, On a cluster)")
            return
        try:
            self.envs = make_envs(genv, count, latent, lib=lib, first=first, **env_cfg)
        except RuntimeError as e:
            self.refusal = f"ray worker {index} on {self.node}: {count} environments: {e}"
            self.failed = WorkerError
            return
        self.sampler = Sampler(self.envs, latent, priv=priv, first=first, total=total)

    def _check(self):
        if self.refusal:
            raise self.failed(self.refusal)

    def hello(self):
        self._check()
        return {"worker": self.index, "node": self.node, "pid": os.getpid(), "envs": self.envs.n,
                "threads": self.envs.threads}

    def set_vx_weights(self, w):
        self._check()
        self.sampler.set_vx_weights(w)

    def set_rand_scale(self, s):
        self._check()
        self.sampler.set_rand_scale(s)

    def reset(self, seed):
        self._check()
        obs = self.sampler.reset(seed)
        return obs, self.sampler.cur_priv

    def sample(self, state, sha, t_sent, std, steps, reset_seed, seed, obs_clip):
        t0, c0 = time.time(), time.process_time()
        self._check()
        if weights_sha(state) != sha:
            raise WeightsMismatch(f"ray worker {self.index} on {self.node}: the weights it received differ from "
                                  "the learner's (sha256)")
        roll = self.sampler.sample(state, std, steps, reset_seed, seed, obs_clip)
        t1, cpu = time.time(), time.process_time() - c0
        # queue_s: from the learner's send to the start here (the object's transfer, the actor's queue);
        # wall clocks of two nodes: meaningful to the clocks' agreement
        roll["stats"] = {"worker": self.index, "node": self.node, "envs": self.envs.n, "sample_s": t1 - t0,
                         "cpu_s": cpu, "queue_s": max(t0 - t_sent, 0.0)}
        return roll


def init_ray(address, cpus=None, ship=False):
    """Connects to the Ray cluster at address ("local": a new instance on this machine, its dashboard off);
    (ray, whether this call connected). A process already connected (ray.init of its own) keeps its
    connection. ship: send the repository (its build's libraries included) to the nodes as the job's
    working_dir."""
    import ray
    if ray.is_initialized():
        return ray, False
    renv = {"env_vars": {"PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1"}}
    if ship:
        # the build is git-ignored, and Ray leaves out what .gitignore names unless told otherwise
        os.environ["RAY_RUNTIME_ENV_IGNORE_GITIGNORE"] = "1"
        renv = {"working_dir": str(REPO), "env_vars": {"OPENBLAS_NUM_THREADS": "1"},
                "excludes": [".git", ".venv", "__pycache__", ".pytest_cache", "/data/", "/out/", "build*/obj/",
                             "build*/gen/", "build*/tests/", "build-san/", "*.a", "*.o", "*.d", "*.npz", "*.mp4",
                             "*.pt", "tb/"]}
    kw = dict(include_dashboard=False, runtime_env=renv, logging_level="WARNING", log_to_driver=True)
    if address != "local":
        ray.init(address=address, **kw)
        return ray, True
    for tries in (1, 2):  # Ray gives a new raylet 30 s to register: once more on a loaded machine
        try:
            ray.init(address="local", num_cpus=cpus, **kw)  # new, whatever RAY_ADDRESS or `ray start` name
            return ray, True
        except Exception as e:
            if "timed out during startup" not in str(e):
                raise
            ray.shutdown()
    raise ConnectionError("a local Ray instance did not start within Ray's 30 s, twice (is the machine overloaded?)")


class RaySampler:
    """Sampler's interface (reset, sample, set_vx_weights, set_rand_scale, close, cur_priv) over K Ray actors."""

    def __init__(self, address, workers, n, latent, lib, env_cfg, priv=False, worker_cpus=1, ship=False):
        from train import env as genv
        if not 1 <= workers <= n:
            raise ValueError(f"--workers {workers}: between 1 and --envs ({n})")
        self.ray, self.connected = init_ray(address, cpus=workers * worker_cpus if address == "local" else None,
                                            ship=ship)
        ray = self.ray
        lib = lib or genv.default_lib()
        expected = build_hashes(lib, with_model(env_cfg)["model_path"])
        Actor = ray.remote(SamplerWorker)
        self.slices = split(n, workers)
        self.actors = [Actor.options(num_cpus=worker_cpus).remote(k, first, m, n, latent, rel_lib(lib), env_cfg,
                                                                    priv, expected)
                       for k, (first, m) in enumerate(self.slices)]
        self.workers = self._get([a.hello.remote() for a in self.actors])
        self.n, self.cur_priv, self.stats = n, None, []

    def _get(self, refs):
        try:
            return self.ray.get(refs)
        except (BuildMismatch, WeightsMismatch, WorkerError) as e:  # Ray's task error, an instance of its cause too
            c = getattr(e, "cause", e)  # the worker's own exception, without Ray's traceback text
            raise type(c)(str(c)) from None

    def set_vx_weights(self, w):
        w = np.asarray(w, dtype=np.float64)
        self._get([a.set_vx_weights.remote(w) for a in self.actors])

    def set_rand_scale(self, s):
        """The randomisation's scale on every worker's environments, for the episodes they start from now on."""
        self._get([a.set_rand_scale.remote(float(s)) for a in self.actors])

    def reset(self, seed):
        out = self._get([a.reset.remote(seed) for a in self.actors])
        self.cur_priv = None if out[0][1] is None else np.concatenate([p for _, p in out])
        return np.concatenate([o for o, _ in out])

    def sample(self, policy_state, std, steps, reset_seed, seed, obs_clip):
        from train.ppo.sampler import merge
        ray = self.ray
        state = {k: v.detach().clone() for k, v in policy_state.items()}
        t_sent = time.time()
        ref = ray.put(state)  # one object, read by every actor
        sha = weights_sha(state)
        refs = [a.sample.remote(ref, sha, t_sent, std, steps, reset_seed, seed, obs_clip) for a in self.actors]
        # each slice's arrival: the round trip per worker, and how long it then waited for the last one
        pending, arrived = {r: k for k, r in enumerate(refs)}, [0.0] * len(refs)
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for r in done:
                arrived[pending.pop(r)] = time.time()
        rolls = self._get(refs)
        last = max(arrived)
        self.stats = [dict(r.pop("stats"), rtt_s=a - t_sent, idle_s=last - a) for r, a in zip(rolls, arrived)]
        return merge(rolls)

    def close(self):
        for a in self.actors:
            self.ray.kill(a)
        self.actors = []
        if self.connected:
            self.ray.shutdown()
            self.connected = False

