"""train/latent_metrics.py on synthetic data with known answers: two point-symmetric lobes with the speed on
the radius (the shape of the N = 2 latent) defeat one affine map and not k-NN or a per-side affine map;
a view that carries no speed scores chance; the k-NN search, the balanced accuracy and the split agree
with direct computations."""
import os
import sys

import numpy as np
import pytest

TOP = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, TOP)
from train import latent_metrics as lm  # noqa: E402

SPEEDS = np.array([-0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.7, 1.0, 1.2, 1.4])


def lobes(per=300, seed=0, noise=0.02):
    """Per speed and stance side, `per` samples at radius 1 + v along the side's direction (+-x) with an
    angular spread: the two sides are point-symmetric, so E[v] is the same at z and at -z."""
    rng = np.random.default_rng(seed)
    z, v, side = [], [], []
    for s in (0, 1):
        for sp in SPEEDS:
            r = 1.0 + sp + noise * rng.standard_normal(per)
            th = 0.4 * rng.uniform(-1, 1, per)
            p = np.column_stack([r * np.cos(th), r * np.sin(th)]) * (1 if s == 0 else -1)
            z.append(p)
            v.append(np.full(per, sp))
            side.append(np.full(per, s))
    z, v, side = np.concatenate(z), np.concatenate(v), np.concatenate(side)
    # interleave the two sides in time within each speed, as stance alternates in a run
    o = np.lexsort((np.tile(np.arange(per), 2 * len(SPEEDS)), v))
    return z[o], v[o], side[o]


def test_two_lobes_defeat_an_affine_map_but_not_knn_or_a_per_side_map():
    z, v, side = lobes()
    tr, te = lm.split_per_class(v)
    m = lm.separation(z[tr], z[te], v[tr], v[te], v[tr], v[te], side[tr], side[te])
    assert abs(m["affine_r2"]) < 0.05            # the symmetric lobes cancel
    assert m["knn_r2"] > 0.97
    assert m["knn_bacc"] > 0.9                   # 10 classes: chance 0.1
    assert m["side_affine_r2"] > 0.9
    assert m["k"] == lm.K_NEIGHBOURS and m["classes"] == len(SPEEDS) and m["dims"] == 2


def test_a_view_without_the_speed_scores_chance():
    rng = np.random.default_rng(1)
    _, v, side = lobes(per=200)
    z = rng.standard_normal((len(v), 2))
    tr, te = lm.split_per_class(v)
    m = lm.separation(z[tr], z[te], v[tr], v[te], v[tr], v[te], side[tr], side[te])
    assert m["knn_r2"] < 0.05 and abs(m["affine_r2"]) < 0.05 and abs(m["side_affine_r2"]) < 0.05
    assert abs(m["knn_bacc"] - 0.1) < 0.05


def test_a_linear_view_is_read_by_every_metric():
    rng = np.random.default_rng(2)
    v = np.repeat(SPEEDS, 200)
    side = np.tile([0, 1], len(v) // 2)
    z = np.column_stack([3.0 * v + 0.5, rng.standard_normal(len(v))])
    tr, te = lm.split_per_class(v)
    m = lm.separation(z[tr], z[te], v[tr], v[te], v[tr], v[te], side[tr], side[te])
    assert m["affine_r2"] == pytest.approx(1.0, abs=1e-12)
    assert m["side_affine_r2"] == pytest.approx(1.0, abs=1e-12)
    assert m["knn_r2"] > 0.99 and m["knn_bacc"] > 0.99


def test_knn_indices_match_a_direct_search():
    rng = np.random.default_rng(3)
    a, q = rng.standard_normal((700, 5)), rng.standard_normal((1300, 5))
    idx = lm.knn_indices(a, q, k=7, chunk=100)
    d = ((q[:, None, :] - a[None, :, :]) ** 2).sum(-1)
    np.testing.assert_array_equal(idx, np.argsort(d, axis=1)[:, :7])
    y = rng.standard_normal(700)
    assert lm.knn_r2(a, y, a, y, k=1) == pytest.approx(1.0)  # each point is its own nearest neighbour


def test_knn_vote_and_balanced_accuracy():
    ftr = np.array([[0.0], [0.1], [0.2], [5.0], [5.1]])
    ctr = np.array(["a", "a", "a", "b", "b"])
    assert list(lm.knn_classify(ftr, ctr, np.array([[0.05], [5.05], [2.0]]), k=3)) == ["a", "b", "a"]
    # a 2-2 tie goes to the label whose member is nearest
    assert list(lm.knn_classify(np.array([[0.0], [1.0], [-1.5], [1.6]]), np.array([0, 0, 1, 1]),
                                np.array([[-0.2]]), k=4)) == [0]
    # 4 of class 0 right, the 1 of class 1 wrong: accuracy 0.8, balanced 0.5
    assert lm.balanced_accuracy([0, 0, 0, 0, 1], [0, 0, 0, 0, 0]) == pytest.approx(0.5)
    assert lm.balanced_accuracy([0, 1, 1, 2], [0, 1, 0, 2]) == pytest.approx((1 + 0.5 + 1) / 3)


def test_affine_and_per_side_maps_on_exact_data():
    x = np.linspace(-1, 1, 40)[:, None]
    side = (np.arange(40) % 2)
    y = np.where(side == 0, 2 * x[:, 0] + 1, -3 * x[:, 0])
    assert lm.per_side_affine_r2(x, y, side, x, y, side) == pytest.approx(1.0, abs=1e-12)
    assert lm.affine_r2(x, y, x, y) < 0.5
    r = lm.affine_r2(x, np.column_stack([2 * x[:, 0], np.ones(40)]), x, np.column_stack([2 * x[:, 0], np.ones(40)]))
    assert r[0] == pytest.approx(1.0) and np.isnan(r[1])  # a constant target has no R^2


def test_pca_random_projection_and_split():
    rng = np.random.default_rng(4)
    a = rng.standard_normal((5000, 3)) * [5.0, 2.0, 0.1]
    mu, comp, evr = lm.pca_fit(a)
    assert abs(abs(comp[0, 0]) - 1) < 1e-2 and abs(abs(comp[1, 1]) - 1) < 1e-2
    assert evr[0] == pytest.approx(25 / 29.01, abs=0.02) and evr[1] == pytest.approx(4 / 29.01, abs=0.02)
    p = lm.random_projection(61, 2, seed=7)
    np.testing.assert_allclose(p.T @ p, np.eye(2), atol=1e-12)
    np.testing.assert_array_equal(p, lm.random_projection(61, 2, seed=7))
    assert not np.allclose(p, lm.random_projection(61, 2, seed=8))
    c = np.array([1, 1, 2, 1, 2, 2, 1, 1, 2, 2])
    tr, te = lm.split_per_class(c, 0.6)
    assert list(tr) == [0, 1, 2, 3, 4, 5] and list(te) == [6, 7, 8, 9]  # 3 of each class's 5, in order
