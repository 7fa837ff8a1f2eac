"""python -m train.probe_labels RUN: how much of ALIP's foot placement the policy's inputs determine.

Takes the ALIP-driven round 0 of a `python -m train imitate` run (RUN/data.npz, RUN/log.csv) and
fits the policy's network (128x128 ReLU, as nets.Policy, without the tanh) to the landing labels
twice: from the whole observation s = (z, e_vbar, v^d, a_prev) and from s without z. Prints the
held-out RMSE (20 % split) of each landing component in metres. If dropping z costs nothing, the
latent carries none of what ALIP's feedback uses beyond the other inputs.
"""
import argparse
import csv
import sys
from pathlib import Path

import numpy as np


def fit_rmse(torch, X, Y, epochs, seed):
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    idx = rng.permutation(len(X))
    tr, te = idx[: int(0.8 * len(X))], idx[int(0.8 * len(X)):]
    m, s = X[tr].mean(0), X[tr].std(0) + 1e-6
    Xt = torch.tensor((X - m) / s, dtype=torch.float32)
    Yt = torch.tensor(Y, dtype=torch.float32)
    net = torch.nn.Sequential(torch.nn.Linear(X.shape[1], 128), torch.nn.ReLU(), torch.nn.Linear(128, 128),
                              torch.nn.ReLU(), torch.nn.Linear(128, Y.shape[1]))
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    trt = torch.tensor(tr)
    for _ in range(epochs):
        perm = trt[torch.randperm(len(tr))]
        for i in range(0, len(perm), 256):
            j = perm[i:i + 256]
            loss = ((net(Xt[j]) - Yt[j]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        return np.sqrt(((net(Xt[te]) - Yt[te]) ** 2).mean(0).numpy())


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m train.probe_labels", description=__doc__.splitlines()[0])
    p.add_argument("run", help="a train/imitate.py output folder")
    p.add_argument("--epochs", type=int, default=150)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    import torch
    torch.set_num_threads(1)
    run = Path(a.run)
    with open(run / "log.csv", newline="") as f:
        n0 = int(next(csv.DictReader(f))["samples"])  # round 0: ALIP acted
    d = np.load(run / "data.npz")
    X, Y = d["X"][:n0].astype(np.float64), d["Y"][:n0, :2].astype(np.float64)
    n = X.shape[1] - 8
    full = fit_rmse(torch, X, Y, a.epochs, a.seed)
    noz = fit_rmse(torch, X[:, n:], Y, a.epochs, a.seed)
    print(f"probe_labels: {n0} ALIP samples of {run}, N = {n}; held-out RMSE of the landing label (x, y):")
    print(f"  s = (z, e_vbar, v^d, a_prev): {full[0] * 100:.1f} / {full[1] * 100:.1f} cm")
    print(f"  s without z:                  {noz[0] * 100:.1f} / {noz[1] * 100:.1f} cm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
