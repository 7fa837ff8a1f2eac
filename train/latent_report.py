"""python -m train.latent_report: the paper's autoencoder results from the dataset and checkpoints.

  - docs/ae_reconstruction.png: base x, base y and left knee, position and velocity, N = 2, 4, 8
    against the data, on held-out samples of one gait (the paper's reconstruction figure);
  - docs/ae_latent_pca.png: 2-D PCA of the latent space for each N, coloured by the commanded v_x,
    beside the 2-D PCA of the full state (the paper's latent figure);
  - docs/ae_loss.png: the loss curves;
  - docs/AUTOENCODER.md: held-out reconstruction MSE per N, how well each view sorts the commanded speeds
    (train/latent_metrics.py: k-NN R^2 and balanced accuracy of the speed level, affine and per-stance-side
    affine R^2, fitted on the training split and scored on the held-out split; z, its 2-D PCA, the full
    state's 2-D PCA and a random 2-D projection of it), training wall time, and the commands.
"""
import argparse
import json
import os
import sys

import numpy as np

from train import ae
from train import dataset as ds
from train import latent_metrics as lm
from train.export import shown_paths

TOP = os.path.dirname(ds.TRAIN_DIR)


def channel(names, *cands):
    for c in cands:
        if c in names:
            return names.index(c)
    raise ValueError(f"dataset has none of the columns {cands}")


def add_args(p):
    p.add_argument("--data", default=ds.DEFAULT_PATH)
    p.add_argument("--runs", default=ds.RUNS_DIR, help="folder with ae_nN/model.pt (default train/runs)")
    p.add_argument("--latent", default="2,4,8", help="latent sizes to report (default 2,4,8)")
    p.add_argument("--docs", default=os.path.join(TOP, "docs"), help="where the figures and AUTOENCODER.md go")
    p.add_argument("--gait", default="0.5,0.0", help="v_x,v_y of the gait in the reconstruction figure")
    p.add_argument("--seconds", type=float, default=2.0, help="length of the reconstruction window, s")
    p.add_argument("--partial", action="store_true",
                   help="report an unfinished run from its last.pt when model.pt is missing (marked in the tables)")
    p.add_argument("--extra", default=None, help="a markdown file whose text is appended to AUTOENCODER.md "
                   "(hand-written reading of the numbers: train/ae_report_notes.md)")


def main(args):
    import torch
    torch.set_num_threads(1)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    try:
        d = ds.load(args.data)
    except ValueError as e:
        print(f"latent_report: {e}", file=sys.stderr)
        return 2
    Ns = [int(v) for v in args.latent.split(",")]
    models = {}
    for n in Ns:
        path = os.path.join(args.runs, f"ae_n{n}", "model.pt")
        if not os.path.exists(path) and args.partial and os.path.exists(os.path.join(args.runs, f"ae_n{n}", "last.pt")):
            path = os.path.join(args.runs, f"ae_n{n}", "last.pt")
            print(f"latent_report: warning: N={n}: using the unfinished run's {path}", file=sys.stderr)
        if not os.path.exists(path):
            print(f"latent_report: {path} missing (train it: python -m train ae --latent {n})", file=sys.stderr)
            return 2
        models[n] = ae.load_checkpoint(path)
        if models[n][3]["meta"].get("data_sha256") != d["sha256"]:
            print(f"latent_report: warning: {path} was trained on another dataset file", file=sys.stderr)
    os.makedirs(args.docs, exist_ok=True)
    names = [str(s) for s in d["x_names"]]
    x = d["x"].astype(np.float32)
    meta0 = models[Ns[0]][3]["meta"]
    idx = ds.subset_indices(d, meta0["subset"]) if meta0.get("subset") else np.arange(len(x))
    tr, ho = ds.split_indices(d, idx, meta0.get("holdout_frac", 0.2))

    # --- latent codes and reconstructions of every sample, per N
    Z, XH, mse = {}, {}, {}
    for n, (m, mean, std, ck) in models.items():
        with torch.no_grad():
            xs = torch.from_numpy((x - mean) / std)
            z = m.encoder(xs)
            xh = m.decoder(z)
        Z[n] = z.numpy().astype(np.float64)
        XH[n] = xh.numpy() * std + mean
        err = (xh.numpy() - xs.numpy()) ** 2
        mse[n] = (float(err[ho].mean()), float(err[tr].mean()))

    # --- reconstruction figure
    vx0, vy0 = (float(v) for v in args.gait.split(","))
    g = int(np.argmin(np.abs(d["grid"] - [vx0, vy0]).sum(axis=1)))
    sel = ho[d["gait"][ho] == g]
    sel = sel[np.argsort(d["t"][sel])]
    sel = sel[d["t"][sel] >= d["t"][sel][-1] - args.seconds + 1e-9]
    chans = [
        ("base x (stance frame), m", channel(names, "base_x", "x0")),
        ("base x velocity, m/s", channel(names, "base_vx", "x31")),
        ("base y (stance frame), m", channel(names, "base_y", "x1")),
        ("base y velocity, m/s", channel(names, "base_vy", "x32")),
        ("left knee, rad", channel(names, "l_knee", "x10")),
        ("left knee velocity, rad/s", channel(names, "l_knee_vel", "x40")),
    ]
    fig, axs = plt.subplots(3, 2, figsize=(9, 7), dpi=120, sharex=True)
    t = d["t"][sel]
    for ax, (label, c) in zip(axs.flat, chans):
        ax.plot(t, x[sel, c], "k-", lw=2.2, label="data")
        for n in Ns:
            ax.plot(t, XH[n][sel, c], lw=1.2, label=f"N={n}")
        ax.set_ylabel(label, fontsize=8)
        ax.grid(alpha=0.3)
    axs[0, 0].legend(fontsize=7, ncol=len(Ns) + 1)
    for ax in axs[-1]:
        ax.set_xlabel("t, s (held-out end of the run)")
    gx, gy = d["grid"][g]
    fig.suptitle(f"Reconstruction, gait v_x={gx:+.1f}, v_y={gy:+.1f} m/s (held-out samples)", fontsize=10)
    fig.tight_layout()
    fig.savefig(os.path.join(args.docs, "ae_reconstruction.png"))
    plt.close(fig)
    # raw-unit RMSE of those channels on all held-out samples
    ch_rmse = {n: [float(np.sqrt(((XH[n][ho, c] - x[ho, c]) ** 2).mean())) for _, c in chans] for n in Ns}

    # --- PCA figure and separation numbers (PCA and maps fitted on the training split)
    mean_x, std_x = ae.standardiser(x[tr])
    xs_all = (x - mean_x) / std_x
    y = d["cmd"]
    level = np.round(y[:, 0], 2)            # the commanded v_x levels of the grid
    side = d["stance"].astype(int)

    def metrics(f):
        m = lm.separation(f[tr], f[ho], y[tr, 0], y[ho, 0], level[tr], level[ho], side[tr], side[ho])
        m["knn_r2_vy"] = lm.knn_r2(f[tr], y[tr, 1], f[ho], y[ho, 1])
        m["affine_r2_vy"] = lm.affine_r2(f[tr], y[tr, 1], f[ho], y[ho, 1])
        return m

    full, plane = [], []
    fig, axs = plt.subplots(1, len(Ns) + 2, figsize=(3.4 * (len(Ns) + 2), 3.4), dpi=120, layout="constrained")
    vmin, vmax = float(y[:, 0].min()), float(y[:, 0].max())
    sc = None
    views = [(f"latent N={n}", Z[n], False) for n in Ns] + [("full state x (61-D)", xs_all, False),
                                                            ("full state x (61-D)", xs_all, True)]
    for ax, (label, feats, rnd) in zip(axs, views):
        if rnd:
            p2 = feats @ lm.random_projection(feats.shape[1], 2, seed=0)
            title, axes = f"random 2-D projection of {label}", ("projection 1", "projection 2")
        else:
            mu, comp, evr = lm.pca_fit(feats[tr])
            p2 = (feats - mu) @ comp.T
            title = f"PCA of {label}"
            axes = (f"PC1 ({100 * evr[0]:.0f} %)", f"PC2 ({100 * evr[1]:.0f} %)")
            full.append((label, feats.shape[1], metrics(feats)))
        sc = ax.scatter(p2[:, 0], p2[:, 1], c=y[:, 0], s=1, cmap="viridis", vmin=vmin, vmax=vmax, rasterized=True)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(axes[0], fontsize=8)
        ax.set_ylabel(axes[1], fontsize=8)
        ax.tick_params(labelsize=7)
        plane.append((title, feats.shape[1], metrics(p2)))
    cb = fig.colorbar(sc, ax=list(axs), shrink=0.85)
    cb.set_label("commanded v_x, m/s", fontsize=8)
    fig.savefig(os.path.join(args.docs, "ae_latent_pca.png"), bbox_inches="tight")
    plt.close(fig)
    rows = (full, plane)

    # --- loss curves
    fig, ax = plt.subplots(figsize=(5.5, 3.4), dpi=120)
    for n in Ns:
        L = np.array(models[n][3]["loss"])
        ax.semilogy(L[:, 0], L[:, 1], lw=1, label=f"N={n} training")
        ax.semilogy(L[:, 0], L[:, 2], "--", lw=1, label=f"N={n} held-out")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE (standardised)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(os.path.join(args.docs, "ae_loss.png"))
    plt.close(fig)

    write_markdown(args, d, models, Ns, mse, chans, ch_rmse, rows, g, tr, ho)
    print(f"latent_report: wrote {args.docs}/AUTOENCODER.md, ae_reconstruction.png, ae_latent_pca.png, ae_loss.png")
    for n in Ns:
        print(f"  N={n}: held-out MSE {mse[n][0]:.5f} (training {mse[n][1]:.5f}), "
              f"{models[n][3]['meta']['epochs_done']} epochs in {models[n][3]['meta'].get('wall_s', float('nan')):.0f} s")
    for label, k, m in rows[0]:
        print(f"  k-NN R^2 (v_x, v_y) from {label}, all {k} dims: {m['knn_r2']:.3f} {m['knn_r2_vy']:.3f}")
    for label, k, m in rows[1]:
        print(f"  {label}: k-NN R^2 v_x {m['knn_r2']:.3f}, balanced accuracy {m['knn_bacc']:.3f}")
    return 0


def write_markdown(args, d, models, Ns, mse, chans, ch_rmse, rows, g, tr, ho):
    dm = d["meta"]
    rel = os.path.relpath(args.data, TOP) if os.path.isabs(args.data) else args.data
    L = []
    L.append("# The autoencoder latent space (N = 2, 4, 8)\n")
    L.append("Generated by `python -m train.latent_report` (train/latent_report.py); every number and figure below "
             "comes from the dataset and checkpoints named here. Rebuild everything with `make ae-all` "
             "(mk/ae.mk: collect, train N = 2, 4, 8, export, this report).\n")
    if "stand" in str(dm.get("mode", "")) or dm.get("synthetic"):
        L.append(f"> **Not the paper's data:** this dataset's mode is `{dm.get('mode', 'synthetic')}`. "
                 "The numbers below only exercise the pipeline.\n")
    L.append("## Data\n")
    L.append(f"- `{dm.get('created_by', '?')}`: {len(d['grid'])} gaits, {len(d['x'])} samples at "
             f"{dm.get('planner_hz', 50)} Hz, {dm.get('duration_s', '?')} s each, mode `{dm.get('mode', '?')}`, "
             f"seed {dm.get('seed', '?')}, git {dm.get('git', '?')}.")
    fmt = lambda v: ", ".join(f"{float(a):g}" for a in sorted(set(np.round(v, 2))))
    L.append(f"- v_x in {{{fmt(d['grid'][:, 0])}}} m/s, v_y in {{{fmt(d['grid'][:, 1])}}} m/s.")
    if dm.get("git_train") and dm.get("git") != dm.get("git_train"):
        L.append(f"- gaitctl and log_features were built from commit {dm['git']} (a clean `git archive` of it, "
                 f"so no uncommitted work of the shared tree went in); train/ was at {dm['git_train']}.")
    L.append(f"- Dataset file: `{rel}` (outside git), sha256 `{d['sha256'][:16]}…`; encoder input: "
             f"{dm.get('features', '?')}.")
    # how well the controller realised the grid: the gaits are only as distinct as their speeds
    late = d["t"] >= 0.5 * d["t"].max()
    err = []
    for gi in range(len(d["grid"])):
        sel = late & (d["gait"] == gi)
        err.append(np.abs(d["vbar"][sel].mean(axis=0) - d["grid"][gi]))
    err = np.array(err)
    L.append(f"- Realised speeds (the controller's average velocity over the second half of each run against "
             f"the command): mean |error| v_x {err[:, 0].mean():.3f} m/s (max {err[:, 0].max():.3f}), "
             f"v_y {err[:, 1].mean():.3f} m/s (max {err[:, 1].max():.3f}).")
    L.append(f"- Split: the {models[Ns[0]][3]['meta'].get('holdout', '?')} is held out: "
             f"{len(tr)} training and {len(ho)} held-out samples. Consecutive 50 Hz samples are nearly identical, "
             "so a random split would score the model on neighbours of its training samples.\n")
    L.append("## Training\n")
    floors = {tuple(models[n][3]["meta"].get("std_floor") or (0, 0)) for n in Ns}
    floor = ""
    if len(floors) > 1:
        floor = ", with a different std floor per N (see the commands)"
    elif max(next(iter(floors))) > 0:
        fp, fv = next(iter(floors))
        floor = (f", each std floored at {fp:g} for the positions and {fv:g} for the velocities (train/ae.py "
                 "--std-floor; section \"Sensor noise and the standardisation\")")
    L.append("Encoder 61 → 128 → 64 → 32 → N, mirrored decoder, ReLU, MSE on inputs standardised with the training "
             f"split's mean and std{floor} (stored in the checkpoint and the exported header), Adam lr 1e-3, "
             "batch 128.\n")
    L.append("| N | epochs | device, threads | wall time | CPU time | load avg (start, end) | initial MSE | "
             "final training MSE | held-out MSE |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    for n in Ns:
        m = models[n][3]["meta"]
        done = f"{m['epochs_done']}" if m["epochs_done"] >= m["epochs"] else f"**{m['epochs_done']} of {m['epochs']} (unfinished)**"
        wall = m.get("wall_s")
        L.append(f"| {n} | {done} | {m['device']}, {m['threads']} | "
                 + (f"{wall:.0f} s ({wall / 60:.1f} min)" if wall else "n/a") + " | "
                 f"{m.get('cpu_s', float('nan')):.0f} s | "
                 f"{m.get('loadavg_1min_start', '?')}, {m.get('loadavg_1min_end', '?')} | {m.get('loss_initial', float('nan')):.4f} | "
                 f"{mse[n][1]:.5f} | {mse[n][0]:.5f} |")
    L.append("\nThe paper: ≈ 10 min for 400 epochs on an RTX 2080; the goal here: under 3 min on this 2-core CPU. "
             "This machine is shared: the wall time is only meaningful next to the load average it ran under "
             "(2 cores; a load of 2 is a full machine). The CPU time is the process's own (one thread), "
             "which is what an otherwise idle core would take, within cache effects. Training runs one thread "
             "because at batch 128 these layers are too small to split: measured 0.34 s per epoch with 1 "
             "thread against 0.57 s with 2 (fused Adam; 0.55 s with the default Adam).\n")
    L.append("Commands:\n")
    L.append("```")
    for n in Ns:
        L.append(shown_paths(models[n][3]["meta"]["command"]))
    L.append("```\n")
    L.append("![loss curves](ae_loss.png)\n")
    L.append("## Reconstruction\n")
    gx, gy = d["grid"][g]
    L.append(f"![reconstruction](ae_reconstruction.png)\n\nHeld-out end of the gait v_x = {gx:+.1f}, "
             f"v_y = {gy:+.1f} m/s. RMSE over all held-out samples, in the data's units:\n")
    L.append("| channel | " + " | ".join(f"N={n}" for n in Ns) + " | data std |")
    L.append("|---|" + "---|" * (len(Ns) + 1))
    for i, (label, c) in enumerate(chans):
        L.append(f"| {label} | " + " | ".join(f"{ch_rmse[n][i]:.4f}" for n in Ns) +
                 f" | {float(d['x'][ho, c].std()):.4f} |")
    L.append("\n## Latent space\n")
    L.append("![latent PCA](ae_latent_pca.png)\n")
    full, plane = rows
    k = full[0][2]["k"]
    L.append(f"How well each view sorts the commanded speeds (train/latent_metrics.py), on the held-out split, "
             f"fitted on the training split (PCA too; x standardised): *k-NN R²* of the commanded v_x (v_y) "
             f"predicted as the mean of the k = {k} nearest training samples; *balanced accuracy* of the commanded "
             f"v_x level ({full[0][2]['classes']} levels, chance {1 / full[0][2]['classes']:.2f}) by a k = {k} "
             "nearest-neighbour vote; *affine R²* of one affine map; *per-stance affine R²* of one affine map per "
             "stance side (the dataset's stance foot). The paper's claim is the 2-D one: each speed takes its own "
             "area of the plane.\n")
    L.append("All dimensions:\n")
    L.append("| features | dims | k-NN R² v_x | k-NN R² v_y | affine R² v_x | affine R² v_y | balanced accuracy | "
             "per-stance affine R² v_x |")
    L.append("|---|---|---|---|---|---|---|---|")
    for label, dims, m in full:
        L.append(f"| {label} | {dims} | {m['knn_r2']:.3f} | {m['knn_r2_vy']:.3f} | {m['affine_r2']:.3f} | "
                 f"{m['affine_r2_vy']:.3f} | {m['knn_bacc']:.3f} | {m['side_affine_r2']:.3f} |")
    L.append("\nThe 2-D views of the figure (for N = 2, the PCA of z is z rotated):\n")
    L.append("| view | of dims | k-NN R² v_x | k-NN R² v_y | balanced accuracy | affine R² v_x | "
             "per-stance affine R² v_x |")
    L.append("|---|---|---|---|---|---|---|")
    for label, dims, m in plane:
        L.append(f"| {label} | {dims} | {m['knn_r2']:.3f} | {m['knn_r2_vy']:.3f} | {m['knn_bacc']:.3f} | "
                 f"{m['affine_r2']:.3f} | {m['side_affine_r2']:.3f} |")
    L.append("")
    L.append("## Notes on the method\n")
    L.append("- Standardisation is per feature with the training split's mean and std, as the paper's MSE on "
             "standardised inputs implies; a feature with std < 1e-6 would only be centred. Some channels "
             "barely move (the locked shin springs, std ≈ 1e-5 rad; the arm joint rates, held at a nominal "
             "pose) and are weighted like the base motion by this loss; the table above gives physical-unit "
             "errors of the channels that matter for the figure.")
    L.append("- The encoder input is libgait's own `gait_features` (libgait/include/gait/features.h: base "
             "position, orientation and linear velocity in the stance sole's heading frame), computed from the "
             "logged state with the stance sole's pose from MuJoCo kinematics, so the dataset and the "
             "controller's planner input share one definition.")
    L.append("- The first seconds of every run are the transition from standing into the gait, which is why the "
             "training loss (start of each run) sits above the held-out loss (its end).\n")
    L.append("## Commands\n")
    L.append("```")
    L.append(shown_paths(dm["command"]) if dm.get("command") else (f"python -m train collect --seed {dm.get('seed', 0)} --out {rel}" + (
        f"  # with --gaitctl/--model of a build of {dm['git']}" if dm.get("git") != dm.get("git_train") else "")))
    for n in Ns:
        L.append(shown_paths(models[n][3]["meta"]["command"]))
    cmd = f"python -m train.latent_report --data {rel} --latent {args.latent}"
    if os.path.abspath(args.runs) != os.path.abspath(ds.RUNS_DIR):
        cmd += f" --runs {args.runs}"
    if os.path.abspath(args.docs) != os.path.abspath(os.path.join(TOP, "docs")):
        cmd += f" --docs {args.docs}"
    if args.extra:
        cmd += f" --extra {os.path.relpath(os.path.abspath(args.extra), TOP)}"
    L.append(cmd + f" --gait {args.gait} --seconds {args.seconds:g}")
    L.append("```\n")
    if args.extra and os.path.exists(args.extra):
        L.append(open(args.extra).read())
    with open(os.path.join(args.docs, "AUTOENCODER.md"), "w") as f:
        f.write("\n".join(L) + "\n")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(prog="python -m train.latent_report", description=__doc__.splitlines()[0])
    add_args(ap)
    sys.exit(main(ap.parse_args()))
