"""How well a low-dimensional view of the gait state sorts the walking speeds: the metrics of the paper's
latent-space claim (each speed takes its own area of the 2-D plane), shared by train/evaluate.py
(docs/RESULTS.md) and train/latent_report.py (docs/AUTOENCODER.md).

An affine read-out alone is the wrong test: the N = 2 latent is two point-symmetric lobes, one per stance
side, with the speed along the radius, and one affine map over both lobes cancels them. So next to it:
  - k-nearest-neighbour regression of the speed and k-NN classification of the speed level (balanced
    accuracy), which only ask that nearby points walk at the same speed;
  - an affine map fitted per stance side.
Every metric is fitted on a training split and scored on a held-out one. Plain numpy.
"""
import numpy as np

K_NEIGHBOURS = 10


def pca_fit(a, k=2):
    """(mean, the first k principal directions as rows, their fractions of the variance)."""
    a = np.asarray(a, float)
    mu = a.mean(axis=0)
    _, s, vt = np.linalg.svd(a - mu, full_matrices=False)
    var = s ** 2 / max(1, len(a) - 1)
    tot = var.sum()
    return mu, vt[:k], var[:k] / (tot if tot > 0 else 1.0)


def random_projection(dim, k=2, seed=0):
    """A seeded random orthonormal dim x k projection (columns), the baseline a 2-D view must beat."""
    q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((dim, k)))
    return q


def r2_score(y, pred):
    """Per-column R^2 of pred against y (NaN for a constant column)."""
    y, pred = np.asarray(y, float), np.asarray(pred, float)
    one = y.ndim == 1
    y, pred = y.reshape(len(y), -1), pred.reshape(len(pred), -1)
    ss_res = ((y - pred) ** 2).sum(axis=0)
    ss_tot = ((y - y.mean(axis=0)) ** 2).sum(axis=0)
    r = np.where(ss_tot > 0, 1 - ss_res / np.where(ss_tot > 0, ss_tot, 1), np.nan)
    return float(r[0]) if one else r


def affine_fit_predict(ftr, ytr, fte):
    """Predictions on fte of the affine least-squares map fitted on (ftr, ytr)."""
    ftr, fte = np.asarray(ftr, float), np.asarray(fte, float)
    w, *_ = np.linalg.lstsq(np.hstack([ftr, np.ones((len(ftr), 1))]), np.asarray(ytr, float), rcond=None)
    return np.hstack([fte, np.ones((len(fte), 1))]) @ w


def affine_r2(ftr, ytr, fte, yte):
    """R^2 on (fte, yte) of an affine least-squares map fitted on (ftr, ytr); per column when y is 2-D."""
    return r2_score(yte, affine_fit_predict(ftr, ytr, fte))


def per_side_affine_r2(ftr, ytr, str_, fte, yte, ste):
    """R^2 over all of (fte, yte) of a piecewise-affine read-out: one affine map per stance side (str_, ste:
    the side of each sample), each fitted on that side's training samples. A side with no training
    samples predicts the training mean."""
    ytr = np.asarray(ytr, float)
    pred = np.empty((len(fte),) + ytr.shape[1:])
    str_, ste = np.asarray(str_), np.asarray(ste)
    for s in np.unique(ste):
        a, b = str_ == s, ste == s
        pred[b] = affine_fit_predict(np.asarray(ftr)[a], ytr[a], np.asarray(fte)[b]) if a.sum() > 1 else ytr.mean(0)
    return r2_score(yte, pred)


def knn_indices(ftr, fte, k=K_NEIGHBOURS, chunk=512):
    """(len(fte), k) indices into ftr of each test point's k nearest training points (Euclidean),
    nearest first."""
    ftr, fte = np.asarray(ftr, float), np.asarray(fte, float)
    k = min(k, len(ftr))
    n2 = (ftr ** 2).sum(axis=1)
    out = np.empty((len(fte), k), dtype=np.int64)
    for i in range(0, len(fte), chunk):
        q = fte[i:i + chunk]
        d2 = n2[None, :] - 2.0 * q @ ftr.T + (q ** 2).sum(axis=1)[:, None]
        part = np.argpartition(d2, k - 1, axis=1)[:, :k]
        order = np.argsort(np.take_along_axis(d2, part, axis=1), axis=1, kind="stable")
        out[i:i + chunk] = np.take_along_axis(part, order, axis=1)
    return out


def knn_r2(ftr, ytr, fte, yte, k=K_NEIGHBOURS):
    """R^2 on (fte, yte) of the mean of each test point's k nearest training targets."""
    idx = knn_indices(ftr, fte, k)
    return r2_score(yte, np.asarray(ytr, float)[idx].mean(axis=1))


def knn_classify(ftr, ctr, fte, k=K_NEIGHBOURS):
    """Majority label of each test point's k nearest training points; a tie goes to the tied label whose
    nearest member is closest."""
    idx = knn_indices(ftr, fte, k)
    labels, codes = np.unique(np.asarray(ctr), return_inverse=True)
    nb = codes[idx]                                              # (n, k), nearest first
    votes = np.zeros((len(nb), len(labels)), dtype=np.int64)
    np.add.at(votes, (np.repeat(np.arange(len(nb)), nb.shape[1]), nb.ravel()), 1)
    top = votes == votes.max(axis=1, keepdims=True)
    first = np.array([next(c for c in row if t[c]) for row, t in zip(nb, top)])
    return labels[first]


def balanced_accuracy(c_true, c_pred):
    """Mean over the true classes of the fraction of each that is predicted right (chance: 1 / classes)."""
    c_true, c_pred = np.asarray(c_true), np.asarray(c_pred)
    return float(np.mean([np.mean(c_pred[c_true == c] == c) for c in np.unique(c_true)]))


def knn_balanced_accuracy(ftr, ctr, fte, cte, k=K_NEIGHBOURS):
    return balanced_accuracy(cte, knn_classify(ftr, ctr, fte, k))


def split_per_class(c, frac=0.6):
    """(train, test) indices: the first frac of each class's samples (in order) to fit, the rest to score.
    Consecutive samples of one run are nearly alike, so a random split would score on neighbours."""
    c = np.asarray(c)
    tr = np.zeros(len(c), bool)
    for s in np.unique(c):
        idx = np.where(c == s)[0]
        tr[idx[:int(frac * len(idx))]] = True
    return np.where(tr)[0], np.where(~tr)[0]


def separation(ftr, fte, ytr, yte, ctr, cte, str_, ste, k=K_NEIGHBOURS):
    """Every metric of one view: k-NN R^2 of y, k-NN balanced accuracy of the class c, affine R^2 and
    per-stance-side affine R^2 of y (y one column)."""
    return {"knn_r2": knn_r2(ftr, ytr, fte, yte, k),
            "knn_bacc": knn_balanced_accuracy(ftr, ctr, fte, cte, k),
            "affine_r2": affine_r2(ftr, ytr, fte, yte),
            "side_affine_r2": per_side_affine_r2(ftr, ytr, str_, fte, yte, ste),
            "k": int(k), "classes": int(len(np.unique(cte))), "dims": int(np.asarray(ftr).shape[1])}
