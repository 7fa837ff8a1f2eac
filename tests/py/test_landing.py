"""ALIP's landing labels on the training environment (train/landing_labels.py), the autoencoder's landing
head (python -m train ae --landing-steps) and the probe of what the policy's inputs carry
(python -m train.probe_labels), on the real environment library."""
import csv
import os
import sys

import numpy as np
import pytest

TOP = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, TOP)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
torch = pytest.importorskip("torch")
from test_ae import make_dataset, run_train  # noqa: E402
from test_env import LIB  # noqa: E402
from train import landing_labels as ll  # noqa: E402

pytestmark = pytest.mark.skipif(not os.path.exists(LIB), reason=f"{LIB} not built (make)")
EARLY_PUSHES = dict(ll.PUSH_RAND, push_onset=[0.3, 0.8], push_dur=[0.2, 0.4])


@pytest.fixture(scope="module")
def pushed():
    return ll.collect(150, envs=2, seed=1, rand=EARLY_PUSHES, lib=LIB)


def test_labels_are_one_landing_point_per_step(pushed):
    d = pushed
    m = len(d["x"])
    assert d["x"].shape == (m, 61) and d["rest"].shape == (m, 6) and d["y"].shape == (m, 2)
    assert 300 - 25 * d["falls"] <= m <= 300 and (d["falls"] or m == 300)
    # every sample of one step (same environment, same stance, consecutive) has the same landing label
    same = (d["env"][1:] == d["env"][:-1]) & (d["stance"][1:] == d["stance"][:-1]) & (d["stance"][1:] >= 0) \
        & (d["phase"][1:] > d["phase"][:-1])
    assert same.sum() > 100
    np.testing.assert_array_equal(d["y"][1:][same], d["y"][:-1][same])
    # and it changes from one step to the next
    assert np.abs(np.diff(d["y"][:, 0])[~same]).max() > 0.01
    # the held-out split is the end of every environment's run
    tr, ho = ll.split(d)
    for i in (0, 1):
        idx = np.nonzero(d["env"] == i)[0]
        assert set(ho) & set(idx) == set(idx[int(round(0.8 * len(idx))):])
    assert len(tr) + len(ho) == m


def test_pushes_mark_the_samples_they_act_on(pushed):
    assert 0 < pushed["pushed"].mean() < 1
    calm = ll.collect(150, envs=2, seed=1, rand={}, lib=LIB)
    assert not calm["pushed"].any()


def test_autoencoder_landing_head(tmp_path):
    data = tmp_path / "data.npz"
    make_dataset(data)
    out = tmp_path / "ae"
    r = run_train("--latent", "2", "--data", str(data), "--out", str(out), "--epochs", "30", "--subset", "1000",
                  "--seed", "3", "--quiet", "--landing-steps", "200", "--landing-envs", "2", "--lib", LIB,
                  "--landing-rand", '{"push_prob": 0}')
    assert r.returncode == 0, r.stderr
    ck = torch.load(out / "model.pt", weights_only=False)
    land = ck["meta"]["landing"]
    assert land["steps"] == 200 and land["envs"] == 2 and land["samples"] >= 400 - 25 * land["falls"]
    assert "landing point" in ck["meta"]["what"]
    rows = np.loadtxt(out / "loss.csv", delimiter=",", skiprows=1)
    assert rows.shape == (30, 4)
    # the head predicts ALIP's landing point on held-out time better than its mean does (MSE 1 in
    # standardised units), and better than at its first epoch
    assert rows[-1, 3] < 0.8 and rows[-1, 3] < rows[0, 3], rows[[0, -1], 3]
    assert set(ck) >= {"landing_head", "rest_mean", "rest_std", "y_mean", "y_std"}
    # the encoder itself is an ordinary one: the checkpoint's encoder tensors, exportable as before
    from train import ae
    model, _, _, _ = ae.load_checkpoint(str(out / "model.pt"))
    assert model.encoder[-1].out_features == 2


def test_autoencoder_landing_options_refused(tmp_path):
    data = tmp_path / "data.npz"
    make_dataset(data)
    for extra, msg in ((["--landing-rand", "[1]"], "--landing-rand"), (["--landing-rand", '{"nope": 1}'], "nope"),
                       (["--landing-envs", "9"], "--landing-envs")):
        r = run_train("--latent", "2", "--data", str(data), "--out", str(tmp_path / "o"), "--epochs", "1",
                      "--landing-steps", "20", "--lib", LIB, *extra)
        assert r.returncode == 2 and msg in r.stderr, (extra, r.stderr)
        assert not (tmp_path / "o" / "model.pt").exists()


def test_probe_is_deterministic_and_refuses_bad_input(tmp_path, capsys):
    from train import probe_labels
    args = ["--steps", "150", "--envs", "2", "--epochs", "2", "--quiet", "--lib", LIB]
    assert probe_labels.main(args + ["--csv", str(tmp_path / "a.csv")]) == 0
    assert probe_labels.main(args + ["--csv", str(tmp_path / "b.csv")]) == 0
    a = list(csv.reader(open(tmp_path / "a.csv")))
    assert [r[0] for r in a[1:]] == ["rest", "z + rest", "base + rest", "x + phase + rest"]
    assert a == list(csv.reader(open(tmp_path / "b.csv")))
    assert "held-out RMSE" in capsys.readouterr().out
    assert probe_labels.main(args + ["--encoder", str(tmp_path / "none.h")]) == 2
    assert probe_labels.main(["--steps", "5"]) == 2
    # a header of another latent size is refused
    assert probe_labels.main(args + ["--encoder", os.path.join(TOP, "weights", "encoder_n4.h")]) == 2
