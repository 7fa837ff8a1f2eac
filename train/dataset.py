"""The locomotion dataset file (`python -m train collect` writes it, `train ae` and the report read it).

One .npz, outside git (default train/runs/dataset.npz), M samples at 50 Hz:
  x        (M, 61) float64  encoder input: the state with the base pose in the stance-foot frame
  qpos     (M, 31), qvel (M, 30)  the raw state as the plant reports it (world frame)
  cmd      (M, 2)  commanded (v_x, v_y), m/s        vbar  (M, 2) measured average velocity, m/s
  action   (M, 4)  planner action (p_sw^x, p_sw^y, v_x, v_y)
  stance   (M,)    0 left, 1 right                   phase (M,) 0..1 within the step
  t        (M,)    simulated time, s                 gait  (M,) index into grid
  grid     (G, 2)  the commanded (v_x, v_y) of each gait
  x_names  (61,)   names of the columns of x
  meta     ()      JSON: git revision, seed, controller settings, gaitctl version, command line
"""
import hashlib
import json
import os
import subprocess

import numpy as np

TRAIN_DIR = os.path.dirname(os.path.abspath(__file__))
RUNS_DIR = os.path.join(TRAIN_DIR, "runs")
DEFAULT_PATH = os.path.join(RUNS_DIR, "dataset.npz")
NX = 61
NQ = 31
NV = 30
FIELDS = {"x": (NX,), "qpos": (31,), "qvel": (30,), "cmd": (2,), "vbar": (2,), "action": (4,),
          "stance": (), "phase": (), "t": (), "gait": ()}


def save(path, arrays, meta):
    """Writes atomically (a half-written dataset never carries the final name)."""
    for k, shape in FIELDS.items():
        a = arrays[k]
        if a.shape[1:] != shape:
            raise ValueError(f"dataset field {k}: shape {a.shape}, expected (M, {shape})")
    os.makedirs(os.path.dirname(os.path.abspath(path)) or ".", exist_ok=True)
    tmp = path + ".tmp.npz"
    np.savez_compressed(tmp, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)
    os.replace(tmp, path)


def sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for b in iter(lambda: f.read(1 << 20), b""):
            h.update(b)
    return h.hexdigest()


def load(path):
    if not os.path.exists(path):
        raise ValueError(f"{path}: no such dataset (make one with `python -m train collect`)")
    with np.load(path, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    missing = [k for k in (*FIELDS, "grid", "x_names", "meta") if k not in d]
    if missing:
        raise ValueError(f"{path}: not a locomotion dataset (missing {', '.join(missing)})")
    m = len(d["x"])
    for k, shape in FIELDS.items():
        if d[k].shape != (m, *shape):
            raise ValueError(f"{path}: field {k} has shape {d[k].shape}, expected {(m, *shape)}")
    if m == 0 or not np.isfinite(d["x"]).all():
        raise ValueError(f"{path}: empty or non-finite samples")
    d["meta"] = json.loads(str(d["meta"]))
    d["sha256"] = sha256(path)
    return d


def subset_indices(d, m):
    """m samples evenly spaced over the whole file (gait after gait), so every gait and the time
    order survive; all of them if m >= the number of samples."""
    n = len(d["x"])
    if m >= n:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, max(1, m))).astype(int))


def split_indices(d, idx, holdout):
    """(train, held-out) index arrays: the last `holdout` fraction of each gait's samples (by time) is held out."""
    tr, ho = [], []
    g = d["gait"][idx]
    for gi in np.unique(g):
        sel = idx[g == gi]
        sel = sel[np.argsort(d["t"][sel], kind="stable")]
        cut = len(sel) - max(1, int(round(holdout * len(sel))))
        tr.append(sel[:cut])
        ho.append(sel[cut:])
    tr = np.concatenate(tr) if tr else np.zeros(0, int)
    ho = np.concatenate(ho) if ho else np.zeros(0, int)
    return tr, ho


def git_rev():
    try:
        r = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True,
                           cwd=TRAIN_DIR, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, cwd=TRAIN_DIR, timeout=10)
        return r.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "") if r.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"
