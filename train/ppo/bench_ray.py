"""python -m train.ppo.bench_ray: PPO's sampler in process against Ray (make bench-ray), and the learner's update.

One run, one machine, the same batch in every configuration (--envs environments, --steps planner steps
each per rollout, a fixed random policy under PPO's exploration noise, the same seeds: the batches are
equal, train/ppo/sampler.py):
  in process    Sampler on one C batch of --envs environments, --threads C threads
  ray K         RaySampler on a local Ray instance, K actors (each --envs / K environments on
                --threads / K threads)
Per configuration --repeats timed rollouts: samples per second (median, worst), the rollout's time
(median, p99, max) and its ratio to the in-process one (the overhead ratio), and for Ray each worker's
own sampling throughput and its overhead (round trip less its sampling: the weights' and the arrays'
transfer, queueing). Then the learner's time per update (GAE, the clipped-surrogate epochs, the
normaliser) on batches of --learn-batch samples with the recipes' --epochs and --minibatch (median, p99,
max). The machine is shared: the load average before and after is printed, and the numbers hold for
that load.
"""
import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pathlib import Path  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def stats(xs):
    xs = np.asarray(xs, dtype=np.float64)
    return float(np.median(xs)), float(np.percentile(xs, 99)), float(xs.max())


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m train.ppo.bench_ray", description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, default=2, help="environments in the batch (default 2)")
    p.add_argument("--threads", type=int, default=2, help="C threads in all (default 2: this machine's cores)")
    p.add_argument("--steps", type=int, default=64, help="planner steps per environment per rollout")
    p.add_argument("--repeats", type=int, default=5, help="timed rollouts per configuration")
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="Ray actor counts (default 1 2)")
    p.add_argument("--learn-batch", type=int, nargs="+", default=[8192], help="samples per update (default 8192)")
    p.add_argument("--epochs", type=int, default=8)
    p.add_argument("--minibatch", type=int, default=1024)
    p.add_argument("--std", type=float, default=0.05)
    p.add_argument("--latent", type=int, default=2)
    p.add_argument("--lib", default=None)
    a = p.parse_args(argv)
    if a.envs < 1 or a.threads < 1 or a.steps < 1 or a.repeats < 1 or any(k < 1 or k > a.envs for k in a.workers):
        p.error("--envs, --threads, --steps, --repeats >= 1 and --workers 1..--envs")
    import torch
    torch.set_num_threads(1)
    torch.manual_seed(0)
    from train import env as genv
    from train import nets
    from train.ppo.learner import Learner, RunningNorm, make_critic
    from train.ppo.ray_sampler import RaySampler
    from train.ppo.sampler import Sampler, make_envs
    lib = a.lib or genv.default_lib()
    pol = nets.Policy(a.latent)
    state, std, M = pol.state_dict(), [a.std] * 4, a.envs * a.steps
    print(f"bench-ray: {a.repeats} rollouts of {a.envs} environments x {a.steps} planner steps ({M} samples) per "
          f"configuration, {a.threads} C threads in all; load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")

    # every configuration alive at once and the rollouts interleaved (in process, ray 1, ray 2, in process,
    # ...), so a change in the machine's load falls on all of them alike
    import ray
    ray.init(num_cpus=sum(k * max(1, a.threads // k) for k in a.workers), include_dashboard=False,
             logging_level="WARNING", runtime_env={"env_vars": {"PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1"}})
    confs = [("in process", Sampler(make_envs(genv, a.envs, a.latent, lib=lib, threads=a.threads), a.latent))]
    for k in a.workers:
        confs.append((f"ray {k} worker{'s' if k > 1 else ''}",
                      RaySampler("local", k, a.envs, a.latent, lib, {"threads": max(1, a.threads // k)},
                                 worker_cpus=max(1, a.threads // k))))
    times = {c: [] for c, _ in confs}
    cpus = {c: [] for c, _ in confs}
    per_worker = {c: [] for c, _ in confs}
    rolls = {c: [] for c, _ in confs}
    for _, s in confs:
        s.sample(state, std, 4, 1, [0, 0], 10.0)  # warm: the first rollout pays for loading and threads
    for r in range(a.repeats):
        for c, s in confs:
            t0, c0 = time.perf_counter(), time.process_time()
            roll = s.sample(state, std, a.steps, 100 + r, [0, r], 10.0)
            times[c].append(time.perf_counter() - t0)
            cpus[c].append(time.process_time() - c0)  # in process: the sampling's; with Ray: the driver's
            per_worker[c].append(getattr(s, "stats", None))
            rolls[c].append(roll)
    ref = rolls["in process"]
    t_in = stats(times["in process"])[0]
    for c, s in confs:
        # the same batches as in process, or the comparison means nothing
        assert all(np.array_equal(x["obs"], y["obs"]) and np.array_equal(x["act"], y["act"])
                   for x, y in zip(ref, rolls[c])), f"{c}: another batch than in process"
        med, p99, mx = stats(times[c])
        sps = M / np.asarray(times[c])
        print(f"  {c:<13} {np.median(sps):7.1f} samples/s median (worst {sps.min():6.1f}); rollout {med:6.3f} s "
              f"median, p99 {p99:6.3f}, max {mx:6.3f}; ratio to in process {med / t_in:4.2f}")
        if c == "in process":
            print(f"    {np.median(cpus[c]) / M * 1e3:6.2f} ms CPU per sample (median; all threads)")
        else:
            pw = per_worker[c]
            own = [w["envs"] * a.steps / w["sample_s"] for st in pw for w in st]
            cpu = [w["cpu_s"] / (w["envs"] * a.steps) for st in pw for w in st]
            ovh = [w["rtt_s"] - w["sample_s"] for st in pw for w in st]
            om, op, ox = stats(ovh)
            print(f"    per worker: {np.median(own):7.1f} samples/s of its own sampling, {np.median(cpu) * 1e3:6.2f} ms CPU "
                  f"per sample (medians); overhead {om * 1e3:6.1f} ms median, p99 {op * 1e3:6.1f}, max {ox * 1e3:6.1f}; "
                  f"the driver's CPU {np.median(cpus[c]) * 1e3:6.1f} ms per rollout")
        s.close()
    ray.shutdown()
    # the learner on batches of the recipes' size, made of the last rollout's samples
    roll = ref[-1]
    for B in a.learn_batch:
        reps = -(-B // M)
        big = {k: np.concatenate([v] * reps, axis=1)[:, :max(1, B // a.steps)] for k, v in roll.items()
               if k != "episodes"}
        B = big["rew"].size
        critic = make_critic(torch, a.latent + nets.POLICY_EXTRA)
        L = Learner(torch, pol, critic, torch.optim.Adam(pol.net.parameters(), lr=1e-5),
                    torch.optim.Adam(critic.parameters(), lr=3e-5), std, 10.0, norm=RunningNorm(a.latent + nets.POLICY_EXTRA))
        times, cpu = [], []
        for r in range(a.repeats + 1):
            t0, c0 = time.perf_counter(), time.process_time()
            adv, ret, _ = L.advantages(big, 0.99, 0.95)
            L.update(big, adv, ret, a.epochs, a.minibatch, 0.2, seed=r)
            L.observe(big)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        med, p99, mx = stats(times[1:])
        print(f"  learner: {B} samples, {a.epochs} epochs of minibatch {a.minibatch}: {med:6.3f} s per update median, "
              f"p99 {p99:6.3f}, max {mx:6.3f} ({med / B * 1e6:5.1f} us per sample); {np.median(cpu[1:]):6.3f} s CPU "
              f"(median, one thread)")
    print(f"  load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
