"""Kinematics of Digit straight from ../shared/reference/digit_v3/figures.json.

Used by derive_coupling.py (the achilles-loop fit) and make_digit.py (the reduced MJCF and its
standing keyframe). Frames follow MuJoCo's conventions: a body's frame is pos + euler in the
parent's frame, euler is intrinsic x-y-z in degrees (MuJoCo's default eulerseq "xyz"), so
R = Rx(a) Ry(b) Rz(c); a hinge rotates the child frame about its axis in the child frame.
"""
import json
import os

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
FIGURES = os.environ.get("DIGIT_FIGURES", os.path.join(HERE, "reference", "digit_v3", "figures.json"))
# a copy of ../shared/reference/digit_v3 (MIT, see its LICENSE-source.txt) so a fresh clone builds


def load_figures(path=None):
    with open(path or FIGURES) as f:
        fig = json.load(f)
    fig["by_name"] = {b["name"]: b for b in fig["bodies"]}
    return fig


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def euler_xyz_deg(e):
    a, b, c = np.radians(e)
    return rot_x(a) @ rot_y(b) @ rot_z(c)


def axis_angle(axis, q):
    """Rotation by q about a unit axis (Rodrigues)."""
    k = np.asarray(axis, float)
    k = k / np.linalg.norm(k)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(q) * K + (1 - np.cos(q)) * (K @ K)


def body_local(fig, name, q=0.0):
    """(R, p) of body `name` in its parent's frame with its single hinge at angle q."""
    b = fig["by_name"][name]
    R = euler_xyz_deg(b["euler_deg_xyz"])
    hinges = [j for j in b["joints"] if j["type"] == "hinge"]
    if hinges and q != 0.0:
        R = R @ axis_angle(hinges[0]["axis"], q)
    return R, np.asarray(b["pos"], float)


def chain(fig, names, qs=None, R0=None, p0=None):
    """Compose body frames along `names` (parent first); qs maps body name -> hinge angle.
    Returns (R, p) of the last body in the frame of the first name's parent (or R0/p0)."""
    qs = qs or {}
    R = np.eye(3) if R0 is None else R0
    p = np.zeros(3) if p0 is None else p0
    for n in names:
        Rl, pl = body_local(fig, n, qs.get(n, 0.0))
        p = p + R @ pl
        R = R @ Rl
    return R, p


def path_from(fig, ancestor, name):
    """Body names from just below `ancestor` down to `name`."""
    out = []
    while name != ancestor:
        out.append(name)
        name = fig["by_name"][name]["parent"]
        if name == "world" and ancestor != "world":
            raise ValueError("not an ancestor")
    return out[::-1]
