"""python -m train.bench_env: throughput of libgait's training environment (make bench-env).

Environment planner steps per second through the batch API (train/env.py -> gait_envs_step), ALIP's
actions driving (a walking workload: episodes end by falls rarely, so resets do not dominate). Each
configuration is a number of environments and a number of threads (the caller's included; 0: one
per CPU, at most the environments): 1 environment on 1 thread is what a loop over single
environments gives, the baseline beside the batches. Per configuration: --repeats timed blocks of
about --steps planner steps; prints the median and the worst block's steps/s, the median and p99
latency of one batch step, the CPU seconds per planner step (all threads, polling included), and
the share of the machine's CPU time that was idle or stolen by the host during the blocks (from
/proc/stat): the machine is shared, so steps/s depends on what else runs. Each line also gives the
OSQP iterations per controller tick: --noise adds Gaussian noise of PPO's exploration to ALIP's
actions, which is what training costs (a swing-foot target that jumps every 20 ms asks for large
accelerations, and the QP takes several times as many iterations as under ALIP's smooth actions).
"""
import argparse
import os
import sys
import time

# The environments run in C threads; an idle OpenBLAS pool only competes with them for the cores
# (set before numpy loads OpenBLAS; an explicit setting in the environment wins).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def cpu_times():
    """The machine's aggregate CPU times (/proc/stat's first line; None where there is none)."""
    try:
        with open("/proc/stat") as f:
            return [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None


def parse_config(s):
    envs, _, threads = s.partition(":")
    try:
        e, t = int(envs), int(threads) if threads else 0
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r}: expected ENVS or ENVS:THREADS") from None
    if not 1 <= e <= 8 or t < 0:
        raise argparse.ArgumentTypeError(f"{s!r}: 1..8 environments (the TSC's QP workspaces), threads >= 0")
    return e, t


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m train.bench_env", description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=400, help="planner steps per timed block (all environments)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--configs", type=parse_config, nargs="+", default=[(1, 1), (2, 0), (4, 0), (8, 0)],
                   metavar="ENVS[:THREADS]",
                   help="environments and threads per run (threads 0 or left out: one per CPU, at most "
                        "the environments); default 1:1 2 4 8")
    p.add_argument("--latent", type=int, default=2)
    p.add_argument("--lib", default=None)
    p.add_argument("--spin-us", type=float, default=None,
                   help="pool threads poll this long for the next batch before sleeping (default: the "
                        "library's, 2000; 0 under callgrind, where polling only adds noise)")
    p.add_argument("--noise", type=float, nargs="+", default=None, metavar="STD",
                   help="Gaussian noise on ALIP's actions, one std or four (p_x p_y o_x o_y; PPO's --std); "
                        "default none")
    a = p.parse_args(argv)
    if a.noise is not None and (len(a.noise) not in (1, 4) or min(a.noise) < 0):
        p.error("--noise takes one or four standard deviations >= 0")
    noise = np.zeros(4) if a.noise is None else np.array(a.noise * 4 if len(a.noise) == 1 else a.noise)
    rng = np.random.default_rng(0)
    from train.env import Envs
    what = "ALIP's actions" if a.noise is None else f"ALIP's actions + noise of std {noise.tolist()}"
    print(f"bench-env: {a.repeats} blocks of about {a.steps} planner steps per configuration, {what}; "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    for n, threads in a.configs:
        extra = {"threads": threads}
        if a.spin_us is not None:
            extra["wait_spin_us"] = a.spin_us
        envs = Envs(n=n, latent=a.latent, lib=a.lib, **extra)
        envs.reset(seed=1)
        def act():
            return envs.expert + noise * rng.standard_normal((n, 4)) if a.noise is not None else envs.expert
        for _ in range(max(1, 10 // n)):
            info = envs.step(act())[4]
        batches = max(1, a.steps // n)
        sps, lat = [], []
        # QP iterations and ticks in the timed blocks, from the episodes' running counts
        last = np.stack([info["ticks"], info["qp_iters"]], 1)
        ticks = iters = 0
        st0, cpu0 = cpu_times(), time.process_time()
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            for _ in range(batches):
                t1 = time.perf_counter()
                info = envs.step(act())[4]
                lat.append(time.perf_counter() - t1)
                cur = np.stack([info["ticks"], info["qp_iters"]], 1)
                d = np.where((cur[:, :1] >= last[:, :1]), cur - last, cur)  # a new episode counts from 0
                ticks, iters, last = ticks + d[:, 0].sum(), iters + d[:, 1].sum(), cur
            sps.append(n * batches / (time.perf_counter() - t0))
        cpu = (time.process_time() - cpu0) / (n * batches * a.repeats)
        st1 = cpu_times()
        used = envs.threads
        envs.close()
        machine = ""
        if st0 and st1 and len(st0) >= 8:
            d = [y - x for x, y in zip(st0, st1)]
            tot = sum(d[:8]) or 1
            machine = f"; machine idle {100 * d[3] / tot:4.1f} %, stolen {100 * d[7] / tot:4.1f} %"
        lat_ms = np.array(lat) * 1e3
        label = f"{n} env{'s' if n > 1 else ' '} on {used} thread{'s' if used > 1 else ' '}"
        print(f"  {label}: {np.median(sps):7.1f} planner steps/s median (worst block {min(sps):6.1f}); "
              f"batch step {np.median(lat_ms):6.2f} ms median, p99 {np.percentile(lat_ms, 99):6.2f} ms; "
              f"{cpu * 1e3:5.2f} ms CPU per planner step; {iters / max(ticks, 1):5.1f} QP iterations per tick"
              f"{machine}")
    print(f"  load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
