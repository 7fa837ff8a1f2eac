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
