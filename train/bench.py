"""python -m train bench: torch eager, batch 1, one thread: the baseline `gaitctl bench mlp` prints.

Runs the same networks the C code runs (rebuilt from weights/encoder_nN.h and policy_nN.h, including
the input normalisation and the policy's tanh scale) call by call, as a controller would: encoder,
then the policy on (z, e_vbar, v_d, a_prev). Prints median and p99 per call in microseconds.
"""
import os
import time

import numpy as np

from train.export import REPO, module_from_header


def add_args(p):
    p.add_argument("--latent", type=int, default=2, choices=(2, 4, 8))
    p.add_argument("--iters", type=int, default=100000, help="timed calls (default 100000)")
    p.add_argument("--warmup", type=int, default=2000)
    p.add_argument("--weights", default=os.path.join(REPO, "weights"))
    p.add_argument("--threads", type=int, default=1)


def stats(ns):
    us = np.asarray(ns, dtype=np.float64) / 1e3
    return float(np.median(us)), float(np.percentile(us, 99))


def main(args):
    import torch
    torch.set_num_threads(args.threads)
    n = args.latent
    enc = module_from_header(os.path.join(args.weights, f"encoder_n{n}.h"))
    pol = module_from_header(os.path.join(args.weights, f"policy_n{n}.h"))
    rng = np.random.default_rng(0)
    xs = [torch.from_numpy((enc.in_mean.numpy() + enc.in_std.numpy() * rng.standard_normal(61)).astype(np.float32))[None]
          for _ in range(256)]
    extra = torch.zeros(1, 8)
    t_enc, t_pol, t_all = [], [], []
    clock = time.perf_counter_ns
    with torch.inference_mode():
        for k in range(args.warmup + args.iters):
            x = xs[k & 255]
            t0 = clock()
            z = enc(x)
            t1 = clock()
            a = pol(torch.cat((z, extra), dim=1))
            t2 = clock()
            extra[0, 4:] = a[0]
            if k >= args.warmup:
                t_enc.append(t1 - t0)
                t_pol.append(t2 - t1)
                t_all.append(t2 - t0)
    for name, t in (("encoder", t_enc), ("policy", t_pol), ("encoder+policy", t_all)):
        med, p99 = stats(t)
        print(f"torch {name} median_us={med:.3f} p99_us={p99:.3f} calls={len(t)} threads={torch.get_num_threads()} "
              f"torch={torch.__version__}")
    return 0
