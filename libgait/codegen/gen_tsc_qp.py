#!/usr/bin/env python3
"""Generate the task-space controller's QP solver with OSQP's code generation.

The QP has one fixed sparsity pattern (see libgait/src/tsc.h for the layout of variables and rows).
This script builds that pattern from Digit's joint layout (libgait/include/gait/layout.h), sets up
OSQP with pattern-shaped data and the solver settings the controller uses, and writes
  OUT/osqp/...                 OSQP's C sources (from the wheel, not committed)
  OUT/osqp/tscK_workspace.[ch] K independent workspaces (prefix tscK_), sharing those sources
  OUT/tsc_pattern.h            the CSC pattern (P upper triangle, A) and the settings, for tsc.cpp
  OUT/tsc_workspaces.h         a table of the K solvers

usage: gen_tsc_qp.py OUTDIR [--workspaces K]
"""
import argparse
import os
import sys

import numpy as np
import scipy.sparse as sp
import osqp

# --- layout (mirrors gait/layout.h and tsc.h) ---
NV = 30
NPT = 8                      # sole points: left-sole-0..3, right-sole-0..3
NF = 3 * NPT
NX = NV + NF                 # decision variables: qdd (30), scaled forces (24)
BASE = list(range(6))
LEG = [list(range(6, 14)), list(range(18, 26))]     # left, right leg dofs (8 joints each)
ARM = [list(range(14, 18)), list(range(26, 30))]

ROW_DYN, N_DYN = 0, 6        # floating-base rows of the dynamics
ROW_EQ, N_EQ = 6, 4          # passive joints (2 per leg: shin lock, tarsus coupling)
ROW_FOOT, N_FOOT = 10, 12    # 6-D acceleration of each sole (left 10..15, right 16..21)
ROW_FRIC, N_FRIC = 22, 32    # 4 pyramid rows per point
ROW_FBOX, N_FBOX = 54, 24    # bounds on every force component (all 0 on a swing foot)
ROW_TAU, N_TAU = 78, 20      # motor torques, Digit's motor order
NC = ROW_TAU + N_TAU


def fcols(foot):
    return [NV + 3 * k + c for k in range(4 * foot, 4 * foot + 4) for c in range(3)]


def a_mask():
    A = np.zeros((NC, NX), bool)
    A[ROW_DYN:ROW_DYN + N_DYN, :] = True
    for leg in range(2):
        for r in range(2):
            A[ROW_EQ + 2 * leg + r, LEG[leg]] = True
        rows = slice(ROW_FOOT + 6 * leg, ROW_FOOT + 6 * leg + 6)
        A[rows, BASE + LEG[leg]] = True
    for k in range(NPT):
        for r in range(4):
            A[ROW_FRIC + 4 * k + r, NV + 3 * k + (0 if r < 2 else 1)] = True
            A[ROW_FRIC + 4 * k + r, NV + 3 * k + 2] = True
    for i in range(NF):
        A[ROW_FBOX + i, NV + i] = True
    # motors 0-5 left leg, 6-11 right leg, 12-15 left arm, 16-19 right arm
    for mtr in range(N_TAU):
        row = ROW_TAU + mtr
        if mtr < 12:
            leg = mtr // 6
            A[row, BASE + LEG[leg] + fcols(leg)] = True
        else:
            arm = (mtr - 12) // 4
            A[row, BASE + ARM[arm]] = True
    return A


def p_mask():
    P = np.zeros((NX, NX), bool)
    for leg in range(2):           # base and swing-foot tasks: (base + leg) blocks
        idx = BASE + LEG[leg]
        P[np.ix_(idx, idx)] = True
    P[np.arange(NX), np.arange(NX)] = True
    return np.triu(P)


# rho = 0.1 adapted every 25 iterations, alpha = 1.6, residuals checked every 2nd iteration. A fixed
# rho = 0.5, alpha = 1.4, checks every 4th (commit c285372) cut the mean iterations while walking at
# 0.5-0.8 m/s from 14 to 8, but at 1.2 m/s the QPs then ran to max_iter (mean 87 iterations, 172
# fallback ticks in 2 s) and ALIP fell at 1.2 m/s and on the tracking profile, which it walks with
# these settings (0 fallbacks); so it was reverted. Dropping the fx/fy bound rows of the swing foot
# (the pyramid and fz = 0 imply them) was measured too and rejected: some QPs then ran to max_iter.
SETTINGS = dict(eps_abs=1e-3, eps_rel=1e-3, max_iter=200, check_termination=2, warm_starting=True,
                polishing=False, scaling=0, adaptive_rho=True, adaptive_rho_interval=25, rho=0.1,
                alpha=1.6, verbose=False)


def pattern_data(mask, rng, psd=False):
    """CSC matrix with the mask's pattern and nonzero values (OSQP must keep every entry)."""
    if psd:
        n = mask.shape[0]   # diagonally dominant: positive definite
        vals = (rng.uniform(0.005, 0.01, mask.shape) + np.eye(n) * n) * mask
    else:
        vals = rng.uniform(0.5, 1.5, mask.shape) * mask
    M = sp.csc_matrix(vals)
    assert M.nnz == mask.sum()
    return M


def c_array(name, ctype, arr):
    body = ", ".join(str(int(v)) for v in arr)
    return f"static const {ctype} {name}[{len(arr)}] = {{{body}}};\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("outdir")
    ap.add_argument("--workspaces", type=int, default=8)
    args = ap.parse_args()
    out = os.path.abspath(args.outdir)
    gen = os.path.join(out, "osqp")  # rewritten in place: make keeps its objects there
    rng = np.random.default_rng(1)
    P = pattern_data(p_mask(), rng, psd=True)
    A = pattern_data(a_mask(), rng)
    q = np.zeros(NX)
    lo = -np.ones(NC)
    hi = np.ones(NC)
    solver = osqp.OSQP()
    solver.setup(P, q, A, lo, hi, **SETTINGS)
    for k in range(args.workspaces):
        solver.codegen(gen, prefix=f"tsc{k}_", parameters="matrices", extension_name=None,
                       force_rewrite=True, include_codegen_src=(k == 0))
    # the example main is not ours to build
    for f in ("emosqp.c", "Makefile"):
        p = os.path.join(gen, f)
        if os.path.exists(p):
            os.remove(p)
    with open(os.path.join(out, "tsc_pattern.h"), "w") as f:
        f.write("/* Generated by libgait/codegen/gen_tsc_qp.py: the TSC QP's fixed sparsity pattern. */\n")
        f.write("#ifndef GAIT_TSC_PATTERN_H\n#define GAIT_TSC_PATTERN_H\n")
        f.write(f"#define TSC_QP_N {NX}\n#define TSC_QP_M {NC}\n#define TSC_QP_P_NNZ {P.nnz}\n"
                f"#define TSC_QP_A_NNZ {A.nnz}\n#define TSC_QP_NWORK {args.workspaces}\n")
        f.write(f"#define TSC_QP_MAX_ITER {SETTINGS['max_iter']}\n")
        f.write(f"#define TSC_QP_RHO {SETTINGS['rho']!r}\n")
        f.write(c_array("tsc_P_p", "int", P.indptr) + c_array("tsc_P_i", "int", P.indices))
        f.write(c_array("tsc_A_p", "int", A.indptr) + c_array("tsc_A_i", "int", A.indices))
        f.write("#endif\n")
    with open(os.path.join(out, "tsc_workspaces.h"), "w") as f:
        f.write("/* Generated by libgait/codegen/gen_tsc_qp.py: the generated OSQP workspaces. */\n")
        f.write("#ifndef GAIT_TSC_WORKSPACES_H\n#define GAIT_TSC_WORKSPACES_H\n")
        for k in range(args.workspaces):
            f.write(f'#include "tsc{k}_workspace.h"\n')
        f.write("static OSQPSolver *const tsc_solvers[%d] = {%s};\n#endif\n" % (
            args.workspaces, ", ".join(f"&tsc{k}_solver" for k in range(args.workspaces))))
    print(f"gen_tsc_qp: n={NX} m={NC} nnz(P)={P.nnz} nnz(A)={A.nnz} workspaces={args.workspaces} -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
