"""python -m train.bench_env: throughput of libgait's training environment (make bench-env).

Environment planner steps per second through the batch API (train/env.py -> gait_envs_step), with
1 and 2 environments (one C thread each), ALIP's actions driving (a walking workload: episodes end
by falls rarely, so resets do not dominate). Per thread count: --repeats timed blocks of --steps
batch steps; prints the median and the worst block's steps/s, the median and p99 latency of one
batch step, and the CPU seconds per planner step (all threads), beside the load average: the
machine is shared, so steps/s depends on what else runs.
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


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m train.bench_env", description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=100, help="batch steps per timed block")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    p.add_argument("--latent", type=int, default=2)
    p.add_argument("--lib", default=None)
    p.add_argument("--spin-us", type=float, default=None,
                   help="environment threads poll this long for the next action before sleeping "
                        "(default: the library's, 2000; 0 under callgrind, where polling only adds noise)")
    a = p.parse_args(argv)
    from train.env import Envs
    print(f"bench-env: {a.repeats} blocks of {a.steps} batch steps per thread count; "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    for n in a.threads:
        extra = {} if a.spin_us is None else {"wait_spin_us": a.spin_us}
        envs = Envs(n=n, latent=a.latent, lib=a.lib, **extra)
        envs.reset(seed=1)
        for _ in range(10):
            envs.step(envs.expert)
        sps, lat = [], []
        cpu0, wall0 = time.process_time(), time.perf_counter()
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            for _ in range(a.steps):
                t1 = time.perf_counter()
                envs.step(envs.expert)
                lat.append(time.perf_counter() - t1)
            sps.append(n * a.steps / (time.perf_counter() - t0))
        cpu = (time.process_time() - cpu0) / (n * a.steps * a.repeats)
        envs.close()
        lat_ms = np.array(lat) * 1e3
        print(f"  {n} env thread{'s' if n > 1 else ' '}: {np.median(sps):7.1f} planner steps/s median "
              f"(worst block {min(sps):6.1f}); batch step {np.median(lat_ms):6.2f} ms median, "
              f"p99 {np.percentile(lat_ms, 99):6.2f} ms; {cpu * 1e3:5.2f} ms CPU per planner step "
              f"({1.0 / cpu:6.1f} steps/s per core)")
    print(f"  load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
