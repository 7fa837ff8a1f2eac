#!/usr/bin/env python3
"""Knee -> tarsus coupling of the reduced Digit model, derived from the achilles-rod loop.

On the real leg the achilles rod runs from a ball joint on the hip-pitch body (the thigh) to an
anchor on the heel-spring body, which hangs off the tarsus. MuJoCo's connect constraint fixes the
rod length to the ball-to-anchor distance at the reference configuration qpos0 (every joint 0).
With the shin and heel springs held at 0 (as the paper does), that length fixes the tarsus angle
for each knee angle. This script solves that loop for a dense grid of knee angles over the knee's
range, fits tarsus = f(knee) with a quartic (the most a MuJoCo joint equality's polycoef holds),
constant term 0 because qpos0 closes the loop exactly, and prints the fit's largest residual.

  derive_coupling.py                 print the fit and its residual for both legs
  derive_coupling.py --check FILE    check the polycoef of FILE's <side>-achilles-coupling equalities
                                     against a fresh fit (exit 1 on mismatch)
  derive_coupling.py --json          print the fit as JSON (used by the tests)
To rebuild the model with a new fit run make_digit.py (it calls fit() and re-solves the keyframe).
"""
import argparse
import json
import re
import sys

import numpy as np
from scipy.optimize import brentq

from digit_kin import axis_angle, body_local, chain, load_figures

DEGREE = 4
GRID = 1201  # knee samples over the joint's range


def loop_points(fig, side):
    """Ball centre in the hip-pitch frame, a function giving the anchor in that frame for
    (knee, tarsus), and the rod length."""
    key = (id(fig), side)
    if key in _LOOP_CACHE:
        return _LOOP_CACHE[key]
    lc = next(l for l in fig["loop_closures"] if l["name"] == f"{side}-achillies-rod")
    anchor = np.asarray(lc["anchor_in_body1"], float)
    _, ball = body_local(fig, f"{side}-achillies-rod")  # ball joint sits at the rod body's origin
    # fixed parts of the chain hip-pitch -> knee -> shin -> tarsus -> heel-spring (shin, heel = 0)
    Rk, pk = body_local(fig, f"{side}-knee")
    Rst, pst = chain(fig, [f"{side}-shin"])
    Rt, pt = body_local(fig, f"{side}-tarsus")
    Rh, ph = body_local(fig, f"{side}-heel-spring")
    ak = np.asarray(fig["by_name"][f"{side}-knee"]["joints"][0]["axis"], float)
    at = np.asarray(fig["by_name"][f"{side}-tarsus"]["joints"][0]["axis"], float)
    a_t = ph + Rh @ anchor  # anchor in the tarsus frame

    def anchor_at(qk, qt):
        R1 = Rk @ axis_angle(ak, qk)
        R2 = R1 @ Rst
        return pk + R1 @ pst + R2 @ (pt + Rt @ axis_angle(at, qt) @ a_t)

    length = np.linalg.norm(anchor_at(0.0, 0.0) - ball)
    _LOOP_CACHE[key] = (ball, anchor_at, length)
    return _LOOP_CACHE[key]


_LOOP_CACHE = {}


def knee_range(fig, side):
    j = fig["by_name"][f"{side}-knee"]["joints"][0]
    return np.radians(j["range_deg"])


def solve_tarsus(fig, side, knee, guess=None):
    """Tarsus angle (rad) closing the achilles loop at the given knee angle: the root of
    |anchor - ball| - L on the branch through (0, 0) (tarsus close to -knee on Digit)."""
    ball, anchor_at, length = loop_points(fig, side)
    g = -knee if guess is None else guess

    def f(qt):
        return np.linalg.norm(anchor_at(knee, qt) - ball) - length

    if f(g) == 0.0:
        return g
    w = np.radians(2.0)
    while w < np.radians(45):  # widen a bracket around the guess until the sign changes
        a, b = g - w, g + w
        fa, fb = f(a), f(b)
        if fa * fb < 0:
            return brentq(f, a, b, xtol=1e-14, rtol=1e-14)
        w *= 1.5
    raise RuntimeError(f"{side}: no loop closure near tarsus={g} at knee={knee}")


def loop_samples(fig, side, n=GRID):
    """Knee grid over the joint's range and the loop-closing tarsus angles: vectorised Newton from
    tarsus = -knee (the branch through (0, 0)), each result checked to close the loop to 1e-12 m."""
    lo, hi = knee_range(fig, side)
    ks = np.linspace(lo, hi, n)
    ball, anchor_at, length = loop_points(fig, side)

    def f(qt):
        return np.array([np.linalg.norm(anchor_at(k, t) - ball) for k, t in zip(ks, qt)]) - length

    ts = -ks.copy()
    h = 1e-7
    for _ in range(30):
        r = f(ts)
        if np.max(np.abs(r)) < 1e-13:
            break
        ts = ts - r * 2 * h / (f(ts + h) - f(ts - h))
    bad = np.abs(f(ts)) > 1e-12
    for i in np.flatnonzero(bad):  # fall back to the bracketing solver
        ts[i] = solve_tarsus(fig, side, ks[i])
    return ks, ts


def fit(fig, side, degree=DEGREE):
    """polycoef (a0..a4, a0 = 0) and the max |residual| (rad) over the knee range."""
    key = (id(fig), side, degree)
    if key not in _FIT_CACHE:
        _FIT_CACHE[key] = _fit(fig, side, degree)
    coef, res = _FIT_CACHE[key]
    return coef.copy(), res


_FIT_CACHE = {}


def _fit(fig, side, degree):
    ks, ts = loop_samples(fig, side)
    A = np.stack([ks ** i for i in range(1, degree + 1)], axis=1)
    c, *_ = np.linalg.lstsq(A, ts, rcond=None)
    coef = np.zeros(5)
    coef[1:degree + 1] = c
    res = np.polynomial.polynomial.polyval(ks, coef) - ts
    return coef, float(np.max(np.abs(res)))


def poly_residual(fig, side, coef):
    ks, ts = loop_samples(fig, side)
    return float(np.max(np.abs(np.polynomial.polynomial.polyval(ks, coef) - ts)))


def read_polycoef(xml_text, side):
    m = re.search(r'<joint\s+name="%s-achilles-coupling"[^>]*polycoef="([^"]+)"' % side, xml_text)
    if not m:
        return None
    return np.array([float(v) for v in m.group(1).split()])


def main(argv=None, fig=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", metavar="FILE", help="verify the polycoef in this MJCF")
    ap.add_argument("--json", action="store_true", help="print the fit as JSON")
    ap.add_argument("--tol", type=float, default=1e-9,
                    help="largest allowed |f_file(knee) - f_fit(knee)| in rad for --check")
    args = ap.parse_args(argv)
    fig = fig or load_figures()
    out = {}
    for side in ("left", "right"):
        coef, res = fit(fig, side)
        lo, hi = knee_range(fig, side)
        _, _, length = loop_points(fig, side)
        out[side] = {"polycoef": coef.tolist(), "max_residual_rad": res, "rod_length_m": length,
                     "knee_range_rad": [lo, hi]}
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    for side, o in out.items():
        print("%-5s rod %.6f m  knee [%.1f, %.1f] deg  polycoef %s" % (
            side, o["rod_length_m"], *np.degrees(o["knee_range_rad"]),
            " ".join("%.10g" % v for v in o["polycoef"])))
        print("      max fit residual %.3g rad (%.4f deg) over %d knee samples" % (
            o["max_residual_rad"], np.degrees(o["max_residual_rad"]), GRID))
    if args.check:
        text = open(args.check).read()
        bad = 0
        for side, o in out.items():
            got = read_polycoef(text, side)
            if got is None:
                print(f"{args.check}: no {side}-achilles-coupling equality with polycoef")
                bad += 1
                continue
            ks = np.linspace(*o["knee_range_rad"], 201)
            diff = np.max(np.abs(np.polynomial.polynomial.polyval(ks, got)
                                 - np.polynomial.polynomial.polyval(ks, o["polycoef"])))
            ok = diff <= args.tol
            bad += not ok
            print("%s: %s polycoef %s the fresh fit (max difference %.3g rad)" % (
                args.check, side, "matches" if ok else "DOES NOT match", diff))
        return 1 if bad else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
