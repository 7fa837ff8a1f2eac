"""train/recipe.py on a tiny recipe (a second of data, two epochs, two PPO phases of a few dozen samples, a
0.3 s screen) into a temporary folder: every stage runs, a stopped run resumes where it stopped, the
headers record the recipe and its hash and go with their own encoder, and a changed finished stage is
refused. Also the repository's recipes (train/recipes/nN.toml) parse and plan (--dry-run)."""
import hashlib
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import needs_plain_libgait_so

ROOT = Path(__file__).resolve().parents[2]
GAITCTL = os.environ.get("GAITCTL", str(ROOT / "build" / "gaitctl"))
BUILD = os.environ.get("GAIT_BUILD", os.path.dirname(os.path.abspath(GAITCTL)))

TINY = """# a smoke recipe: seconds per stage
latent = 2
seed = 1
[collect]
args = ["--duration", "1", "--vx", "0.3", "--vy", "0", "--jobs", "1", "--quiet"]
[ae]
args = ["--epochs", "2", "--quiet"]
[ppo_all]
args = ["--envs", "2", "--steps", "6", "--max-steps", "10", "--minibatch", "6", "--epochs", "1", "--snapshot-every", "1",
        "--quiet"]
[[ppo]]
until = 24
args = []
[[ppo]]
until = 48
args = ["--clamp-penalty", "0.1", "--critic-warmup", "1"]
[screen]
args = ["--from", "1", "--every", "1", "--profile", "{recipe_dir}/p.txt", "--gate-seeds", "1", "--rank-seeds", ""]
"""


def recipe(*args):
    return subprocess.run([sys.executable, "-m", "train.recipe", *map(str, args), "--build", BUILD], cwd=ROOT,
                          capture_output=True, text=True, timeout=1800)


def define(text, name):
    m = re.search(rf"^#define {name} (.*)$", text, flags=re.M)
    return m and m.group(1).strip().strip('"')


@needs_plain_libgait_so
def test_tiny_recipe_stops_resumes_and_records_itself(tmp_path):
    (tmp_path / "p.txt").write_text("0 0 0\n0.3 0 0\n")
    rfile = tmp_path / "tiny.toml"
    rfile.write_text(TINY)
    out, w = tmp_path / "run", tmp_path / "weights"
    r = recipe(rfile, "--out", out, "--weights-out", w, "--stop-after", "ppo.1")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "stopped after PPO phase 1" in r.stdout and not w.exists()
    import torch
    assert torch.load(out / "ppo" / "state.pt", weights_only=False)["samples"] == 24
    # a finished PPO phase's options changed before the rest ran: refused
    rfile.write_text(TINY.replace('until = 24\nargs = []', 'until = 24\nargs = ["--lr", "1e-3"]'))
    r = recipe(rfile, "--out", out, "--weights-out", w)
    assert r.returncode == 2 and "PPO phase 1 was run with other options" in r.stderr, r.stdout + r.stderr
    rfile.write_text(TINY)
    r = recipe(rfile, "--out", out, "--weights-out", w)
    assert r.returncode == 0, r.stdout + r.stderr
    for st in ("collect", "ae", "lib"):
        assert f"recipe: {st}: done (skipped)" in r.stdout
    # the second phase went on from the first (--resume, its option recorded); the first was not rerun
    ppo_cmds = [ln for ln in r.stdout.splitlines() if " -m train ppo " in ln]
    assert len(ppo_cmds) == 1 and "--resume" in ppo_cmds[0] and "--max-samples 48" in ppo_cmds[0]
    st = torch.load(out / "ppo" / "state.pt", weights_only=False)
    assert st["samples"] == 48 and st["w_clamps"] == [{"iter": 2, "w_clamp": 0.1}]
    # the pick is the screen's rule over its CSV
    from train.screen import pick, read_rows
    best = pick(read_rows(out / "screen.csv"))["name"]
    assert f"(policy: {best})" in r.stdout
    sha = hashlib.sha256(TINY.encode()).hexdigest()
    heads = {k: (w / f"{k}_n2.h").read_text() for k in ("encoder", "decoder", "policy")}
    for k, h in heads.items():
        assert define(h, f"GAIT_W_{k.upper()}_N2_RECIPE_SHA256") == sha, k
        assert "until = 48" in h and "clamp-penalty" in h  # the whole recipe's text (as a C string)
        assert (w / "vectors" / f"{k}_n2.h").exists()
    # the policy goes with this run's encoder (the one its private libgait.so was built with), not weights/'s
    enc = define(heads["encoder"], "GAIT_W_ENCODER_N2_SHA256")
    assert define(heads["policy"], "GAIT_W_POLICY_N2_ENCODER_SHA256") == enc
    assert enc != define((ROOT / "weights" / "encoder_n2.h").read_text(), "GAIT_W_ENCODER_N2_SHA256")
    assert "clamp penalty 0.1 per moved landing target from iteration 3" in heads["policy"]
    assert "--seed 1" in heads["policy"]
    # a finished run reruns nothing
    r = recipe(rfile, "--out", out, "--weights-out", w)
    assert r.returncode == 0 and " -m train " not in r.stdout, r.stdout
    # a phase appended to the finished recipe: the run goes on from its state (the first two phases are not
    # rerun), then screens and exports again, with the grown recipe in the headers
    grown = TINY.replace("[screen]", '[[ppo]]\nuntil = 60\nargs = ["--lr", "1e-4"]\n[screen]')
    rfile.write_text(grown)
    r = recipe(rfile, "--out", out, "--weights-out", w)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "1 PPO phase(s) after the 2 this run finished" in r.stdout
    ppo_cmds = [ln for ln in r.stdout.splitlines() if " -m train ppo " in ln]
    assert len(ppo_cmds) == 1 and "--resume" in ppo_cmds[0] and "--max-samples 60" in ppo_cmds[0]
    assert torch.load(out / "ppo" / "state.pt", weights_only=False)["samples"] == 60
    assert " -m train.screen " in r.stdout
    assert define((w / "policy_n2.h").read_text(), "GAIT_W_POLICY_N2_RECIPE_SHA256") == \
        hashlib.sha256(grown.encode()).hexdigest()
    # a phase appended while an earlier one changed: refused
    rfile.write_text(grown.replace('until = 24\nargs = []', 'until = 24\nargs = ["--lr", "1e-3"]')
                     .replace("until = 60", "until = 72"))
    r = recipe(rfile, "--out", out, "--weights-out", w)
    assert r.returncode == 2 and "was run with other options" in r.stderr, r.stdout + r.stderr
    rfile.write_text(TINY)
    # a finished stage's options changed: another recipe, refused
    rfile.write_text(TINY.replace('"--epochs", "2"', '"--epochs", "3"'))
    r = recipe(rfile, "--out", out, "--weights-out", w)
    assert r.returncode == 2 and "stage ae was run with other options" in r.stderr
    rfile.write_text(TINY.replace('until = 48\nargs = [', 'until = 48\nargs = ["--lr", "1e-3", '))
    r = recipe(rfile, "--out", out, "--weights-out", w)
    assert r.returncode == 2 and "stage ppo was run with other options" in r.stderr


def test_recipe_refusals(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.replace('args = ["--epochs", "2", "--quiet"]', 'args = ["--epochs", "2", "--seed", "3"]'))
    r = recipe(bad, "--dry-run")
    assert r.returncode == 2 and "[ae] gives --seed: the runner sets it" in r.stderr
    bad.write_text(TINY.replace("until = 48", "until = 20"))
    r = recipe(bad, "--dry-run")
    assert r.returncode == 2 and "`until` (samples) must be an integer above the previous phase's" in r.stderr
    r = recipe(tmp_path / "none.toml")
    assert r.returncode == 2 and "none.toml not found" in r.stderr
    r = recipe(ROOT / "train" / "recipes" / "n2.toml", "--stop-after", "nothing")
    assert r.returncode == 2 and "not a stage" in r.stderr


@pytest.mark.parametrize("name", ["n2", "n4", "n8", "n2_scratch", "n2_denoise"])
def test_repository_recipes_plan(name, tmp_path):
    n = int(name[1])
    r = recipe(ROOT / "train" / "recipes" / f"{name}.toml", "--dry-run", "--out", tmp_path / "dry")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    ppo = [ln for ln in lines if " -m train ppo " in ln]
    assert all(f"--latent {n} " in ln and "--seed 0 " in ln for ln in ppo)
    ae = [ln for ln in lines if " -m train ae " in ln]
    assert len(ae) == 1 and "--std-floor" not in ae[0]  # the standardisation floor is train/ae.py's default
    if name == "n2_scratch":  # the paper's method: six phases from scratch, to 19 333 120 samples
        assert len(ppo) == 6 and "--init" not in ppo[0] and all("--resume" in ln for ln in ppo[1:])
        assert "--max-samples 19333120" in ppo[-1]
    elif name == "n2":  # the deployed N = 2: the landing head, a DAgger imitation with pushes, its refit
        assert not ppo and "--landing-steps 8000" in ae[0] and "--input-noise" not in ae[0]
        assert any(" -m train imitate " in ln and "--rand" in ln and "push_force" in ln for ln in lines)
        assert any(" -m train imitate " in ln and "--refit" in ln for ln in lines)
        assert all("--height-range" not in ln for ln in lines)  # the 1.0 m base height only, as in the paper
        assert any(" -m train export " in ln for ln in lines)
    elif name == "n2_denoise":  # n2's, on a denoising autoencoder, with the DAgger rounds as fallbacks
        assert not ppo and "--landing-steps 8000" in ae[0] and "--input-noise" in ae[0]
        screen = [ln for ln in lines if " -m train.screen " in ln]
        assert len(screen) == 1 and "refit/model.pt" in screen[0] and "imitate/model_r10.pt" in screen[0]
        assert all("--height-range" not in ln for ln in lines)
    else:       # N = 4 and 8: a fine-tune of the refit of a DAgger imitation
        assert ppo and "--init" in ppo[0] and "refit/model.pt" in ppo[0]
        assert any(" -m train imitate " in ln and "--refit" in ln for ln in lines)
    assert not (tmp_path / "dry").exists() or not any((tmp_path / "dry").iterdir())


def test_recipe_ray_table_and_flags(tmp_path):
    rfile = tmp_path / "r.toml"
    rfile.write_text(TINY + '[ray]\naddress = "local"\nworkers = 2\n')
    r = recipe(rfile, "--dry-run", "--out", tmp_path / "dry")
    ppo = [ln for ln in r.stdout.splitlines() if " -m train ppo " in ln]
    assert r.returncode == 0 and len(ppo) == 2 and all(ln.endswith("--ray local --workers 2") or
                                                       "--ray local --workers 2 --resume" in ln for ln in ppo), r.stdout
    screen = [ln for ln in r.stdout.splitlines() if " -m train.screen " in ln]
    assert len(screen) == 1 and screen[0].endswith("--ray local"), r.stdout  # its simulations on the same cluster
    # beside a [rand] table: every phase gets both
    both = tmp_path / "both.toml"
    both.write_text(TINY + '[rand]\npush_prob = 0.5\npush_force = [0, 40]\n[ray]\naddress = "local"\nworkers = 2\n')
    r = recipe(both, "--dry-run", "--out", tmp_path / "dry_both")
    ppo = [ln for ln in r.stdout.splitlines() if " -m train ppo " in ln]
    assert r.returncode == 0 and len(ppo) == 2 and all("--ray local --workers 2" in ln and "--rand" in ln and
                                                       '"push_prob": 0.5' in ln for ln in ppo), r.stdout + r.stderr
    # the command's --ray and --workers over the table's; [ray] is no part of a stage's hash
    r = recipe(rfile, "--dry-run", "--out", tmp_path / "dry", "--ray", "head:6379", "--workers", "8")
    assert "--ray head:6379 --workers 8" in r.stdout
    assert [ln for ln in r.stdout.splitlines() if " -m train.screen " in ln][0].endswith("--ray head:6379")
    from train.recipe import Runner, parse
    plain = tmp_path / "plain.toml"
    plain.write_text(TINY)
    assert Runner(parse([str(rfile)])).hashes() == Runner(parse([str(plain)])).hashes()
    for bad, msg in (('[ray]\nworkers = 0\n', "[ray] takes address"), ('[ray]\nnodes = 2\n', "[ray] takes address")):
        rfile.write_text(TINY + bad)
        r = recipe(rfile, "--dry-run")
        assert r.returncode == 2 and msg in r.stderr, r.stderr
    rfile.write_text(TINY.replace('"--quiet"]\n[[ppo]]', '"--quiet", "--workers", "2"]\n[[ppo]]', 1))
    r = recipe(rfile, "--dry-run")
    assert r.returncode == 2 and "where PPO samples is the [ray] table" in r.stderr, r.stderr
