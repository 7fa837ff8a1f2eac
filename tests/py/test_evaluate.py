"""train/evaluate.py: the velocity and RMS arithmetic on known signals, the staircase read-out, the
push-onset alignment, the latent-space section's metrics and its sentence on synthetic latents, and
`python -m train evaluate --quick` end to end with the real gaitctl (ALIP
walking) producing its figures, RESULTS.md and JSON, with untrained latent policies reported as such."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

TOP = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, TOP)
from train import evaluate as ev  # noqa: E402

GAITCTL = os.path.abspath(os.environ.get("GAITCTL", os.path.join(TOP, "build", "gaitctl")))
DT = ev.PLANNER_DT


def test_rms_of_a_sine_and_of_nan_padding():
    t = np.arange(0, 10, DT)
    a = 0.3
    e = a * np.sin(2 * np.pi * 1.0 * t)  # whole periods: RMS = a / sqrt(2)
    assert ev.rms(e) == pytest.approx(a / np.sqrt(2), rel=1e-9)
    assert ev.rms(np.concatenate([[np.nan] * 7, e])) == pytest.approx(a / np.sqrt(2), rel=1e-9)
    assert ev.rms(np.full(5, -0.2)) == pytest.approx(0.2)
    assert np.isnan(ev.rms([np.nan, np.nan]))


def test_window_velocity_recovers_a_known_speed_and_lags_a_step():
    t = np.arange(0, 6, DT)
    x = 0.7 * t + 0.02 * np.sin(2 * np.pi * t / 0.8)  # sway with the window's period cancels
    v = ev.window_velocity(t, x)
    w = int(round(ev.WIN_S / DT))
    assert np.all(np.isnan(v[:w])) and np.all(np.isfinite(v[w:]))
    np.testing.assert_allclose(v[w:], 0.7, atol=1e-9)
    # a velocity step at t = 3 s: the window average is a ramp over WIN_S; against the raw command the
    # error is the lag, against the window-averaged command it vanishes
    vd = np.where(t < 3.0, 0.2, 1.0)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (vd[:-1] + vd[1:]) * DT)])  # the trapezoid's integral
    v = ev.window_velocity(t, x)
    cw = ev.window_command(vd)
    assert ev.rms(v - cw) < 1e-9
    lag = ev.rms(v - vd)
    assert 0.1 < lag < 0.8  # 0.8 m/s step seen through a 0.8 s window


def test_staircase_levels_and_probe_result():
    pts, n = ev.staircase(0.6, 0.1, 4.0, 1.0)
    assert n == 5 and pts[-1] == (2.0 + 5 * 4.0, 1.0)
    t = np.arange(0, 2.0 + 3 * 4.0 + 1.0, DT)  # ends 1 s into level 4 (v^d 0.9): a fall there
    vd = np.interp(t, [p[0] for p in pts], [p[1] for p in pts])
    meas = vd * np.where(t > 10.0, 0.8, 1.0)  # level 3 (0.8 m/s) is tracked 20 % slow
    x = np.concatenate([[0.0], np.cumsum(meas[:-1] * DT)])
    lev = ev.staircase_levels({"t": t, "q_base_x": x}, 0.6, 0.1, 4.0, n)
    assert [l[0] for l in lev] == [0.6, 0.7, 0.8, 0.9]
    assert lev[-1][1] is None
    assert lev[0][1] == pytest.approx(0.6, abs=1e-6) and lev[2][1] == pytest.approx(0.64, abs=1e-6)
    held, tracked = ev.probe_result(lev)
    assert held == 0.8 and tracked == 0.7


def test_push_times_follow_the_logged_phase():
    t = np.arange(0, 8, DT)
    ph = (t % 0.4) / 0.4
    st = (t // 0.4).astype(int) % 2
    times = ev.push_times({"t": t, "phase": ph, "stance": st}, 3.0, (0.0, 0.5))
    assert times[0.0] == pytest.approx(3.2, abs=1e-9)  # the first touchdown after 3 s
    assert times[0.5] == pytest.approx(3.4, abs=1e-9)


def _synthetic_pca(z_of, seed=0, per=120):
    """evaluate's pca_inputs shape for ALIP with one encoder: 10 speeds, alternating stance sides, a 61-D
    state whose first two columns carry the speed weakly under noise, and z = z_of(v, side, rng)."""
    rng = np.random.default_rng(seed)
    v = np.repeat(np.linspace(-0.75, 1.4, 10), per)
    side = np.tile([0, 1], len(v) // 2)
    x = rng.standard_normal((len(v), 61))
    x[:, 0] += 0.3 * v
    return {"ALIP": {"x": x, "v": v, "side": side, "z": {2: z_of(v, side, rng)}}}


def _lobes(v, side, rng):
    """The N = 2 latent's shape: two point-symmetric lobes, one per stance side, speed on the radius."""
    r = 1.5 + v + 0.02 * rng.standard_normal(len(v))
    th = 0.3 * rng.uniform(-1, 1, len(v))
    sg = np.where(side == 0, 1.0, -1.0)[:, None]
    return sg * np.column_stack([r * np.cos(th), r * np.sin(th)])


def test_latent_section_measures_the_claim_and_says_what_holds():
    rows = ev.latent_separation(_synthetic_pca(_lobes))
    assert len(rows) == 1 and rows[0]["n"] == 2
    views = {w["view"].split(" (")[0]: w for w in rows[0]["views"]}
    assert set(views) == {"z", "2-D PCA of the state", "random 2-D projection of the state"}
    z = views["z"]
    assert abs(z["affine_r2"]) < 0.1 and z["side_affine_r2"] > 0.8   # the lobes cancel one affine map
    assert z["knn_r2"] > 0.95 and z["knn_bacc"] > 0.9 and z["classes"] == 10
    for b in ("2-D PCA of the state", "random 2-D projection of the state"):
        assert views[b]["knn_bacc"] < 0.5 and views[b]["dims"] == 61
    said = " ".join(ev.latent_claim(rows))
    assert "own area of the 2-D latent plane" in said and "for: ALIP, encoder N=2 (" in said
    assert "against the baseline with the higher accuracy) for: ALIP, encoder N=2" in said
    assert "is the wrong read-out" in said
    # a latent that carries no speed: the same sentences name it under "Not for"
    rows = ev.latent_separation(_synthetic_pca(lambda v, side, rng: rng.standard_normal((len(v), 2))))
    said = " ".join(ev.latent_claim(rows))
    assert ") for: none. Not for: ALIP, encoder N=2" in said
    assert "wrong read-out" not in said or "Fitting per stance side does not raise it" in said


@pytest.mark.skipif(not os.access(GAITCTL, os.X_OK), reason="gaitctl not built")
def test_quick_runs_end_to_end(tmp_path):
    out = tmp_path / "docs"
    r = subprocess.run([sys.executable, "-m", "train", "evaluate", "--quick", "--quiet", "--gaitctl", GAITCTL,
                        "--out", str(out), "--seed", "3"], cwd=TOP, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    for f in ("RESULTS.md", "eval_results.json", "eval_tracking.png", "eval_actions.png", "eval_height.png",
              "eval_push.png", "eval_latent_pca.png", "profiles/tracking.txt", "profiles/height.txt"):
        assert (out / f).stat().st_size > 0, f
    R = json.loads((out / "eval_results.json").read_text())
    md = (out / "RESULTS.md").read_text()
    assert "--seed 3" in md and "--quick" in md
    alip = R["tracking"]["ALIP"]
    assert np.isfinite(alip["rms"]) and 0 < alip["rms"] < 1.0
    # the sideways drift where v_y = 0 is asked: measured from the log, and ALIP holds its line
    assert abs(alip["drift_y"]) < 0.1 and "sideways drift (asked 0), m" in md
    holds = [e for e in R["hold"]["ALIP"].values() if "vy_mean" in e]
    assert holds and all(abs(e["vy_mean"]) < 0.05 for e in holds) and "measured v_x / v_y" in md
    # ALIP's gait is its own mirror image: the two feet land at the same width, on either side
    lo, hi = R["hold"]["ALIP"]["+0.70"]["psw_y_left_stance"], R["hold"]["ALIP"]["+0.70"]["psw_y_right_stance"]
    assert lo < -0.1 and hi > 0.1 and abs(lo + hi) < 0.03, (lo, hi)
    assert "p_sw^y at +0.70 m/s: left / right stance, m" in md
    pushes = R["push"]["ALIP"]
    assert len(pushes) == 3 and sum(p["extra"] for p in pushes) == 1 and all("survived" in p for p in pushes)
    assert "Beyond the paper's range" in md
    for c in R["controllers"]:
        if c["n"] is not None and c["status"] != "ok":
            # an untrained policy is named as such and has no numbers
            assert c["name"] not in R["tracking"] and c["name"] not in R["push"]
            assert f"| {c['name']} | {c['status']} |" in md
    # the profile files really drive the runs: the one in the command is the one written
    assert "profiles/tracking.txt --duration 4 --seed 3" in md
    # the latent section: every row's views scored, on the quick run's two speeds, and a figure laid out as a
    # grid (one row per controller and encoder), not a strip
    assert R["latent"] and "| runs | view | dims |" in md and "**What holds.**" in md
    for row in R["latent"]:
        names = [w["view"] for w in row["views"]]
        assert "2-D PCA of the state" in names and any(n.startswith("random 2-D projection") for n in names)
        for w in row["views"]:
            assert w["classes"] == 2 and 0.0 <= w["knn_bacc"] <= 1.0 and w["knn_r2"] <= 1.0
    import matplotlib.image
    h, w = matplotlib.image.imread(str(out / "eval_latent_pca.png")).shape[:2]
    assert h >= 0.2 * w * len(R["latent"])  # a strip of 10 panels would be 0.1 of its width tall
