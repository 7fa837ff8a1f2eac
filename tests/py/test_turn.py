"""Turning: gaitctl sim's --yaw-rate and the profile's wz column (checked, one-line errors), the log's yaw
and cmd_wz columns, a zero yaw rate changing nothing bit for bit, the heading error in the summary, short
turning walks of ALIP and the latent policy, the training environment's yaw-rate range, and the path
arithmetic of train/evaluate.py's turning cases on known signals."""
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from conftest import needs_plain_libgait_so

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, ROOT)
GAITCTL = os.environ.get("GAITCTL", os.path.join(ROOT, "build", "gaitctl"))
from train import evaluate as ev  # noqa: E402


def sim(*args, timeout=300):
    return subprocess.run([GAITCTL, "sim", *args], capture_output=True, text=True, timeout=timeout)


def one_line_error(r, needle):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, r.stderr
    assert needle in lines[0], lines[0]


def heading(stdout):
    m = re.search(r"heading error: ([0-9.]+) rad RMS, max ([0-9.]+) rad .*turned (-?[0-9.]+) rad, commanded "
                  r"(-?[0-9.]+) rad", stdout)
    assert m, stdout
    return [float(g) for g in m.groups()]


def log_columns(path):
    return np.genfromtxt(path, delimiter=",", names=True)


# --- bad input -----------------------------------------------------------------------------------

@pytest.mark.parametrize("value, needle", [("nan", "--yaw-rate"), ("inf", "--yaw-rate"), ("-inf", "--yaw-rate"),
                                           ("1.5", "--yaw-rate must be in [-1, 1]"),
                                           ("-1.0001", "--yaw-rate must be in [-1, 1]"), ("x", "--yaw-rate")])
def test_bad_yaw_rate(value, needle):
    one_line_error(sim("--planner", "alip", "--yaw-rate", value, "--duration", "0.1"), needle)


@pytest.mark.parametrize("args, needle", [
    (["--stand", "--yaw-rate", "0.3"], "--stand takes no velocity"),
])
def test_yaw_rate_excludes(args, needle):
    one_line_error(sim(*args), needle)


def test_profile_excludes_yaw_rate(tmp_path):
    p = tmp_path / "p.txt"
    p.write_text("0 0 0\n")
    one_line_error(sim("--planner", "alip", "--profile", str(p), "--yaw-rate", "0.2"), "exclude")


@pytest.mark.parametrize("content, needle", [
    ("0 0 0 1.0 0.2\n", ":1: a fifth number (wz) needs the header"),                 # ambiguous without a header
    ("# columns: time vx vy wz\n0 0 0\n", ":2: 3 numbers, the columns header names 4"),
    ("# columns: time vx vy wz\n0 0 0 0.1 1.0\n", ":2: 5 numbers, the columns header names 4"),
    ("# columns: time vx wz\n0 0 0\n", ":1: a columns header names 'time vx vy [height] [wz]'"),
    ("# columns: time vx vy wz height\n0 0 0 0 1\n", ":1: a columns header names"),
    ("# columns: time vx vy wz\n0 0 0 1.5\n", ":2: wz 1.5 rad/s is outside [-1, 1]"),
    ("# columns: time vx vy height wz\n0 0 0 1.0 -2\n", ":2: wz -2 rad/s is outside"),
    ("# columns: time vx vy height wz\n0 0 0 0.1 0\n", ":2: height"),
    ("0 0 0\n# columns: time vx vy wz\n1 0 0 0.2\n", ":2: the columns header must come once, before the first point"),
    ("# columns: time vx vy wz\n# columns: time vx vy wz\n0 0 0 0\n", ":2: the columns header must come once"),
])
def test_bad_turning_profile(tmp_path, content, needle):
    p = tmp_path / "prof.txt"
    p.write_text(content)
    one_line_error(sim("--planner", "alip", "--profile", str(p), "--duration", "0.1"), needle)


# --- the profile column and the log --------------------------------------------------------------

def test_wz_column_is_piecewise_linear_and_logged(tmp_path):
    p = tmp_path / "prof.txt"
    p.write_text("# a turn\n# columns: time vx vy height wz\n0 0 0 1.0 0\n0.2 0.1 0 1.0 0.4\n0.2 0.1 0 0.95 -0.3\n")
    log = tmp_path / "run.csv"
    r = sim("--planner", "alip", "--profile", str(p), "--duration", "0.4", "--log", str(log))
    assert r.returncode == 0, r.stderr
    a = log_columns(log)
    t, wz, h = a["t"], a["cmd_wz"], a["cmd_height"]
    ramp = t < 0.2 - 1e-9
    np.testing.assert_allclose(wz[ramp], 0.4 * t[ramp] / 0.2, atol=1e-6)
    assert np.all(wz[~ramp] == -0.3) and np.all(h[~ramp] == pytest.approx(0.95))
    assert np.all(np.abs(a["yaw"]) <= math.pi)
    # the logged yaw is the logged quaternion's
    q = np.c_[a["q_quat_w"], a["q_quat_x"], a["q_quat_y"], a["q_quat_z"]]
    yaw = np.arctan2(2 * (q[:, 0] * q[:, 3] + q[:, 1] * q[:, 2]), 1 - 2 * (q[:, 2] ** 2 + q[:, 3] ** 2))
    np.testing.assert_allclose(a["yaw"], yaw, atol=2e-6)


def test_zero_yaw_rate_changes_nothing(tmp_path):
    """A profile with an explicit wz column of zeros, and --yaw-rate 0, give the log of the command
    without a yaw rate, bit for bit: the paper's setting is reproduced exactly."""
    old, new, hdr = tmp_path / "old.txt", tmp_path / "new.txt", tmp_path / "hdr.txt"
    old.write_text("0 0 0\n0.5 0.4 0.05\n1.2 0.4 0.05\n")
    hdr.write_text("# columns: time vx vy\n0 0 0\n0.5 0.4 0.05\n1.2 0.4 0.05\n")
    new.write_text("# columns: time vx vy wz\n0 0 0 0\n0.5 0.4 0.05 0\n1.2 0.4 0.05 0\n")
    logs = []
    for prof in (old, hdr, new):
        log = tmp_path / (prof.stem + ".csv")
        r = sim("--planner", "alip", "--profile", str(prof), "--duration", "1.2", "--seed", "4", "--log", str(log))
        assert r.returncode == 0, r.stderr
        logs.append(log.read_bytes())
    assert logs[0] == logs[1] == logs[2]
    a = [tmp_path / "a.csv", tmp_path / "b.csv"]
    for extra, log in ((["--yaw-rate", "0"], a[0]), ([], a[1])):
        r = sim("--planner", "alip", "--speed", "0.3", "--duration", "1.0", *extra, "--log", str(log))
        assert r.returncode == 0, r.stderr
    assert a[0].read_bytes() == a[1].read_bytes()


# --- turning walks -------------------------------------------------------------------------------

def test_alip_turns_in_place_and_on_a_circle(tmp_path):
    r = sim("--planner", "alip", "--yaw-rate", "0.5", "--duration", "4")
    assert r.returncode == 0, r.stdout + r.stderr
    rms, mx, turned, cmd = heading(r.stdout)
    assert cmd == pytest.approx(0.5 * 4, abs=0.01)
    assert abs(turned - cmd) < 0.1 and rms < 0.03 and mx < 0.08, (rms, mx, turned, cmd)
    d = re.search(r"distance: ([0-9.]+) m", r.stdout)
    assert float(d.group(1)) < 0.3, r.stdout  # in place: no wandering off
    # a right-hand arc at 0.4 m/s, 0.4 rad/s (a 1 m radius): the path bends to -y and keeps the radius
    log = tmp_path / "arc.csv"
    r = sim("--planner", "alip", "--speed", "0.4", "--yaw-rate", "-0.4", "--duration", "6", "--log", str(log))
    assert r.returncode == 0, r.stdout + r.stderr
    rms, mx, turned, cmd = heading(r.stdout)
    assert abs(turned - cmd) < 0.1 and rms < 0.03, (rms, turned, cmd)
    a = log_columns(log)
    sel = a["t"] >= 2.0
    ctr, rad = ev.fit_circle(np.c_[a["q_base_x"], a["q_base_y"]][sel])
    assert ctr[1] < -0.5 and abs(rad - 1.0) < 0.15, (ctr, rad)
    feet = re.search(r"lateral sole-centre distance min (-?[0-9.]+) m", r.stdout)
    assert float(feet.group(1)) > 0.1, r.stdout  # the legs stay apart while turning


def latent_trained(n=2):
    info = subprocess.run([GAITCTL, "info"], capture_output=True, text=True, timeout=60).stdout
    line = next((l for l in info.splitlines() if l.strip().startswith(f"policy_n{n} ")), "UNTRAINED")
    return "UNTRAINED" not in line


@pytest.mark.skipif(not latent_trained(), reason="latent N=2 policy untrained")
def test_latent_policy_follows_the_turning_frame():
    """The paper's policy, trained without turning, steered by the turning command frame: it keeps
    walking and its torso follows the heading (how well its path follows is train/evaluate.py's)."""
    r = sim("--planner", "latent", "--speed", "0.4", "--yaw-rate", "0.4", "--duration", "5")
    assert r.returncode == 0, r.stdout + r.stderr
    rms, mx, turned, cmd = heading(r.stdout)
    assert abs(turned - cmd) < 0.15 and rms < 0.05, (rms, turned, cmd)
    d = re.search(r"distance: [0-9.]+ m \(x (-?[0-9.]+), y (-?[0-9.]+)\)", r.stdout)
    assert float(d.group(2)) > 0.3, r.stdout  # a left turn


# --- the training environment --------------------------------------------------------------------

@needs_plain_libgait_so
def test_env_yaw_rate_range():
    from train import env as E
    lib = os.path.join(os.environ.get("GAIT_BUILD", os.path.join(ROOT, "build")), "libgait_env.so")
    if not os.path.exists(lib):
        pytest.skip("libgait_env.so not built")
    d = E.config(lib)
    assert d.wz_min == 0 and d.wz_max == 0
    L = E.load(lib)
    import ctypes as C
    for bad in ((-1.5, 0.0), (0.0, 1.2), (0.3, 0.1), (float("nan"), 0.0)):
        c = E.config(lib, wz_min=bad[0], wz_max=bad[1])
        h = C.c_void_p()
        err = C.create_string_buffer(200)
        assert L.gait_env_make(C.byref(c), C.byref(h), err, 200) != 0, bad
        assert not h.value
    # a fixed draw (wz_min = wz_max): the ALIP expert walks the circle the command turns, radius v / wz
    envs = E.Envs(n=1, latent=2, lib=lib, vx_min=0.5, vx_max=0.5, vy_min=0.0, vy_max=0.0, wz_min=0.4, wz_max=0.4,
                  cmd_change_prob=0.0, max_steps=400)
    envs.reset(seed=3)
    base, cmd, t = [], [], []
    for _ in range(300):
        _, _, done, _, info = envs.step(envs.expert)
        assert not done[0], info
        base.append(np.array(info["base"][0][:2]))
        cmd.append(np.array(info["cmd"][0]))
        t.append(float(info["t"][0]))
    base, cmd = np.array(base), np.array(cmd)
    # the world-frame command turns at 0.4 rad/s of simulated time
    ang = np.unwrap(np.arctan2(cmd[:, 1], cmd[:, 0]))
    assert ang[-1] - ang[0] == pytest.approx(0.4 * (t[-1] - t[0]), abs=0.01)
    ctr, rad = ev.fit_circle(base[100:])
    assert abs(rad - 1.25) < 0.2, (ctr, rad)


# --- train/evaluate.py's path arithmetic -----------------------------------------------------------

def test_commanded_path_of_the_circle_and_the_eight():
    prof = ev.turning_profiles()
    pts = prof["circle"][0]
    t, xy = ev.commanded_path(pts, 30.0, (0.0, 0.0))
    v, w, _ = ev.TURN_CIRCLE
    r = np.hypot(xy[:, 0], xy[:, 1] - v / w)  # centre to the left of the start, radius v / w
    assert np.max(np.abs(r - v / w)) < 2e-3
    # each lobe of the eight turns 2 pi, so the path comes back to its start
    pts = prof["figure eight"][0]
    T = pts[-1][0]
    t, xy = ev.commanded_path(pts, T, (1.0, -2.0))
    assert np.hypot(*(xy[-1] - [1.0, -2.0])) < 0.01
    assert xy[:, 1].max() > 1.9 - 2.0 and xy[:, 1].min() < -1.9 - 2.0  # one lobe on each side
    c = ev.profile_eval(pts, np.array([pts[2][0] - 1e-9, pts[2][0], pts[2][0] + 1e-3]))
    assert c[0, 2] == pytest.approx(ev.TURN_EIGHT[1]) and c[1, 2] == c[2, 2] == pytest.approx(-ev.TURN_EIGHT[1])


def test_fit_circle_and_cross_track():
    th = np.linspace(0, 5, 400)
    xy = np.c_[3 + 1.7 * np.cos(th), -1 + 1.7 * np.sin(th)]
    ctr, rad = ev.fit_circle(xy)
    np.testing.assert_allclose(ctr, [3, -1], atol=1e-9)
    assert rad == pytest.approx(1.7, abs=1e-9)
    path = np.c_[np.linspace(0, 10, 10001), np.zeros(10001)]
    pts = np.array([[2.0, 0.3], [5.5, -0.1], [7.25, 0.0]])
    np.testing.assert_allclose(ev.cross_track(pts, path), [0.3, 0.1, 0.0], atol=1e-9)
    assert ev.heading_summary("heading error: 0.0123 rad RMS, max 0.0456 rad (base yaw minus the commanded "
                              "heading); turned -7.500 rad, commanded -7.499 rad") == (0.0123, 0.0456, -7.5, -7.499)
