"""models/: the knee->tarsus coupling fit and the generated digit.xml.

The C test (tests/c/test_model.c) checks the model in MuJoCo; these check the derivation: the fit
closes the achilles loop, the polycoef in digit.xml is what derive_coupling.py derives now, and
make_digit.py regenerates digit.xml byte for byte (so the committed model is never stale)."""
import os
import re
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MODELS = os.path.join(ROOT, "models")
XML = os.path.join(MODELS, "digit.xml")
sys.path.insert(0, MODELS)

import derive_coupling  # noqa: E402
import make_digit  # noqa: E402
from digit_kin import load_figures  # noqa: E402


@pytest.fixture(scope="module")
def fig():
    return load_figures()


@pytest.fixture(scope="module")
def fits(fig):
    return {s: derive_coupling.fit(fig, s) for s in ("left", "right")}


def test_loop_solution_keeps_rod_length(fig):
    # the solved tarsus angles close the loop: anchor-to-ball distance equals the qpos0 rod length
    for side in ("left", "right"):
        ball, anchor_at, length = derive_coupling.loop_points(fig, side)
        assert abs(length - 0.5011944) < 1e-6
        for knee in np.linspace(*derive_coupling.knee_range(fig, side), 7):
            t = derive_coupling.solve_tarsus(fig, side, knee)
            assert abs(np.linalg.norm(anchor_at(knee, t) - ball) - length) < 1e-12
            # and the solution stays inside the tarsus joint's range
            lo, hi = np.radians(fig["by_name"][f"{side}-tarsus"]["joints"][0]["range_deg"])
            assert lo <= t <= hi


def test_fit_residual_bounded(fits):
    for side, (coef, res) in fits.items():
        assert coef[0] == 0.0  # qpos0 closes the loop exactly
        assert res < 1e-4, f"{side} fit residual {res} rad"


def test_quartic_beats_linear(fig, fits):
    # the fit earns its terms: a straight line through 0 leaves a much larger residual
    for side in ("left", "right"):
        ks, ts = derive_coupling.loop_samples(fig, side, 301)
        a = np.dot(ks, ts) / np.dot(ks, ks)
        assert np.max(np.abs(a * ks - ts)) > 3 * fits[side][1]


def test_legs_mirror(fits):
    # right leg = mirror of the left: f_R(k) = -f_L(-k)
    cl, cr = fits["left"][0], fits["right"][0]
    for i in range(5):
        assert abs(cr[i] - (-1) ** (i + 1) * cl[i]) < 1e-9


def test_xml_polycoef_matches_fresh_fit(fig, capsys):
    rc = derive_coupling.main(["--check", XML], fig)
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "max fit residual" in out and "DOES NOT" not in out


def test_check_detects_a_wrong_polycoef(fig, tmp_path, capsys):
    text = open(XML).read()
    bad = tmp_path / "digit.xml"
    coef = derive_coupling.read_polycoef(text, "left")
    wrong = " ".join("%.12g" % v for v in coef * np.array([1, 1.001, 1, 1, 1]))
    bad.write_text(text.replace(" ".join("%.12g" % v for v in coef), wrong, 1))
    rc = derive_coupling.main(["--check", str(bad)], fig)
    assert rc == 1 and "DOES NOT match" in capsys.readouterr().out


def test_script_runs_standalone():
    r = subprocess.run([sys.executable, os.path.join(MODELS, "derive_coupling.py"), "--json"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert '"max_residual_rad"' in r.stdout


NUM = re.compile(r"-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")


def test_generator_reproduces_committed_model(fig):
    # same text, numbers equal to 1e-9 (the last digits of a least-squares fit may vary by platform)
    xml, info = make_digit.build(fig, 0.001)
    old = open(XML).read()
    assert NUM.split(xml) == NUM.split(old), "models/digit.xml is stale: rerun models/make_digit.py"
    a = np.array([float(v) for v in NUM.findall(xml)])
    b = np.array([float(v) for v in NUM.findall(old)])
    assert a.shape == b.shape and np.max(np.abs(a - b)) < 1e-9, "models/digit.xml is stale: rerun models/make_digit.py"
    assert abs(info["mass"] - 47.93) < 0.01 * 47.93
    assert info["ik_res"] < 1e-12
