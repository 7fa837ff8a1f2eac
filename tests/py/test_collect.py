"""The dataset collection (train/collect.py, train/csrc/log_features.c): the
features of a real log (invariant to where and which way the robot walks), the log reader's refusals, and `python -m train collect` on a tiny grid
with the real gaitctl (ALIP walking): labels, bounds, determinism, overwrite refusal, and a fall that
must stop the collection naming the gait."""
import ctypes as C
import os
import subprocess
import sys

import numpy as np
import pytest

TOP = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, TOP)
from conftest import needs_plain_libgait_so  # noqa: E402
from train import collect, dataset as ds  # noqa: E402

GAITCTL = os.path.abspath(os.environ.get("GAITCTL", os.path.join(TOP, "build", "gaitctl")))
FEAT = os.path.join(os.path.dirname(GAITCTL), "log_features")
MODEL = os.path.join(TOP, "models", "digit.xml")


def quat_z(a):
    return np.array([np.cos(a / 2), 0, 0, np.sin(a / 2)])


def quat_mul(a, b):
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


def write_log(path, rows=50, nan_at=None, drop=0):
    names = (["t"] + [f"q_{i}" for i in range(31)] + [f"qd_{i}" for i in range(30)] +
             ["cmd_vx", "cmd_vy", "cmd_height", "a_psw_x", "a_psw_y", "a_vx", "a_vy", "vbar_x", "vbar_y",
              "vwin_x", "vwin_y", "stance", "phase", "push_fx", "push_fy", "qp_iter", "fallback"])
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        for k in range(rows - drop):
            v = np.zeros(len(names))
            v[0] = 0.02 * k
            v[3] = 1.0  # base height
            v[4] = 1.0  # quat w
            if nan_at == k:
                v[40] = np.nan
            f.write(",".join(f"{a:g}" for a in v) + "\n")


def test_log_reader_and_checks_refuse_bad_runs(tmp_path):
    good = tmp_path / "good.csv"
    write_log(good)
    d = collect.read_log(str(good))
    assert d["qpos"].shape == (50, 31) and d["qvel"].shape == (50, 30) and "x" not in d
    assert collect.check_gait(dict(d, x=np.zeros((50, 61))), "g", 1.0) is None
    write_log(tmp_path / "nan.csv", nan_at=7)
    d = collect.read_log(str(tmp_path / "nan.csv"))
    msg = collect.check_gait(dict(d, x=np.zeros((50, 61))), "gait 3 (vx +0.30, vy +0.00)", 1.0)
    assert msg and "gait 3" in msg and "NaN" in msg and "0.14" in msg
    write_log(tmp_path / "short.csv", drop=10)
    d = collect.read_log(str(tmp_path / "short.csv"))
    msg = collect.check_gait(dict(d, x=np.zeros((40, 61))), "gait 5", 1.0)
    assert msg and "gait 5" in msg and "40 planner steps" in msg
    (tmp_path / "bad.csv").write_text("t,q_0\n0,1\n")
    with pytest.raises(ValueError, match="q_"):
        collect.read_log(str(tmp_path / "bad.csv"))


needs_gaitctl = pytest.mark.skipif(not (os.access(GAITCTL, os.X_OK) and os.access(FEAT, os.X_OK)),
                                   reason="needs the built gaitctl and log_features (make)")


def run_collect(*args):
    return subprocess.run([sys.executable, "-m", "train", "collect", "--gaitctl", GAITCTL, "--quiet", *args],
                          cwd=TOP, capture_output=True, text=True, timeout=300)


@needs_gaitctl
def test_collect_tiny_grid_walks_and_is_deterministic(tmp_path):
    out = tmp_path / "d.npz"
    r = run_collect("--vx", "0.0,0.4", "--vy", "0.1", "--duration", "1.5", "--seed", "5", "--out", str(out))
    assert r.returncode == 0, r.stderr
    d = ds.load(str(out))
    assert d["x"].shape == (150, 61) and d["qpos"].shape == (150, 31)
    np.testing.assert_array_equal(d["grid"], [[0.0, 0.1], [0.4, 0.1]])
    np.testing.assert_array_equal(d["cmd"][d["gait"] == 1], np.tile([0.4, 0.1], (75, 1)))
    assert set(np.unique(d["stance"])) == {0, 1}            # it stepped
    assert 0 <= d["phase"].min() and d["phase"].max() < 1
    assert d["meta"]["mode"].startswith("walk") and d["meta"]["seed"] == 5 and d["meta"]["git"]
    # the base in the stance-foot frame: bounded (about a leg length), at walking height
    assert np.abs(d["x"][:, 0:2]).max() < 0.8
    assert 0.85 < d["x"][:, 2].min() and d["x"][:, 2].max() < 1.15
    # while the world-frame base position grows with the distance walked
    assert d["qpos"][d["gait"] == 1][-1, 0] - d["qpos"][d["gait"] == 1][0, 0] > 0.2
    # the joint angles pass through unchanged
    np.testing.assert_array_equal(d["x"][:, 7:31], d["qpos"][:, 7:31])
    # refuses to overwrite; the same seed gives the same dataset
    r = run_collect("--vx", "0.0,0.4", "--vy", "0.1", "--duration", "1.5", "--seed", "5", "--out", str(out))
    assert r.returncode == 2 and "--force" in r.stderr
    out2 = tmp_path / "d2.npz"
    r = run_collect("--vx", "0.0,0.4", "--vy", "0.1", "--duration", "1.5", "--seed", "5", "--out", str(out2))
    assert r.returncode == 0, r.stderr
    d2 = ds.load(str(out2))
    for k in ("x", "qpos", "qvel", "action", "stance", "phase"):
        np.testing.assert_array_equal(d[k], d2[k])


@needs_gaitctl
def test_collect_stops_at_a_fall_naming_the_gait(tmp_path):
    out = tmp_path / "f.npz"
    r = run_collect("--vx", "0.0,4.0", "--vy", "0.0", "--duration", "3", "--out", str(out))
    assert r.returncode == 1
    assert "vx +4.00" in r.stderr and "no dataset written" in r.stderr, r.stderr
    assert not out.exists()


@needs_gaitctl
def test_collect_standing_smoke(tmp_path):
    out = tmp_path / "s.npz"
    r = run_collect("--stand", "--duration", "1", "--out", str(out))
    assert r.returncode == 0, r.stderr
    d = ds.load(str(out))
    assert d["meta"]["mode"] == "stand" and len(d["x"]) == 50
    assert not d["cmd"].any()


@needs_gaitctl
def test_log_features_do_not_depend_on_where_or_which_way_the_robot_walks(tmp_path):
    """A real walking log, and the same log with the whole world turned by a yaw and shifted: the
    features (MuJoCo kinematics of the stance sole, then gait_features) must be the same, while the
    logged world-frame state differs."""
    log = tmp_path / "walk.csv"
    r = subprocess.run([GAITCTL, "sim", "--planner", "alip", "--speed", "0.5", "--lateral", "0.1", "--duration",
                        "1.2", "--seed", "2", "--log", str(log)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    names = log.read_text().splitlines()[0].split(",")
    a = np.loadtxt(log, delimiter=",", skiprows=1)
    i = names.index("q_base_x")
    yaw, shift = 2.3, np.array([7.0, -3.0])
    c, s = np.cos(yaw), np.sin(yaw)
    b = a.copy()
    b[:, i] = c * a[:, i] - s * a[:, i + 1] + shift[0]
    b[:, i + 1] = s * a[:, i] + c * a[:, i + 1] + shift[1]
    b[:, i + 3:i + 7] = quat_mul(np.tile(quat_z(yaw), (len(a), 1)), a[:, i + 3:i + 7])
    j = names.index("qd_base_vx")  # world-frame linear velocity turns with the world
    b[:, j] = c * a[:, j] - s * a[:, j + 1]
    b[:, j + 1] = s * a[:, j] + c * a[:, j + 1]
    turned = tmp_path / "turned.csv"
    with open(turned, "w") as f:
        f.write(",".join(names) + "\n")
        for row in b:
            f.write(",".join("%.17g" % v for v in row) + "\n")
    x = []
    for src in (log, turned):
        out = tmp_path / (src.stem + ".x.csv")
        r = subprocess.run([FEAT, MODEL, str(src), str(out)], capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        x.append(np.loadtxt(out, delimiter=",", skiprows=1))
    assert x[0].shape == (60, 61)
    np.testing.assert_allclose(x[1], x[0], atol=1e-6)  # the log's 9 significant digits
    # the base sits above and near its stance sole; the joints pass through
    assert 0.85 < x[0][:, 2].min() and x[0][:, 2].max() < 1.15
    assert np.abs(x[0][:, 0:2]).max() < 0.8
    np.testing.assert_array_equal(x[0][:, 7:31], a[:, i + 7:i + 31])
    # a broken log is one clear line, exit 1
    bad = tmp_path / "bad.csv"
    bad.write_text(",".join(names) + "\n" + "1,2,3\n")
    r = subprocess.run([FEAT, MODEL, str(bad), str(tmp_path / "o.csv")], capture_output=True, text=True)
    assert r.returncode == 1 and "row 1" in r.stderr


@needs_gaitctl
@needs_plain_libgait_so
def test_the_mirror_maps_one_stance_of_walking_onto_the_other(tmp_path):
    """gait_features_mirror (the mirror input layouts' encoder input) on the real model: ALIP walks
    straight, symmetrically, so at each step phase the mirrored features of right stance must be those
    of left stance. This is what fixes its joint convention (each right joint minus its left twin);
    swapping the limbs without the sign, or not mirroring at all, is far off."""
    log, xcsv = tmp_path / "walk.csv", tmp_path / "walk.x.csv"
    r = subprocess.run([GAITCTL, "sim", "--planner", "alip", "--speed", "0.5", "--duration", "12", "--seed", "0",
                        "--log", str(log)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([FEAT, MODEL, str(log), str(xcsv)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    names = log.read_text().splitlines()[0].split(",")
    a = np.loadtxt(log, delimiter=",", skiprows=1)
    x = np.loadtxt(xcsv, delimiter=",", skiprows=1)
    lib = C.CDLL(os.path.join(os.path.dirname(GAITCTL), "libgait.so"))
    arr = np.ctypeslib.ndpointer(np.float64, flags="C_CONTIGUOUS")
    lib.gait_features_mirror.argtypes = [arr, arr]
    xm = np.empty_like(x)
    for i in range(len(x)):
        out = np.empty(ds.NX)
        assert lib.gait_features_mirror(np.ascontiguousarray(x[i]), out) == 0
        xm[i] = out
    keep = a[:, names.index("t")] > 3  # steady walking
    st, ph = a[keep, names.index("stance")], a[keep, names.index("phase")]
    x, xm = x[keep], xm[keep]
    edges = np.linspace(0, 1, 11)

    def by_phase(X, side):  # mean over each tenth of the step, in one stance
        return np.array([X[(st == side) & (ph >= lo) & (ph < hi)].mean(0) for lo, hi in zip(edges[:-1], edges[1:])])

    left = by_phase(x, 0)
    # per feature, in units of its spread over the walk; the arms barely move, and a floor keeps their
    # tiny spread from magnifying noise (measured: at most 0.16 mirrored, 1.4 unmirrored, 22 unsigned)
    scale = x.std(0) + 0.1
    err = lambda X: np.abs(left - by_phase(X, 1)).mean(0) / scale
    no_sign = xm.copy()
    no_sign[:, 7:31] *= -1
    no_sign[:, 37:61] *= -1
    assert err(xm).max() < 0.3, f"feature {err(xm).argmax()} off by {err(xm).max():.3f}"
    assert err(x).max() > 1.0 and err(no_sign).max() > 10
