"""python -m train ae --latent N: the autoencoder of the paper on the locomotion dataset.

Encoder 61 -> 128 -> 64 -> 32 -> N, mirrored decoder, ReLU, MSE on standardised inputs, Adam lr 1e-3,
batch 128, 400 epochs (the paper's settings). The inputs are standardised with the mean and std of the
training split; both go into the checkpoint so the exported C encoder takes raw features.

Held-out split: the last --holdout fraction of every gait's time series (consecutive 50 Hz samples are
nearly identical, so a random split would test on neighbours of training samples).

--landing-steps S (not in the paper; docs/TRAINING.md "What the latent carries of foot placement"): ALIP
also walks the training environment under the paper's pushes for S planner steps (train/landing_labels.py);
those states join the reconstruction, and a head on (z, e_vbar, v^d, a_prev offsets) learns ALIP's
landing point with weight --landing-weight. The head stays in the checkpoint; the exported encoder is the
same network as without it.

--input-noise JSON (not in the paper): a denoising autoencoder. Each training sample's encoder input gets
sensor errors (joint-angle noise, bias and offsets, joint-rate, gyro and base-velocity noise, up to the
sizes given), the reconstruction target and the landing label stay clean (docs/TRAINING.md, "A denoising
autoencoder").

Outputs in --out (default train/runs/ae_nN/): model.pt (final checkpoint), last.pt (written every
--ckpt-every epochs, so an interrupted run keeps its progress), loss.csv, loss.png, meta.json.
"""
import argparse
import csv
import json
import os
import subprocess
import sys
import time

import numpy as np

from train import dataset as ds
from train.dataset import NQ, NX, git_rev  # noqa: F401 (git_rev: re-exported)


def build_model(latent, torch=None):
    """The Autoencoder of train/nets.py (one definition shared with export and the C headers)."""
    from train import nets
    return nets.Autoencoder(latent)


def add_args(p):
    p.add_argument("--latent", type=int, required=True, metavar="N", help="latent dimension (the paper: 2, 4, 8)")
    p.add_argument("--data", default=ds.DEFAULT_PATH, help=f"dataset from `python -m train collect` (default {ds.DEFAULT_PATH})")
    p.add_argument("--out", default=None, help="output folder (default train/runs/ae_nN)")
    p.add_argument("--epochs", type=int, default=400)
    p.add_argument("--batch", type=int, default=128)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--holdout", type=float, default=0.2, help="held-out fraction: the end of every gait's run (default 0.2)")
    p.add_argument("--subset", type=int, default=0, metavar="M",
                   help="use M samples evenly spaced over the dataset (smoke runs); 0: all")
    p.add_argument("--std-floor", type=float, nargs=2, default=list(STD_FLOOR), metavar=("POS", "VEL"),
                   help="smallest standardisation std of the position-like features (m, rad, quaternion) and of the "
                        f"velocities (m/s, rad/s) (default {STD_FLOOR[0]:g} {STD_FLOOR[1]:g}; 0 0: the dataset's std, "
                        "however small, which makes the encoder amplify sensor noise)")
    p.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"], help="auto: CUDA when present")
    # batch-128 matmuls of this size are too small to split: 1 thread measured 0.34 s per epoch, 2 threads 0.57 s
    p.add_argument("--threads", type=int, default=1, help="CPU threads (default 1: measured faster than 2 here)")
    p.add_argument("--ckpt-every", type=int, default=50, metavar="E", help="write last.pt every E epochs")
    p.add_argument("--landing-steps", type=int, default=0, metavar="S",
                   help="not in the paper: also drive the training environment with ALIP for S planner steps "
                        "(train/landing_labels.py; pushes by --landing-rand), add its states to the reconstruction "
                        "and train a head on (z, e_vbar, v^d, a_prev offsets) to predict ALIP's landing point: "
                        "the latent must then carry what foot placement needs (0: off, the paper's autoencoder)")
    p.add_argument("--landing-envs", type=int, default=4, help="environments for --landing-steps")
    p.add_argument("--landing-rand", default=None, metavar="JSON",
                   help="their per-episode pushes and worlds (train/env.py set_rand's fields; default the paper's "
                        "push range on every episode: train/landing_labels.py PUSH_RAND)")
    p.add_argument("--landing-weight", type=float, default=10.0, metavar="W",
                   help="the landing loss's weight against the reconstruction's (both MSE on standardised values)")
    p.add_argument("--input-noise", default=None, metavar="JSON",
                   help="not in the paper: a denoising autoencoder. Every training sample's encoder input gets sensor "
                        "errors, its reconstruction target and the landing head's label stay clean. JSON object of "
                        "the largest errors, raw units: " + ", ".join(f"{k} ({v})" for k, v in NOISE_KEYS.items()) +
                        "; each sample draws its own level U(0, 1) of each (of the bias: its value) (default none)")
    p.add_argument("--lib", default=None, help="libgait_env.so for --landing-steps (default $GAIT_BUILD or build/; "
                                               "its encoder is not used)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output folder's model.pt")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _repo_rel(path):
    """A path inside the repository relative to it (headers carry no machine-specific paths)."""
    top = os.path.dirname(ds.TRAIN_DIR)
    p = os.path.abspath(path)
    return os.path.relpath(p, top) if p.startswith(top + os.sep) else p


# The smallest std the inputs are scaled by (positions m, rad, quaternion; velocities m/s, rad/s): joint
# motions smaller than these carry no gait information, and without a floor the shin springs' 1e-5 rad
# of motion in ALIP's data made a 0.003 rad encoder noise move z by several of its stds per planner step
# (docs/AUTOENCODER.md, "Sensor noise and the standardisation").
STD_FLOOR = (0.01, 0.1)

# --input-noise's keys: the sensor errors of gait_world (gait/plant.h) on the encoder's features
# (gait/features.h): x[7..30] the joint angles, x[31..33] the base velocity, x[34..36] the gyro, x[37..60]
# the joint rates
NOISE_KEYS = {"enc": "joint-angle noise std, rad", "enc_bias": "one bias U(-b, b) on every joint angle, rad",
              "enc_offset": "each joint angle's own offset U(-o, o), rad", "enc_vel": "joint-rate noise std, rad/s",
              "gyro": "gyro noise std, rad/s", "vel": "base-velocity noise std, m/s"}
JOINTS, VEL, GYRO, RATES = slice(7, NQ), slice(NQ, NQ + 3), slice(NQ + 3, NQ + 6), slice(NQ + 6, NX)


def parse_noise(text):
    """--input-noise's JSON -> {key: largest error >= 0}; ValueError naming what is wrong."""
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"not JSON: {e}") from None
    if not isinstance(d, dict) or not d:
        raise ValueError("must be a non-empty JSON object")
    for k, v in d.items():
        if k not in NOISE_KEYS:
            raise ValueError(f"unknown key {k!r} (one of {', '.join(NOISE_KEYS)})")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v < 10:
            raise ValueError(f"{k}: {v!r} must be a number in [0, 10)")
    return {k: float(v) for k, v in d.items()}


def input_noise(shape, noise, std, gen, torch):
    """Sensor errors for a batch of standardised inputs (std: the standardisation's, a tensor): per
    sample and key a level U(0, 1) of --input-noise's largest error (enc_bias: one value U(-b, b) for
    all the joints), divided by std. Drawn on the CPU from gen, so a run repeats bit for bit."""
    b = shape[0]
    e = torch.zeros(shape)
    lvl = lambda: torch.rand(b, 1, generator=gen)  # noqa: E731
    if noise.get("enc"):
        e[:, JOINTS] += noise["enc"] * lvl() * torch.randn(b, NQ - 7, generator=gen)
    if noise.get("enc_bias"):
        e[:, JOINTS] += noise["enc_bias"] * (2 * torch.rand(b, 1, generator=gen) - 1)
    if noise.get("enc_offset"):
        e[:, JOINTS] += noise["enc_offset"] * lvl() * (2 * torch.rand(b, NQ - 7, generator=gen) - 1)
    for key, cols in (("enc_vel", RATES), ("gyro", GYRO), ("vel", VEL)):
        if noise.get(key):
            e[:, cols] += noise[key] * lvl() * torch.randn(b, cols.stop - cols.start, generator=gen)
    return (e / std.cpu()).to(std.device)


def standardiser(x, floor=None):
    """Mean and std per feature; a feature that never moves gets std 1 (it is then only centred),
    so a constant input neither divides by zero nor turns float noise into unit-size signals.
    floor (pos, vel): the smallest std of a position-like feature (x[:NQ]: m, rad, quaternion) and of a
    velocity (x[NQ:]: m/s, rad/s). Without it a feature that hardly moves in the dataset (the shin
    springs: 1e-5 rad) is scaled up as much, and a few milliradians of sensor noise move z by several
    of its standard deviations."""
    mean = x.mean(axis=0)
    std = x.std(axis=0)
    std = np.where(std < 1e-6, 1.0, std)
    if floor is not None:
        std = np.maximum(std, np.where(np.arange(x.shape[1]) < NQ, floor[0], floor[1]))
    return mean.astype(np.float32), std.astype(np.float32)


def save_checkpoint(path, torch, model, latent, mean, std, meta, loss_curve, extra=None):
    tmp = path + ".tmp"
    torch.save({**(extra or {}),
        "kind": "autoencoder",
        "latent": latent,
        "nx": NX,
        "hidden": list(model.encoder[i].out_features for i in range(0, len(model.encoder) - 1, 2)),
        "state_dict": model.state_dict(),
        "encoder": model.encoder.state_dict(),
        "decoder": model.decoder.state_dict(),
        "mean": torch.from_numpy(mean),
        "std": torch.from_numpy(std),
        "meta": meta,
        "loss": loss_curve,
    }, tmp)
    os.replace(tmp, path)


def load_checkpoint(path):
    """(model, mean, std, ckpt) with the model in eval mode on the CPU."""
    import torch
    ck = torch.load(path, map_location="cpu", weights_only=False)
    if ck.get("kind") != "autoencoder":
        raise ValueError(f"{path}: not an autoencoder checkpoint")
    model = build_model(int(ck["latent"]), torch)
    model.load_state_dict(ck["state_dict"])
    model.eval()
    return model, ck["mean"].numpy(), ck["std"].numpy(), ck


def plot_loss(path, rows, latent):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    e = [r[0] for r in rows]
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120)
    ax.semilogy(e, [r[1] for r in rows], label="training")
    ax.semilogy(e, [r[2] for r in rows], label="held-out")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE (standardised)")
    ax.set_title(f"autoencoder N={latent}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def landing_data(args):
    """--landing-steps: ALIP's landing points on the environment's states (train/landing_labels.py), with
    the split and the standardisation of the head's inputs and targets; None (after a message) on bad
    options."""
    from train import landing_labels as ll
    rand = ll.PUSH_RAND
    if args.landing_rand:
        from train import env as genv
        try:
            rand, world = genv.parse_rand(args.landing_rand)
            if world:
                raise ValueError('"world" is not taken here: the landing states are of the nominal world')
        except ValueError as e:
            print(f"train ae: --landing-rand: {e}", file=sys.stderr)
            return None
    if not 1 <= args.landing_envs <= 8 or args.landing_steps < 0 or args.landing_weight < 0:
        print("train ae: --landing-envs must be 1..8, --landing-steps and --landing-weight >= 0", file=sys.stderr)
        return None
    from tqdm import tqdm
    with tqdm(total=args.landing_steps, desc="ALIP landing labels", unit="step", disable=args.quiet,
              mininterval=1.0, dynamic_ncols=True) as bar:
        d = ll.collect(args.landing_steps, envs=args.landing_envs, seed=args.seed + 7919, rand=rand, lib=args.lib,
                       progress=bar.update)
    d["tr"], d["ho"] = ll.split(d, args.holdout)
    for k in ("rest", "y"):
        d[k + "_mean"] = d[k][d["tr"]].mean(0).astype(np.float32)
        d[k + "_std"] = (d[k][d["tr"]].std(0) + 1e-6).astype(np.float32)
    d["rand"] = rand
    return d


def landing_head(latent, n_rest, torch):
    """The auxiliary head: (z, standardised rest) -> standardised landing point; trained, then left out of
    the exported encoder."""
    nn = torch.nn
    return nn.Sequential(nn.Linear(latent + n_rest, 128), nn.ReLU(), nn.Linear(128, 128), nn.ReLU(), nn.Linear(128, 2))


def landing_loss(model, head, x, rest, y, torch):
    return torch.nn.functional.mse_loss(head(torch.cat([model.encode(x), rest], 1)), y)


def landing_rmse_cm(model, head, x, rest, y, land, torch):
    """Held-out RMSE of the head's landing point, per component, in cm."""
    with torch.no_grad():
        e = (head(torch.cat([model.encode(x), rest], 1)) - y).cpu().numpy() * land["y_std"]
    return [round(float(v), 2) for v in 100 * np.sqrt((e ** 2).mean(0))]


def evaluate(model, x, torch, batch=8192):
    """Mean squared error over x (standardised, a tensor on the model's device)."""
    if len(x) == 0:
        return float("nan")
    tot = 0.0
    with torch.no_grad():
        for i in range(0, len(x), batch):
            xb = x[i:i + batch]
            tot += float(((model(xb) - xb) ** 2).sum())
    return tot / (len(x) * x.shape[1])


def train(args):
    import torch
    if args.latent < 1 or args.latent > 32:
        print(f"train ae: --latent {args.latent}: must be 1..32", file=sys.stderr)
        return 2
    if args.epochs < 1 or args.batch < 1 or not (0 < args.holdout < 1):
        print("train ae: --epochs and --batch must be positive and --holdout in (0, 1)", file=sys.stderr)
        return 2
    if min(args.std_floor) < 0:
        print("train ae: --std-floor must be >= 0", file=sys.stderr)
        return 2
    noise = None
    if args.input_noise:
        try:
            noise = parse_noise(args.input_noise)
        except ValueError as e:
            print(f"train ae: --input-noise: {e}", file=sys.stderr)
            return 2
    out = args.out or os.path.join(ds.RUNS_DIR, f"ae_n{args.latent}")
    final = os.path.join(out, "model.pt")
    if os.path.exists(final) and not args.force:
        print(f"train ae: {final} exists; pass --force to overwrite it", file=sys.stderr)
        return 2
    try:
        data = ds.load(args.data)
    except (OSError, ValueError) as e:
        print(f"train ae: {e}", file=sys.stderr)
        return 2
    idx = np.arange(len(data["x"]))
    if args.subset:
        idx = ds.subset_indices(data, args.subset)
    tr, ho = ds.split_indices(data, idx, args.holdout)
    x = data["x"].astype(np.float32)
    land = None
    if args.landing_steps:
        land = landing_data(args)
        if land is None:
            return 2
    # the landing states join the reconstruction (their training split only) and the standardisation
    mean, std = standardiser(x[tr] if land is None else np.r_[x[tr], land["x"][land["tr"]]], args.std_floor)

    dev = args.device
    if dev == "auto":
        dev = "cuda" if torch.cuda.is_available() else "cpu"
    if dev == "cuda" and not torch.cuda.is_available():
        print("train ae: --device cuda but torch sees no CUDA device", file=sys.stderr)
        return 2
    torch.set_num_threads(max(1, args.threads))
    torch.manual_seed(args.seed)
    gen = torch.Generator().manual_seed(args.seed)
    model = build_model(args.latent, torch).to(dev)
    # fused Adam: one kernel for all 16 tensors instead of a loop; 0.34 s against 0.55 s per epoch here
    opt = torch.optim.Adam(model.parameters(), lr=args.lr, fused=True)
    xs = (x - mean) / std
    xtr = torch.from_numpy(xs[tr]).to(dev)
    xho = torch.from_numpy(xs[ho]).to(dev)
    head, n_data = None, len(tr)
    if land is not None:
        head = landing_head(args.latent, land["rest"].shape[1], torch).to(dev)
        opt = torch.optim.Adam(list(model.parameters()) + list(head.parameters()), lr=args.lr, fused=True)
        lx = torch.from_numpy(((land["x"] - mean) / std).astype(np.float32)).to(dev)
        lr_ = torch.from_numpy(((land["rest"] - land["rest_mean"]) / land["rest_std"]).astype(np.float32)).to(dev)
        ly = torch.from_numpy(((land["y"] - land["y_mean"]) / land["y_std"]).astype(np.float32)).to(dev)
        ltr, lho = (torch.from_numpy(land[k]).to(dev) for k in ("tr", "ho"))
        xtr = torch.cat([xtr, lx[ltr]])
    std_t = torch.from_numpy(std).to(dev)
    # its own generator: without --input-noise a run draws exactly what it drew before the option existed
    ngen = torch.Generator().manual_seed(args.seed + 104729)
    os.makedirs(out, exist_ok=True)

    meta = {
        "what": f"autoencoder 61-128-64-32-{args.latent} (ReLU), MSE on standardised inputs",
        "data": _repo_rel(args.data),
        "data_sha256": data["sha256"],
        "data_meta": data["meta"],
        "samples_train": int(len(tr)), "samples_heldout": int(len(ho)),
        "holdout": f"last {args.holdout:g} of each gait's time series", "holdout_frac": args.holdout,
        "subset": int(args.subset),
        "std_floor": args.std_floor,
        "epochs": args.epochs, "batch": args.batch, "lr": args.lr, "optimizer": "Adam", "seed": args.seed,
        "device": dev, "threads": torch.get_num_threads(), "torch": torch.__version__,
        "git": git_rev(),
        "command": "python -m train ae " + " ".join(sys.argv[2:] if sys.argv[1:2] == ["ae"] else sys.argv[1:]),
    }
    if land is not None:
        meta["what"] += (f", plus {args.landing_weight:g} x the MSE of ALIP's landing point predicted from z and the "
                         f"policy's other inputs on {len(land['x'])} states of the training environment")
        meta["landing"] = {"steps": args.landing_steps, "envs": args.landing_envs, "rand": land["rand"],
                           "weight": args.landing_weight, "samples": int(len(land["x"])),
                           "samples_train": int(len(land["tr"])), "falls": land["falls"],
                           "pushed_frac": round(float(land["pushed"].mean()), 4)}
    if noise is not None:
        meta["what"] += ", denoising: sensor errors on the encoder's inputs, clean targets"
        meta["input_noise"] = noise
    rows = []
    n = len(xtr)
    meta["loadavg_1min_start"] = round(os.getloadavg()[0], 2)
    t0, cpu0 = time.perf_counter(), time.process_time()
    loss0 = evaluate(model, xtr, torch)
    from tqdm import tqdm
    bar = tqdm(total=args.epochs, desc=f"ae N={args.latent}", unit="epoch", disable=args.quiet, mininterval=1.0,
               dynamic_ncols=True)
    for ep in range(1, args.epochs + 1):
        model.train()
        perm = torch.randperm(n, generator=gen).to(dev)
        if head is not None:  # one landing minibatch beside each reconstruction minibatch
            lperm = ltr[torch.randint(len(ltr), (n,), generator=gen).to(dev)]
        tot = 0.0
        for i in range(0, n, args.batch):
            xb = xtr[perm[i:i + args.batch]]
            xin = xb if noise is None else xb + input_noise(xb.shape, noise, std_t, ngen, torch)
            rec = torch.nn.functional.mse_loss(model(xin), xb)
            loss = rec
            if head is not None:
                j = lperm[i:i + args.batch]
                lin = lx[j] if noise is None else lx[j] + input_noise(lx[j].shape, noise, std_t, ngen, torch)
                loss = rec + args.landing_weight * landing_loss(model, head, lin, lr_[j], ly[j], torch)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            tot += float(rec.detach()) * len(xb)  # the logged training MSE is the reconstruction's (of noisy inputs)
        model.eval()
        tr_loss = tot / n
        ho_loss = evaluate(model, xho, torch)
        if head is not None:
            with torch.no_grad():
                land_ho = float(landing_loss(model, head, lx[lho], lr_[lho], ly[lho], torch))
        if not np.isfinite(tr_loss):
            print(f"\ntrain ae: loss became {tr_loss} at epoch {ep}", file=sys.stderr)
            return 1
        rows.append((ep, tr_loss, ho_loss) + ((land_ho,) if head is not None else ()))
        bar.set_postfix_str(f"train {tr_loss:.5f}, held-out {ho_loss:.5f}"
                            + (f", landing held-out {land_ho:.4f}" if head is not None else ""), refresh=False)
        bar.update(1)
        if args.ckpt_every and ep % args.ckpt_every == 0 and ep < args.epochs:
            save_checkpoint(os.path.join(out, "last.pt"), torch, model.to("cpu"), args.latent, mean, std,
                            dict(meta, epochs_done=ep), rows)
            model.to(dev)
    wall = time.perf_counter() - t0
    bar.close()
    model.to("cpu")
    # "trained" gates what weights/ may call trained: the whole run on walking data, not a smoke run
    walk = str(data["meta"].get("mode", "")).startswith("walk")
    # the machine is shared: the wall time means little without the load it ran under
    meta.update(loadavg_1min_end=round(os.getloadavg()[0], 2), cpu_s=round(time.process_time() - cpu0, 2))
    meta.update(epochs_done=args.epochs, wall_s=round(wall, 2), loss_initial=loss0,
                loss_train=rows[-1][1], loss_heldout=rows[-1][2], final_loss=f"held-out MSE {rows[-1][2]:.6f}",
                trained=bool(walk and not args.subset and args.epochs >= 400))
    if head is not None:
        meta.update(landing_heldout_mse=rows[-1][3], landing_heldout_rmse_cm=landing_rmse_cm(model, head, lx[lho], lr_[lho], ly[lho], land, torch),
                    final_loss=f"held-out MSE {rows[-1][2]:.6f}; landing held-out MSE {rows[-1][3]:.4f}")
    save_checkpoint(final, torch, model, args.latent, mean, std, meta, rows,
                    extra=None if head is None else {"landing_head": head.state_dict(), **{
                        k: torch.from_numpy(land[k]) for k in ("rest_mean", "rest_std", "y_mean", "y_std")}})
    last = os.path.join(out, "last.pt")
    if os.path.exists(last):
        os.remove(last)
    with open(os.path.join(out, "loss.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["epoch", "train_mse", "heldout_mse"] + (["landing_heldout_mse"] if head is not None else []))
        w.writerows(rows)
    with open(os.path.join(out, "meta.json"), "w") as f:
        json.dump(meta, f, indent=1, sort_keys=True)
    plot_loss(os.path.join(out, "loss.png"), rows, args.latent)
    print(f"ae N={args.latent}: {args.epochs} epochs on {len(tr)} samples ({dev}, {torch.get_num_threads()} threads) "
          f"in {wall:.1f} s wall; MSE train {rows[-1][1]:.5f}, held-out {rows[-1][2]:.5f} "
          f"(initial {loss0:.5f}); checkpoint {final}")
    return 0


def main(args):
    return train(args)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    add_args(ap)
    sys.exit(main(ap.parse_args()))
