"""The dataset collection (train/collect.py, train/features.py, train/csrc/stance_fk.c): the
stance-foot-frame transform, the log reader's refusals, and `python -m train collect` on a tiny grid
with the real gaitctl (ALIP walking): labels, bounds, determinism, overwrite refusal, and a fall that
must stop the collection naming the gait."""
import os
import subprocess
import sys

import numpy as np
import pytest

TOP = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, TOP)
from train import collect, dataset as ds, features  # noqa: E402

GAITCTL = os.path.abspath(os.environ.get("GAITCTL", os.path.join(TOP, "build", "gaitctl")))
FK = os.path.join(os.path.dirname(GAITCTL), "stance_fk")


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def quat_of(R):
    return features.mat2quat(R[None])[0]


def random_state(rng, m):
    qpos = rng.normal(size=(m, 31)) * 0.3
    qpos[:, 2] += 1.0
    qb = rng.normal(size=(m, 4)) * 0.1
    qb[:, 0] += 1
    qpos[:, 3:7] = qb / np.linalg.norm(qb, axis=1, keepdims=True)
    return qpos, rng.normal(size=(m, 30))


def test_mat2quat_matches_scipy_and_is_continuous():
    from scipy.spatial.transform import Rotation
    R = Rotation.random(500, random_state=3)
    q = features.mat2quat(R.as_matrix())
    ref = R.as_quat()[:, [3, 0, 1, 2]]
    ref *= np.where(ref[:, :1] < 0, -1, 1)
    np.testing.assert_allclose(q, ref, atol=1e-12)
    # near 180 degrees too (the branch that avoids cancellation)
    q180 = features.mat2quat(rot_z(np.pi - 1e-9)[None])[0]
    np.testing.assert_allclose(np.abs(q180), [0, 0, 0, 1], atol=1e-8)


def test_features_identity_foot_frame_is_the_state():
    rng = np.random.default_rng(0)
    qpos, qvel = random_state(rng, 20)
    x = features.stance_features(qpos, qvel, np.zeros((20, 3)), np.tile(np.eye(3).reshape(9), (20, 1)))
    qpos[:, 3:7] *= np.where(qpos[:, 3:4] < 0, -1, 1)
    np.testing.assert_allclose(x, np.hstack([qpos, qvel]), atol=1e-12)
    assert len(features.names()) == 61 and features.names()[3] == "quat_w"


def test_features_do_not_depend_on_where_or_which_way_the_robot_walks():
    """Moving and turning the whole robot together with its stance foot leaves x unchanged."""
    rng = np.random.default_rng(1)
    m = 30
    qpos, qvel = random_state(rng, m)
    foot_p = rng.normal(size=(m, 3)) * 0.2
    foot_R = np.stack([rot_z(a) @ rot_z(0.0) for a in rng.normal(size=m) * 0.3])
    x0 = features.stance_features(qpos, qvel, foot_p, foot_R.reshape(m, 9))
    yaw, shift = 2.1, np.array([12.0, -5.0, 0.0])
    G = rot_z(yaw)
    qg = quat_of(G)
    qpos2, qvel2 = qpos.copy(), qvel.copy()
    qpos2[:, 0:3] = qpos[:, 0:3] @ G.T + shift
    qpos2[:, 3:7] = features.quat_mul(np.tile(qg, (m, 1)), qpos[:, 3:7])
    qvel2[:, 0:3] = qvel[:, 0:3] @ G.T          # world linear velocity turns with the robot
    x1 = features.stance_features(qpos2, qvel2, foot_p @ G.T + shift, (G @ foot_R).reshape(m, 9))
    np.testing.assert_allclose(x1, x0, atol=1e-10)
    # but it does see the base move relative to the foot
    qpos3 = qpos.copy()
    qpos3[:, 0] += 0.1
    x3 = features.stance_features(qpos3, qvel, foot_p, foot_R.reshape(m, 9))
    assert np.abs(x3[:, 0:3] - x0[:, 0:3]).max() > 0.05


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


needs_gaitctl = pytest.mark.skipif(not (os.access(GAITCTL, os.X_OK) and os.access(FK, os.X_OK)),
                                   reason="needs the built gaitctl and stance_fk (make)")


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
