"""python -m train.probe_labels: how much of ALIP's foot placement the policy's inputs carry.

ALIP walks the training environment under the paper's pushes (train/landing_labels.py). The same
network as the policy's (128 x 128 ReLU, linear output) is fitted to ALIP's landing point from
several input sets, and each is scored on held-out time (the last 0.2 of every environment's run):
- rest: e_vbar, v^d and a_prev's velocity offsets, what a policy has besides z (a_prev's landing part is
  left out: it is a copy of the answer in the data, and of the policy's own output in closed loop);
- z + rest: the encoder's latent added (--encoder: a header, weights/encoder_nN.h by default, or an
  autoencoder checkpoint);
- base + rest: the base position and velocity in the stance-foot frame instead (6 numbers);
- x + phase + rest: the encoder's whole 61-D input, the step phase and the stance side.
If z + rest is no better than rest, the latent carries nothing of foot placement that a policy could use
beyond the averaged velocity error. The RMSE (cm, landing x / y) is given over unpushed and pushed
samples late in the step (phase 0.55..0.8, just before the controller freezes the target) and over all
pushed samples. --csv writes the rows.
"""
import argparse
import csv
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
BASE_COLS = [0, 1, 2, 31, 32, 33]  # gait_features: base position, then base velocity, in the stance-foot frame


def fit_predict(torch, F, Y, tr, epochs, seed):
    """A 128 x 128 ReLU MLP fitted (Adam 1e-3, MSE, minibatch 256) to Y[tr] from F[tr], standardised on
    the training rows; its predictions for every row."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    m, s = F[tr].mean(0), F[tr].std(0) + 1e-6
    Ft = torch.tensor((F - m) / s, dtype=torch.float32)
    Yt = torch.tensor(Y, dtype=torch.float32)
    nn = torch.nn
    net = nn.Sequential(nn.Linear(F.shape[1], 128), nn.ReLU(), nn.Linear(128, 128), nn.ReLU(), nn.Linear(128, Y.shape[1]))
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    for _ in range(epochs):
        perm = rng.permutation(tr)
        for i in range(0, len(perm), 256):
            j = torch.from_numpy(perm[i:i + 256])
            loss = ((net(Ft[j]) - Yt[j]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        return net(Ft).numpy()


def encoder_fn(torch, path, latent):
    """x (M, 61) -> z (M, N) of a header or an autoencoder checkpoint."""
    path = Path(path)
    if path.suffix == ".h":
        from train.export import module_from_header
        mod = module_from_header(str(path))
    else:
        from train.ae import load_checkpoint
        model, mean, std, _ = load_checkpoint(str(path))
        mod = lambda x: model.encode((x - torch.from_numpy(mean)) / torch.from_numpy(std))  # noqa: E731
    def enc(x):
        with torch.no_grad():
            z = mod(torch.tensor(x, dtype=torch.float32)).numpy()
        if z.shape[1] != latent:
            raise ValueError(f"{path} gives a latent of {z.shape[1]}, not --latent {latent}")
        return z
    return enc


def probe(d, z, epochs, seed, torch):
    """Rows (inputs, RMSE dicts) on the collected data d with latent z."""
    from train.landing_labels import split
    tr, ho = split(d)
    rest = d["rest"]
    sets = [("rest", rest), ("z + rest", np.c_[z, rest]), ("base + rest", np.c_[d["x"][:, BASE_COLS], rest]),
            ("x + phase + rest", np.c_[d["x"], d["phase"], d["stance"], rest])]
    late = (d["phase"] >= 0.55) & (d["phase"] <= 0.8)
    groups = {"unpushed, late": ~d["pushed"] & late, "pushed, late": d["pushed"] & late, "pushed": d["pushed"]}
    rows = []
    for name, F in sets:
        err = fit_predict(torch, F, d["y"], tr, epochs, seed) - d["y"]
        r = {}
        for g, mask in groups.items():
            sel = ho[mask[ho]]
            r[g] = (100 * np.sqrt((err[sel] ** 2).mean(0))).tolist() if len(sel) else [float("nan")] * 2
            r[g + " n"] = int(len(sel))
        rows.append((name, r))
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m train.probe_labels", description=__doc__.splitlines()[0])
    p.add_argument("--latent", type=int, default=2, choices=(2, 4, 8))
    p.add_argument("--encoder", default=None, help="encoder header or autoencoder checkpoint (default weights/encoder_nN.h)")
    p.add_argument("--steps", type=int, default=8000, help="planner steps per environment (default 8000)")
    p.add_argument("--envs", type=int, default=4)
    p.add_argument("--epochs", type=int, default=60, help="epochs of each fit")
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--lib", default=None, help="libgait_env.so (default $GAIT_BUILD or build/; its encoder is not used)")
    p.add_argument("--csv", default=None, help="write the rows here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    if a.steps < 10 or not 1 <= a.envs <= 8 or a.epochs < 1:
        print("probe_labels: --steps must be >= 10, --envs 1..8, --epochs >= 1", file=sys.stderr)
        return 2
    enc_path = Path(a.encoder or REPO / "weights" / f"encoder_n{a.latent}.h")
    if not enc_path.exists():
        print(f"probe_labels: {enc_path} not found", file=sys.stderr)
        return 2
    import torch
    from tqdm import tqdm
    from train import landing_labels as ll
    torch.set_num_threads(1)
    try:
        enc = encoder_fn(torch, enc_path, a.latent)
    except (ValueError, KeyError, OSError) as e:
        print(f"probe_labels: {e}", file=sys.stderr)
        return 2
    with tqdm(total=a.steps, desc="ALIP under pushes", unit="step", disable=a.quiet, mininterval=1.0) as bar:
        d = ll.collect(a.steps, envs=a.envs, seed=a.seed, rand=ll.PUSH_RAND, lib=a.lib, progress=bar.update)
    try:
        z = enc(d["x"])
    except ValueError as e:
        print(f"probe_labels: {e}", file=sys.stderr)
        return 2
    rows = probe(d, z, a.epochs, a.seed, torch)
    groups = ["unpushed, late", "pushed, late", "pushed"]
    print(f"probe_labels: {len(d['x'])} ALIP states ({d['falls']} falls, {d['pushed'].mean():.2f} pushed), "
          f"encoder {enc_path.name}; held-out RMSE of ALIP's landing point x / y, cm:")
    print(f"  {'inputs':18s}" + "".join(f"{g + ' (' + str(rows[0][1][g + ' n']) + ')':>24s}" for g in groups))
    for name, r in rows:
        print(f"  {name:18s}" + "".join(f"{r[g][0]:>14.1f} / {r[g][1]:<7.1f}" for g in groups))
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["inputs"] + [f"{g} {c}" for g in groups for c in ("x_cm", "y_cm", "n")])
            for name, r in rows:
                w.writerow([name] + [v for g in groups for v in (round(r[g][0], 2), round(r[g][1], 2), r[g + " n"])])
    return 0


if __name__ == "__main__":
    sys.exit(main())
