"""The run folders of train/imitate.py and train/ppo.py: checkpoints read back (--resume, --init) and
the per-iteration CSV log, in one place so both commands check and append the same way."""
import csv
from pathlib import Path


class RunError(Exception):
    """A problem with the user's run folder or checkpoint: the command prints it and exits 2."""


def load_checkpoint(torch, path, latent, what, kind=None):
    """The torch checkpoint at path, refused (RunError naming `what`, e.g. "ppo: --init") when it is
    missing, of another kind (its "kind" key, when kind is given) or for another latent size."""
    if not Path(path).exists():
        raise RunError(f"{what}: {path} not found")
    ck = torch.load(path, map_location="cpu", weights_only=False)
    if (kind is not None and ck.get("kind") != kind) or ck.get("latent") != latent:
        raise RunError(f"{what}: {path} is not a {kind + ' ' if kind else ''}checkpoint for N = {latent}")
    return ck


def open_log(path, fields):
    """Opens the CSV log at path for appending rows with these columns and returns (file, writer).
    A new log gets its header; an older one with other columns is first rewritten with these (the
    missing values empty), so a resumed run after an upgrade keeps one consistent file."""
    path = Path(path)
    if path.exists():
        with open(path, newline="") as f:
            old = list(csv.DictReader(f))
        if old and list(old[0].keys()) != list(fields):
            with open(path, "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=fields, restval="")
                w.writeheader()
                for r in old:
                    w.writerow({k: r.get(k, "") for k in fields})
    new = not path.exists() or path.stat().st_size == 0
    f = open(path, "a", newline="")
    w = csv.DictWriter(f, fieldnames=fields)
    if new:
        w.writeheader()
    return f, w


def _c_string_value(lit):
    """The text of a C string literal as train/export.py's c_string writes it."""
    import re
    s = lit.strip()
    if len(s) < 2 or s[0] != '"' or s[-1] != '"':
        return s
    raw = re.sub(rb"\\([0-7]{3})", lambda m: bytes([int(m.group(1), 8)]), s[1:-1].encode("ascii"))
    return re.sub(rb'\\(["\\?])', rb"\1", raw).decode("utf-8")


def load_policy(torch, path, latent, what):
    """(nets.Policy, meta) from a policy checkpoint (.pt, nets.save_policy_checkpoint) or from the header
    `python -m train export` wrote from one (.h; weights/policy_nN.h or a copy elsewhere): both hold
    float32, so the header's network is the checkpoint's, bit for bit. meta has the keys that --init
    reads (what, samples_train, wall_s, trained, encoder_sha256, data). RunError (naming `what`)
    when the file is missing or is not an N = latent policy."""
    import re
    import numpy as np
    from train import nets
    path = Path(path)
    if path.suffix != ".h":
        ck = load_checkpoint(torch, path, latent, what, kind="policy")
        pol = nets.Policy(latent, layout=ck.get("layout", "paper"))
        pol.load_state_dict(ck["state_dict"])
        return pol, dict(ck.get("meta", {}))
    if not path.exists():
        raise RunError(f"{what}: {path} not found")
    from train.export import read_header
    defs, arrays = read_header(path)
    kinds = [k[:-len("_KIND")] for k, v in defs.items() if k.endswith("_KIND") and v.strip() == "GAIT_NET_POLICY"]
    if len(kinds) != 1 or defs.get(f"{kinds[0]}_LATENT", "").strip() != str(latent):
        raise RunError(f"{what}: {path} is not a policy header for N = {latent}")
    P = kinds[0]
    p = "gait_w_" + _c_string_value(defs[f"{P}_NAME"])
    dims = [int(defs[f"{P}_DIM{i}"]) for i in range(int(defs[f"{P}_NLAYERS"]) + 1)]
    layout = defs.get(f"{P}_LAYOUT", "GAIT_POLICY_LAYOUT_PAPER").strip().removeprefix("GAIT_POLICY_LAYOUT_").lower()
    from train.env import LAYOUTS
    if layout not in LAYOUTS:
        raise RunError(f"{what}: {path} names an unknown input layout {defs[f'{P}_LAYOUT'].strip()}")
    if (dims != nets.dims("policy", latent, layout) or defs.get(f"{P}_OUT_ACT", "").strip() != "GAIT_ACT_TANH"
            or np.any(arrays[f"{p}_out_bias"] != 0)):
        raise RunError(f"{what}: {path} is not the layout of nets.Policy (N + 8 -> 128 -> 128 -> 4, tanh, no output bias)")
    pol = nets.Policy(latent, scale=tuple(float(v) for v in arrays[f"{p}_out_scale"]), layout=layout)
    with torch.no_grad():
        for l, lin in enumerate(nets.linears(pol.net)):
            w = arrays[f"{p}_w{l}"].reshape(dims[l], dims[l + 1]).T
            lin.weight.copy_(torch.from_numpy(np.ascontiguousarray(w)))
            lin.bias.copy_(torch.from_numpy(arrays[f"{p}_b{l}"]))
        pol.in_mean.copy_(torch.from_numpy(arrays[f"{p}_in_mean"]))
        pol.in_std.copy_(torch.from_numpy(arrays[f"{p}_in_std"]))
    text = {k: _c_string_value(defs.get(f"{P}_{k}", '""')) for k in ("PRODUCER", "DATA", "TRAINING")}
    meta = {"what": text["PRODUCER"], "data": text["DATA"], "trained": defs.get(f"{P}_TRAINED", "0").strip() == "1",
            "encoder_sha256": _c_string_value(defs.get(f"{P}_ENCODER_SHA256", '""')) or None, "header": str(path)}
    m = re.search(r"(\d+) training samples", text["DATA"])
    if m:
        meta["samples_train"] = int(m.group(1))
    m = re.search(r"([\d.]+) s wall", text["TRAINING"])
    if m:
        meta["wall_s"] = float(m.group(1))
    return pol, meta


def policy_latent(torch, path):
    """The latent size N of a policy checkpoint or header (RunError when it is neither)."""
    path = Path(path)
    if not path.exists():
        raise RunError(f"{path} not found")
    if path.suffix == ".h":
        from train.export import read_header
        defs, _ = read_header(path)
        for k, v in defs.items():
            if k.endswith("_KIND") and v.strip() == "GAIT_NET_POLICY" and f"{k[:-5]}_LATENT" in defs:
                return int(defs[f"{k[:-5]}_LATENT"])
        raise RunError(f"{path} is not a policy header")
    ck = torch.load(path, map_location="cpu", weights_only=False)
    if not isinstance(ck, dict) or ck.get("kind") != "policy" or "latent" not in ck:
        raise RunError(f"{path} is not a policy checkpoint")
    return int(ck["latent"])
