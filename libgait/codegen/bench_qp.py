#!/usr/bin/env python3
"""Side-by-side baseline for `gaitctl bench tick`: the controller's recorded QPs solved through
OSQP's Python interface with the same settings as the generated solver (gen_tsc_qp.SETTINGS),
updated and warm-started tick by tick, one solver per contact state's pattern. Times each update + solve; prints median and p99.

usage: bench_qp.py FILE   (FILE written by gaitctl bench tick)
"""
import os
import sys
import time

import numpy as np
import scipy.sparse as sp
import osqp

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from gen_tsc_qp import SETTINGS  # noqa: E402


def main():
    path = sys.argv[1]
    raw = open(path, "rb").read()
    npat, count, stride = (int(v) for v in np.frombuffer(raw, np.int32, 3))
    off = 12

    def ints(k):
        nonlocal off
        a = np.frombuffer(raw, np.int32, k, off)
        off += 4 * k
        return a
    pats = []
    for _ in range(npat):
        n, m, pnnz, annz = (int(v) for v in ints(4))
        pats.append((n, m, pnnz, annz, ints(n + 1), ints(pnnz), ints(n + 1), ints(annz)))
    data = np.frombuffer(raw, np.float64, stride * count, off).reshape(count, stride)

    def split(row):
        n, m, pnnz, annz = pats[int(row[0])][:4]
        row = row[1:]
        Px = row[:pnnz]; q = row[pnnz:pnnz + n]; Ax = row[pnnz + n:pnnz + n + annz]
        l = row[pnnz + n + annz:pnnz + n + annz + m]; u = row[pnnz + n + annz + m:pnnz + n + annz + 2 * m]
        return Px, q, Ax, l, u
    # one solver per contact state, warm-started from its own last QP (as the C replay); the first
    # QP of each is its setup, not timed
    solvers = {}
    times, iters = [], []
    for k in range(count):
        pat = int(data[k, 0])
        Px, q, Ax, l, u = split(data[k])
        if pat not in solvers:
            n, m, pnnz, annz, P_p, P_i, A_p, A_i = pats[pat]
            s = osqp.OSQP()
            s.setup(sp.csc_matrix((Px, P_i, P_p), shape=(n, n)), q, sp.csc_matrix((Ax, A_i, A_p), shape=(m, n)),
                    l, u, **SETTINGS)
            s.solve()
            solvers[pat] = s
            continue
        s = solvers[pat]
        t0 = time.thread_time()   # this thread's CPU time, like the C figures
        s.update(Px=Px, Ax=Ax, q=q, l=l, u=u)
        r = s.solve()
        times.append(time.thread_time() - t0)
        iters.append(r.info.iter)
    t = np.array(times) * 1e6
    it = np.array(iters)
    print(f"  {'QP update + solve, OSQP Python ' + osqp.__version__:<44} median {np.median(t):7.1f} us  "
          f"p99 {np.percentile(t, 99):7.1f} us  cpu  iterations median {np.median(it):.0f} p99 {np.percentile(it, 99):.0f}  "
          f"({len(t)} QPs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
