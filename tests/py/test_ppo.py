"""python -m train ppo: a two-iteration smoke run (tiny batch), --resume, the export of its checkpoint,
and -- only once weights/policy_n2.h holds a trained policy -- the deployed policy walking 10 s at
0.8 m/s in `gaitctl sim` (its default planner)."""
import csv
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import needs_plain_libgait_so

ROOT = Path(__file__).resolve().parents[2]
GAITCTL = os.environ.get("GAITCTL", str(ROOT / "build" / "gaitctl"))
LIB = os.path.join(os.environ.get("GAIT_BUILD", os.path.dirname(os.path.abspath(GAITCTL))), "libgait_env.so")


def ppo(*args):
    return subprocess.run([sys.executable, "-m", "train", "ppo", "--lib", LIB, *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=900)


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def header_trained(h):
    return re.search(r"GAIT_W_POLICY_N2_TRAINED (\d)", h).group(1) == "1"


def export(ckpt, wout):
    r = subprocess.run([sys.executable, "-m", "train", "export", str(ckpt), "--out", str(wout)],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return (wout / "policy_n2.h").read_text()


@needs_plain_libgait_so
def test_two_iterations_resume_and_export(tmp_path):
    out = tmp_path / "run"
    common = ["--latent", "2", "--envs", "2", "--steps", "12", "--max-steps", "10", "--minibatch", "8",
              "--epochs", "2", "--seed", "3", "--out", str(out)]
    r = ppo(*common, "--iters", "2")
    assert r.returncode == 0, r.stderr
    log = rows(out / "log.csv")
    assert [int(x["iter"]) for x in log] == [1, 2]
    assert int(log[1]["samples"]) == 2 * 2 * 12
    # max_steps 10 with 12 steps per iteration: every environment finished an episode
    assert int(log[0]["episodes"]) >= 2 and float(log[0]["ep_len"]) <= 10
    for k in ("ep_return", "vel_err", "r_v", "r_L", "r_a", "kl"):
        assert log[1][k] != "", k
    # the environment's cost: OSQP iterations per controller tick (at least 2: residuals are checked
    # every 2nd iteration; at most max_iter 200); the limits' shares per planner step
    assert 2 <= float(log[1]["qp_iter"]) <= 200
    assert 0 <= float(log[1]["clamp_frac"]) and 0 <= float(log[1]["limit_frac"])
    assert (out / "state.pt").exists() and (out / "model.pt").exists() and (out / "last.pt").exists()
    r = ppo(*common, "--iters", "1", "--resume")
    assert r.returncode == 0, r.stderr
    log = rows(out / "log.csv")
    assert [int(x["iter"]) for x in log] == [1, 2, 3]
    assert int(log[2]["samples"]) == int(log[1]["samples"]) + 24
    # the checkpoint exports through train/export.py with honest metadata
    h = export(out / "last.pt", tmp_path / "weights")
    enc = (ROOT / "weights" / "encoder_n2.h").read_text()
    sha = re.search(r'GAIT_W_ENCODER_N2_SHA256 "([0-9a-f]+)"', enc).group(1)
    assert f"encoder sha256 {sha}" in h  # the latent space it learnt on (gait_latent_init checks it)
    assert "3 iterations" in h and "72 training samples" in h and "mean episode return" in h
    assert not header_trained(h)  # 72 samples of PPO from scratch is a smoke run, not a policy
    # the header is the checkpoint's network bit for bit, so training can go on from it
    import torch
    from train.runfiles import load_policy
    hdr = tmp_path / "weights" / "policy_n2.h"
    a, _ = load_policy(torch, out / "last.pt", 2, "test")
    b, meta = load_policy(torch, hdr, 2, "test")
    for k, v in a.state_dict().items():
        assert torch.equal(v, b.state_dict()[k]), k
    s = torch.randn(64, 10) * 3
    assert torch.equal(a(s), b(s))
    assert meta["samples_train"] == 72 and meta["trained"] is False and meta["encoder_sha256"] == sha
    cont = tmp_path / "cont"
    r = ppo(*common[:-1], str(cont), "--iters", "1", "--init", str(hdr), "--critic-warmup", "1")
    assert r.returncode == 0, r.stderr
    st = torch.load(cont / "state.pt", weights_only=False)
    assert torch.equal(st["policy"]["in_mean"], a.in_mean) and torch.equal(st["policy"]["net.0.weight"], a.net[0].weight)
    assert st["init"]["path"] == str(hdr) and st["init"]["samples"] == 72
    h2 = export(cont / "last.pt", tmp_path / "w_cont")
    assert "started from train/ppo PPO, N=2" in h2 and "72 samples" in h2 and "of fitting" not in h2
    r = ppo(*common[:-1], str(tmp_path / "bad"), "--iters", "1", "--init", str(ROOT / "weights" / "encoder_n2.h"))
    assert r.returncode == 2 and "is not a policy header for N = 2" in r.stderr
    r = subprocess.run([sys.executable, "-m", "train.eval_policy", "--ckpt", str(hdr), "--lib", LIB, "--no-alip",
                        "--speed", "0.3", "--duration", "0.5", "--seed", "1"], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0 and "policy " in r.stdout, r.stderr


@needs_plain_libgait_so
def test_reward_weights(tmp_path):
    common = ["--latent", "2", "--envs", "2", "--steps", "12", "--max-steps", "10", "--minibatch", "8",
              "--epochs", "1", "--seed", "3", "--iters", "1"]
    logs = {}
    for name, w in (("paper", []), ("v_only", ["--reward-weights", "1", "0", "0"])):
        r = ppo(*common, "--out", str(tmp_path / name), *w)
        assert r.returncode == 0, r.stderr
        logs[name] = rows(tmp_path / name / "log.csv")[0]
    a, b = logs["paper"], logs["v_only"]
    # the same rollout (same seed, same first policy): only the reward's weighting differs
    assert a["ep_len"] == b["ep_len"] and a["r_v"] == b["r_v"] and a["r_L"] == b["r_L"]
    t = [float(a[k]) for k in ("r_v", "r_L", "r_a")]
    assert abs(float(a["step_reward"]) - (0.6 * t[0] + 0.3 * t[1] + 0.1 * t[2])) < 1e-3
    assert abs(float(b["step_reward"]) - t[0]) < 1e-3
    h = export(tmp_path / "v_only" / "last.pt", tmp_path / "w")
    assert "reward weights (velocity, angular momentum, action change) 1 0 0 from iteration 1" in h
    r = ppo(*common, "--out", str(tmp_path / "bad"), "--reward-weights", "0", "0", "0")
    assert r.returncode == 2 and "--reward-weights" in r.stderr


def imitate(*args):
    return subprocess.run([sys.executable, "-m", "train", "imitate", "--lib", LIB, *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=900)


def smoke_imitation(out, steps, rounds):
    """A tiny DAgger run (2 environments, 1 epoch, seed 1) into out; returns out."""
    r = imitate("--latent", "2", "--envs", "2", "--steps", str(steps), "--rounds", str(rounds), "--epochs", "1",
                "--seed", "1", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


@needs_plain_libgait_so
def test_imitation_then_ppo_from_it(tmp_path):
    im = smoke_imitation(tmp_path / "im", steps=30, rounds=1)
    log = rows(im / "log.csv")
    assert [int(x["round"]) for x in log] == [0, 1]
    assert int(log[1]["samples"]) + sum(int(x["dropped"]) for x in log) == 120
    assert float(log[0]["policy_frac"]) == 0 and float(log[1]["policy_frac"]) > 0  # round 1 mixes in the policy
    h = export(im / "model.pt", tmp_path / "w_im")
    assert "DAgger imitation of the ALIP planner" in h and not header_trained(h)  # 120 samples: a smoke run
    out = tmp_path / "ppo"
    r = ppo("--latent", "2", "--envs", "2", "--steps", "12", "--max-steps", "10", "--minibatch", "8",
            "--epochs", "3", "--seed", "3", "--out", str(out), "--iters", "2", "--init", str(im / "model.pt"),
            "--critic-warmup", "1", "--target-kl", "1e-9")
    assert r.returncode == 0, r.stderr
    log = rows(out / "log.csv")
    assert [int(x["critic_only"]) for x in log] == [1, 0]
    # policy epochs: none in the warm-up; after one, the KL exceeds a tiny --target-kl
    assert [int(x["epochs"]) for x in log] == [0, 1]
    import torch
    a = torch.load(im / "model.pt", weights_only=False)["state_dict"]
    b = torch.load(out / "state.pt", weights_only=False)
    # the imitation's input normalisation is kept; the critic-only iteration left the policy alone
    assert torch.equal(a["in_mean"], b["policy"]["in_mean"]) and torch.equal(a["in_std"], b["policy"]["in_std"])
    h = export(out / "last.pt", tmp_path / "w_ppo")
    assert "started from train/imitate.py" in h and "critic-only warm-up 1" in h
    r = ppo("--latent", "4", "--out", str(tmp_path / "bad"), "--iters", "1", "--init", str(im / "model.pt"))
    assert r.returncode == 2 and "not a policy checkpoint for N = 4" in r.stderr
    # eval_policy runs a comma list of seeds one after another, and refuses a malformed list
    ev = [sys.executable, "-m", "train.eval_policy", "--ckpt", str(im / "model.pt"), "--lib", LIB, "--no-alip",
          "--speed", "0.3", "--duration", "0.5"]
    r = subprocess.run(ev + ["--seed", "1,2"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert [ln.split("seed ")[-1] for ln in r.stdout.splitlines() if ln.startswith("eval:")] == ["1", "2"]
    assert sum(ln.startswith("policy ") for ln in r.stdout.splitlines()) == 2
    r = subprocess.run(ev + ["--seed", "1,x"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "comma list" in r.stderr
    # --train-dist: PPO's objective without exploration noise; the same seed scores the same
    td = ev[:7] + ["--train-dist", "8", "--seed", "5,5"]
    r = subprocess.run(td, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    scores = [ln for ln in r.stdout.splitlines() if ln.startswith("policy ")]
    assert len(scores) == 2 and scores[0] == scores[1] and "reward per step" in scores[0]
    # ALIP on the same seed beside it, and each planner's falls by the command in force at the end
    alip = [ln for ln in r.stdout.splitlines() if ln.startswith("ALIP ")]
    assert len(alip) == 2 and alip[0] == alip[1]
    assert sum("falls / ends by v_x^d" in ln for ln in r.stdout.splitlines()) == 4
    r = subprocess.run(ev + ["--alip-start", "10"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "options of --train-dist" in r.stderr
    r = subprocess.run(ev + ["--train-dist", "8"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "exclude each other" in r.stderr


@needs_plain_libgait_so
def test_imitation_with_pushes(tmp_path):
    import json
    import numpy as np
    smoke_imitation(tmp_path / "plain", steps=25, rounds=0)
    base = ["--latent", "2", "--envs", "2", "--steps", "25", "--rounds", "0", "--epochs", "1", "--seed", "1"]
    push = {"push_prob": 1, "push_force": [40, 60], "push_onset": [0, 0.05], "push_dur": [0.3, 0.4]}
    for name, rand in (("none", {**push, "push_prob": 0}), ("push", push)):
        r = imitate(*base, "--out", str(tmp_path / name), "--rand", json.dumps(rand))
        assert r.returncode == 0, r.stderr
    X = {k: np.load(tmp_path / k / "data.npz")["X"] for k in ("plain", "none", "push")}
    # no push drawn: the states of the plain run, bit for bit; pushed: other states
    assert np.array_equal(X["plain"], X["none"])
    assert X["push"].shape == X["plain"].shape and not np.array_equal(X["push"], X["plain"])
    h = export(tmp_path / "push" / "model.pt", tmp_path / "w_push")
    assert "per-episode randomisation" in h and "push_force" in h
    for bad, why in (('{"push_prob": 1, "ramp_samples": 100}', "full scale"), ('{"bogus": 1}', "unknown field"),
                     ("[1]", "not a JSON object")):
        r = imitate(*base, "--out", str(tmp_path / "bad"), "--rand", bad)
        assert r.returncode == 2 and why in r.stderr, r.stderr


@needs_plain_libgait_so
def test_imitation_command_change_probability(tmp_path):
    """--cmd-change-prob sets how often the rollouts' command is drawn again: never (0), the command of an
    episode's start holds; every step (1), it changes nearly every sample. The metadata records it."""
    import numpy as np
    base = ["--latent", "2", "--envs", "2", "--steps", "40", "--rounds", "0", "--epochs", "1", "--seed", "1"]
    vd = {}
    for p in ("0", "1"):
        r = imitate(*base, "--out", str(tmp_path / p), "--cmd-change-prob", p)
        assert r.returncode == 0, r.stderr
        X = np.load(tmp_path / p / "data.npz")["X"]
        assert len(X) == 80  # 40 steps x 2 environments, time-major, none dropped
        # v^d_x (column N + 2) of each environment's samples, and its change from one sample to the next
        vd[p] = [np.abs(np.diff(X[i::2, 4])) for i in (0, 1)]
    # (v^d is in the policy frame, which turns a little with the heading: 1e-4 m/s between samples)
    assert all(np.count_nonzero(d > 0.01) <= 1 for d in vd["0"]), vd["0"]  # at most a new episode
    assert all(np.count_nonzero(d > 0.01) > 20 for d in vd["1"]), vd["1"]
    assert "command redrawn with probability 1 per step" in export(tmp_path / "1" / "model.pt", tmp_path / "w")
    r = imitate(*base, "--out", str(tmp_path / "bad"), "--cmd-change-prob", "1.5")
    assert r.returncode == 2 and "--cmd-change-prob" in r.stderr
    r = imitate(*base, "--out", str(tmp_path / "bad"), "--cmd-hold-prob", "1.5")
    assert r.returncode == 2 and "--cmd-hold-prob" in r.stderr


@needs_plain_libgait_so
def test_imitation_expert_integral_options(tmp_path):
    """--expert-integral MAX and --expert-ff change the labeller (test_env checks how it walks): the
    landing labels change, the metadata says how, and the two exclude each other."""
    import numpy as np
    base = ["--latent", "2", "--envs", "2", "--steps", "30", "--rounds", "0", "--epochs", "1", "--seed", "1"]
    Y = {}
    for name, opt in (("plain", []), ("integral", ["--expert-integral", "0.4"]), ("ff", ["--expert-ff"])):
        r = imitate(*base, "--out", str(tmp_path / name), *opt)
        assert r.returncode == 0, r.stderr
        Y[name] = np.load(tmp_path / name / "data.npz")["Y"]
    assert not np.allclose(Y["plain"][:, 0], Y["integral"][:, 0]) and not np.allclose(Y["plain"][:, 0], Y["ff"][:, 0])
    assert "its own velocity integral to 0.4 m/s" in export(tmp_path / "integral" / "model.pt", tmp_path / "wi")
    assert "its integral correction by the command [" in export(tmp_path / "ff" / "model.pt", tmp_path / "wf")
    r = imitate(*base, "--out", str(tmp_path / "bad"), "--expert-ff", "--expert-integral", "0.4")
    assert r.returncode == 2 and "exclude each other" in r.stderr
    r = imitate(*base, "--out", str(tmp_path / "bad"), "--expert-integral", "-1")
    assert r.returncode == 2 and "--expert-integral" in r.stderr


@needs_plain_libgait_so
def test_refit_on_an_aggregate(tmp_path):
    im = smoke_imitation(tmp_path / "im", steps=20, rounds=0)
    import numpy as np
    import torch
    d = np.load(im / "data.npz")
    runs = []
    for k in (1, 2):
        o = tmp_path / f"refit{k}"
        r = imitate("--latent", "2", "--refit", str(im / "data.npz"), "--epochs", "2", "--z-noise", "1",
                    "--aprev-noise", "0.2", "--weight-decay", "0.1", "--seed", "5", "--out", str(o))
        assert r.returncode == 0, r.stderr
        runs.append(torch.load(o / "model.pt", weights_only=False))
    a, b = runs
    # normalised over the whole aggregate, and the same seed gives the same policy
    assert np.allclose(a["state_dict"]["in_mean"].numpy(), d["X"].mean(0), atol=1e-5)
    assert all(torch.equal(a["state_dict"][k], b["state_dict"][k]) for k in a["state_dict"])
    h = export(tmp_path / "refit1" / "model.pt", tmp_path / "w_refit")
    assert "fresh fit on a DAgger aggregate" in h and "z noise 1" in h and not header_trained(h)
    r = imitate("--latent", "4", "--refit", str(im / "data.npz"), "--out", str(tmp_path / "bad"))
    assert r.returncode == 2 and "not N + 8 = 12" in r.stderr


@needs_plain_libgait_so
def test_resume_without_state_is_refused(tmp_path):
    r = ppo("--out", str(tmp_path / "none"), "--resume", "--iters", "1")
    assert r.returncode == 2 and "not found" in r.stderr


def policy_trained():
    text = (ROOT / "weights" / "policy_n2.h").read_text()
    return re.search(r"GAIT_W_POLICY_N2_TRAINED (\d)", text).group(1) == "1"


@pytest.mark.skipif(not policy_trained(), reason="weights/policy_n2.h is untrained (seeded random): no "
                                                 "deployed policy to walk yet")
def test_deployed_policy_walks_10s_at_0p8():
    r = subprocess.run([GAITCTL, "sim", "--speed", "0.8", "--duration", "10"], capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "latent planner" in r.stdout and "result: walked 10.00 s" in r.stdout
    m = re.search(r"measured mean \(([-0-9.]+), ([-0-9.]+)\)", r.stdout)
    assert m and float(m.group(1)) > 0.4, r.stdout  # it walks forward, not in place


def test_run_log_appends_and_upgrades_an_older_log(tmp_path):
    sys.path.insert(0, str(ROOT))
    from train.runfiles import open_log
    p = tmp_path / "log.csv"
    f, w = open_log(p, ["iter", "ret"])
    w.writerow({"iter": 1, "ret": 5})
    f.close()
    f, w = open_log(p, ["iter", "ret", "len"])  # a newer version with one more column, resumed
    w.writerow({"iter": 2, "ret": 6, "len": 30})
    f.close()
    assert rows(p) == [{"iter": "1", "ret": "5", "len": ""}, {"iter": "2", "ret": "6", "len": "30"}]


@needs_plain_libgait_so
def test_init_of_another_latent_size_or_missing_is_refused(tmp_path):
    r = ppo("--latent", "2", "--out", str(tmp_path / "x"), "--iters", "1", "--init", str(tmp_path / "none.pt"))
    assert r.returncode == 2 and "none.pt not found" in r.stderr


def test_eval_policy_profile_file(tmp_path):
    import numpy as np
    from train import eval_policy as ep
    f = tmp_path / "p.txt"
    f.write_text("# t vx vy\n0 0 0\n2 1 0.2\n2 -0.5 0\n4 -0.5 0\n")
    prof = ep.Profile.from_file(f)
    assert np.allclose(prof.cmd_at(1.0), [0.5, 0.1])      # a ramp is linear
    assert np.allclose(prof.cmd_at(2.0), [-0.5, 0.0])     # two rows at one time: a step
    assert np.allclose(prof.cmd_at(9.0), [-0.5, 0.0])     # held after the last row
    assert prof.segments == [(0.0, 0.0), (2.0, -0.5)] and prof.t_end == 4.0
    (tmp_path / "bad.txt").write_text("0 0 0\n3 1 0\n2 0 0\n")
    with pytest.raises(ValueError, match="non-decreasing"):
        ep.load_profile(tmp_path / "bad.txt")


@needs_plain_libgait_so
def test_init_action(tmp_path):
    """--init-action: a run from scratch starts with that mean action whatever the input; refused with
    --init or outside the action scale."""
    out = tmp_path / "run"
    r = ppo("--latent", "2", "--envs", "2", "--steps", "12", "--max-steps", "10", "--minibatch", "8",
            "--epochs", "1", "--lr", "1e-12", "--seed", "3", "--out", str(out), "--iters", "1",
            "--init-action", "0.05", "0.135", "-0.1", "0")
    assert r.returncode == 0, r.stderr
    import torch
    from train import nets
    pol = nets.Policy(2)
    pol.load_state_dict(torch.load(out / "state.pt", weights_only=False)["policy"])
    s = pol.in_mean + pol.in_std * torch.randn(256, pol.in_mean.numel())
    with torch.no_grad():
        a = pol(s)
    assert torch.allclose(a.mean(0), torch.tensor([0.05, 0.135, -0.1, 0.0]), atol=0.01), a.mean(0)
    assert float(a.std(0).max()) < 0.02
    r = ppo("--latent", "2", "--out", str(tmp_path / "bad"), "--iters", "1", "--init-action", "0", "0.9", "0", "0")
    assert r.returncode == 2 and "--init-action must lie within" in r.stderr
    r = ppo("--latent", "2", "--out", str(tmp_path / "bad2"), "--iters", "1", "--init", str(out / "last.pt"),
            "--init-action", "0", "0.1", "0", "0")
    assert r.returncode == 2 and "not with --init" in r.stderr


def test_screen_pick_rule():
    from train.screen import pick
    nan = float("nan")

    def row(name, gw, gr, rms, rw):
        return {"name": name, "gate_walked": gw, "gate_runs": gr, "gate_rms": rms, "rank_walked": rw}
    fell = row("fell", 1, 2, nan, 0)
    assert pick([fell]) is None and pick([]) is None
    a, b, c = row("a", 3, 3, 0.30, 3), row("b", 3, 3, 0.20, 2), row("c", 3, 3, 0.25, 3)
    # a gate pass first, then the most rank seeds walked, then the lowest gate RMS
    assert pick([fell, a, b, c])["name"] == "c"
    assert pick([fell, b])["name"] == "b"


@needs_plain_libgait_so
def test_screen_runs_snapshots(tmp_path):
    """train.screen on the deployed header and a run folder's snapshots: a row each, the gate stops at
    the first fall, the pick follows the rule."""
    import numpy as np
    prof = tmp_path / "p.txt"
    prof.write_text("0 0.3 0\n2 0.3 0\n")
    run = tmp_path / "run"
    run.mkdir()
    import shutil
    shutil.copy(ROOT / "weights" / "policy_n2.h", tmp_path / "deployed.h")
    # a snapshot that cannot stand: the deployed network with its output bias pushed to the action bound
    import torch
    from train import nets
    from train.runfiles import load_policy
    pol, meta = load_policy(torch, tmp_path / "deployed.h", 2, "test")
    with torch.no_grad():
        nets.linears(pol.net)[-1].bias.fill_(8.0)
    nets.save_policy_checkpoint(run / "model_i10.pt", pol, dict(meta))
    (run / "model_i15.pt").write_bytes((run / "model_i10.pt").read_bytes())  # left out by --every 10
    # a snapshot of the turning layout, screened in an environment of its own layout: the deployed network
    # widened by a zero column computes what it does (to float32 rounding: 11 inputs sum in another order),
    # so it scores the same, to the rounding's growth over the closed-loop walk (about 1e-4 of the RMS)
    good, _ = load_policy(torch, tmp_path / "deployed.h", 2, "test")
    nets.save_policy_checkpoint(run / "model_i20.pt", nets.widen(good, "turn"), dict(meta))
    out = tmp_path / "s.csv"
    r = subprocess.run([sys.executable, "-m", "train.screen", str(run), str(tmp_path / "deployed.h"), "--every", "10",
                        "--profile", str(prof), "--gate-seeds", "1,2", "--rank-seeds", "", "--lib", LIB,
                        "--csv", str(out), "--plot", str(tmp_path / "s.png")], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rows = {Path(x["name"]).name: x for x in csv.DictReader(out.open())}
    assert set(rows) == {"model_i10.pt", "model_i20.pt", "deployed.h"}
    for k in ("gate_walked", "gate_runs"):
        assert rows["model_i20.pt"][k] == rows["deployed.h"][k], k
    assert float(rows["model_i20.pt"]["gate_rms"]) == pytest.approx(float(rows["deployed.h"]["gate_rms"]), rel=1e-3)
    assert rows["model_i10.pt"]["gate_runs"] == "1" and rows["model_i10.pt"]["gate_walked"] == "0"
    assert float(rows["model_i10.pt"]["gate_fall_s"]) < 2.0
    assert rows["deployed.h"]["gate_walked"] == "2" and rows["deployed.h"]["gate_runs"] == "2"
    # the gate RMS is the mean over the gate seeds of eval_policy's tracking RMS, run here on its own
    from train import env as genv
    from train import eval_policy as ep
    gp = ep.Profile.from_file(prof)
    env = genv.Env(latent=2, lib=LIB, cmd_change_prob=0.0, max_steps=100000)  # screen's environment
    act = ep.policy_actor(torch, load_policy(torch, tmp_path / "deployed.h", 2, "test")[0].eval())
    rms = []
    for s in (1, 2):
        t, fell, res = ep.run(env, act, s, gp)
        assert not fell
        rms.append(ep.score(res, gp)[0])
    env.close()
    assert float(rows["deployed.h"]["gate_rms"]) == pytest.approx(float(np.mean(rms)), rel=1e-9)
    assert 0 < float(rows["deployed.h"]["gate_rms"]) < 0.3  # walks: standing still would be 0.3 m/s off
    # the pick is the rule's (screen.pick) over the CSV's rows
    from train.screen import pick, read_rows
    best = pick(read_rows(out))["name"]
    assert best in (str(tmp_path / "deployed.h"), str(run / "model_i20.pt"))  # the two walk, equally well
    assert "pick: " + best in r.stdout and (tmp_path / "s.png").stat().st_size > 0
    # an earlier screen's CSV is read back, not screened: the same pick, a plot with a marked iteration
    r = subprocess.run([sys.executable, "-m", "train.screen", str(out), "--plot", str(tmp_path / "t.png"), "--mark", "10"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "3 snapshots; pick: " in r.stdout, r.stderr
    r = subprocess.run([sys.executable, "-m", "train.screen", str(tmp_path / "none")], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "not found" in r.stderr


@needs_plain_libgait_so
def test_action_scale(tmp_path):
    """--action-scale: the policy's bounds (and the environment's clip); a change on --init keeps the
    network and is recorded in the metadata; non-positive bounds are refused."""
    small = ["--latent", "2", "--envs", "2", "--steps", "12", "--max-steps", "10", "--minibatch", "8", "--epochs", "1",
             "--seed", "3", "--iters", "1"]
    import torch
    from train import nets
    a = tmp_path / "a"
    r = ppo(*small, "--out", str(a), "--action-scale", "0.8", "0.8", "0.25", "0.25", "--init-action", "0", "0.135", "0.2", "0")
    assert r.returncode == 0, r.stderr
    pol = nets.Policy(2)
    pol.load_state_dict(torch.load(a / "state.pt", weights_only=False)["policy"])
    assert torch.equal(pol.scale, torch.tensor([0.8, 0.8, 0.25, 0.25]))
    with torch.no_grad():
        u = pol(pol.in_mean.unsqueeze(0))[0]
    assert abs(float(u[2]) - 0.2) < 0.01    # --init-action is taken within the new bounds
    b = tmp_path / "b"
    r = ppo(*small, "--out", str(b), "--init", str(a / "last.pt"), "--action-scale", "0.8", "0.8", "0.5", "0.5")
    assert r.returncode == 0, r.stderr
    assert "action scale [0.8, 0.8, 0.25, 0.25] -> [0.8, 0.8, 0.5, 0.5] from iteration 1" in r.stdout
    st = torch.load(b / "state.pt", weights_only=False)
    assert st["scale_changes"] == [{"iter": 0, "from": [0.8, 0.8, 0.25, 0.25], "to": [0.8, 0.8, 0.5, 0.5]}]
    h = export(b / "last.pt", tmp_path / "w")
    assert "action scale [0.8, 0.8, 0.25, 0.25] -> [0.8, 0.8, 0.5, 0.5] from iteration 1" in h
    r = ppo(*small, "--out", str(tmp_path / "bad"), "--action-scale", "0.8", "0.8", "0", "0.5")
    assert r.returncode == 2 and "four positive bounds" in r.stderr


@needs_plain_libgait_so
def test_v_sigma(tmp_path):
    """--v-sigma: the velocity term's width reaches the environment (the logged velocity term is
    exp(-e^2 / S^2) of the logged error), a change on --resume is recorded in the state and the
    metadata, and a non-positive width is refused."""
    small = ["--latent", "2", "--envs", "2", "--steps", "12", "--max-steps", "10", "--minibatch", "8", "--epochs", "1",
             "--seed", "3"]
    import torch
    a = tmp_path / "a"
    r = ppo(*small, "--out", str(a), "--iters", "1", "--v-sigma", "0.5")
    assert r.returncode == 0, r.stderr
    st = torch.load(a / "state.pt", weights_only=False)
    assert st["v_sigmas"] == [{"iter": 0, "v_sigma": 0.5}]
    r = ppo(*small, "--out", str(a), "--iters", "2", "--resume", "--v-sigma", "0.25")
    assert r.returncode == 0, r.stderr
    assert "velocity reward width 0.5 -> 0.25 m/s from iteration 2" in r.stdout
    st = torch.load(a / "state.pt", weights_only=False)
    assert st["v_sigmas"] == [{"iter": 0, "v_sigma": 0.5}, {"iter": 1, "v_sigma": 0.25}]
    h = export(a / "last.pt", tmp_path / "w")
    assert "velocity reward width 0.5 m/s from iteration 1; velocity reward width 0.25 m/s from iteration 2" in h
    r = ppo(*small, "--out", str(a), "--iters", "3", "--resume")   # no flag: the run's last width is kept
    assert r.returncode == 0, r.stderr
    assert torch.load(a / "state.pt", weights_only=False)["v_sigmas"][-1] == {"iter": 1, "v_sigma": 0.25}
    r = ppo(*small, "--out", str(tmp_path / "bad"), "--iters", "1", "--v-sigma", "0")
    assert r.returncode == 2 and "--v-sigma must be positive" in r.stderr


@needs_plain_libgait_so
def test_cmd_curriculum(tmp_path):
    """--cmd-curriculum: the iteration's falls per step in each v_x^d bin update the bins' weights,
    which the next iteration draws with (the logged cmd_w, carried across --resume); floor 1 is the
    paper's uniform draw, and floors outside (0, 1] are refused."""
    small = ["--latent", "2", "--envs", "2", "--steps", "150", "--minibatch", "50", "--epochs", "1", "--seed", "3",
             "--iters", "1"]
    import numpy as np
    import torch
    a = tmp_path / "a"
    r = ppo(*small, "--out", str(a), "--cmd-curriculum", "0.5")
    assert r.returncode == 0, r.stderr
    assert "command curriculum, floor 0.5, from iteration 1" in r.stdout
    st = torch.load(a / "state.pt", weights_only=False)
    h = np.array(st["cmd_curriculum"]["hazard"])
    assert h.shape == (8,) and h.sum() > 0, h   # an untrained policy falls within 150 steps
    log = rows(a / "log.csv")
    assert log[0]["cmd_w"] == "/".join(["0.125"] * 8)   # nothing measured yet: uniform
    r = ppo(*small, "--out", str(a), "--resume")
    assert r.returncode == 0, r.stderr
    w = np.array([float(x) for x in rows(a / "log.csv")[1]["cmd_w"].split("/")])
    assert np.allclose(w, 0.5 / 8 + 0.5 * h / h.sum(), atol=6e-4) and abs(w.sum() - 1) < 4.1e-3  # 8 values to 3 places
    h2 = np.array(torch.load(a / "state.pt", weights_only=False)["cmd_curriculum"]["hazard"])
    assert not np.array_equal(h2, h)   # averaged with the second iteration's rates
    hd = export(a / "last.pt", tmp_path / "w")
    assert "command curriculum (v_x^d bins by fall rate, floor 0.5) from iteration 1" in hd
    r = ppo(*small, "--out", str(tmp_path / "bad"), "--cmd-curriculum", "0")
    assert r.returncode == 2 and "--cmd-curriculum takes a floor in (0, 1]" in r.stderr


@needs_plain_libgait_so
def test_resume_keeps_or_replaces_the_learning_rates(tmp_path):
    """A resumed run goes on with its own learning rates (they are in the optimisers' state) unless
    --lr / --critic-lr are given again, which then replace them."""
    small = ["--latent", "2", "--envs", "2", "--steps", "12", "--max-steps", "10", "--minibatch", "8", "--epochs", "1",
             "--seed", "3"]
    import torch

    def rates():
        st = torch.load(a / "state.pt", weights_only=False)
        return st["opt_pi"]["param_groups"][0]["lr"], st["opt_v"]["param_groups"][0]["lr"]

    a = tmp_path / "a"
    r = ppo(*small, "--out", str(a), "--iters", "1", "--lr", "2e-4")
    assert r.returncode == 0, r.stderr
    assert rates() == (2e-4, pytest.approx(6e-4))
    r = ppo(*small, "--out", str(a), "--iters", "1", "--resume")
    assert r.returncode == 0, r.stderr
    assert rates() == (2e-4, pytest.approx(6e-4)) and "learning rate" not in r.stdout
    r = ppo(*small, "--out", str(a), "--iters", "1", "--resume", "--lr", "5e-5", "--critic-lr", "1e-3")
    assert r.returncode == 0, r.stderr
    assert "policy learning rate 0.0002 -> 5e-05 from iteration 3" in r.stdout
    assert "critic learning rate 0.0006 -> 0.001 from iteration 3" in r.stdout
    assert rates() == (5e-5, 1e-3)


@needs_plain_libgait_so
def test_alip_start_and_privileged_critic(tmp_path):
    """--alip-start K reaches the environment and is kept on --resume; --priv-critic gives the value
    network the privileged state (its first layer is N + 8 + PRIV_DIM wide), a run without it gets a
    fresh one on --resume and keeps it from then on; both are in the metadata."""
    import torch
    from train import env as genv
    small = ["--latent", "2", "--envs", "2", "--steps", "12", "--max-steps", "10", "--minibatch", "8", "--epochs", "1",
             "--seed", "3"]
    a = tmp_path / "a"
    r = ppo(*small, "--out", str(a), "--iters", "1")
    assert r.returncode == 0, r.stderr
    st = torch.load(a / "state.pt", weights_only=False)
    assert not st["priv_critic"] and st["alip_starts"] == []
    assert st["critic"]["0.weight"].shape[1] == 10
    r = ppo(*small, "--out", str(a), "--iters", "1", "--resume", "--priv-critic", "--alip-start", "40")
    assert r.returncode == 0, r.stderr
    assert "a fresh privileged critic from iteration 2" in r.stdout
    assert "ALIP warm-up of episode starts 0 -> 40 planner steps from iteration 2" in r.stdout
    st = torch.load(a / "state.pt", weights_only=False)
    assert st["priv_critic"] and st["critic"]["0.weight"].shape[1] == 10 + genv.PRIV_DIM
    assert st["alip_starts"] == [{"iter": 1, "steps": 40}] and st["priv_norm"]["n"] > 0
    crit = {k: v.clone() for k, v in st["critic"].items()}
    r = ppo(*small, "--out", str(a), "--iters", "1", "--resume")  # no flags: both kept, the critic trained on
    assert r.returncode == 0, r.stderr
    st = torch.load(a / "state.pt", weights_only=False)
    assert st["priv_critic"] and st["alip_starts"][-1]["steps"] == 40
    assert st["critic"]["0.weight"].shape == crit["0.weight"].shape
    assert not torch.equal(st["critic"]["0.weight"], crit["0.weight"])
    h = export(a / "last.pt", tmp_path / "w")
    assert "episodes start after U{0..40} ALIP planner steps from iteration 2" in h
    assert "privileged critic (x, step phase, stance) from iteration 2" in h
    r = ppo(*small, "--out", str(tmp_path / "bad"), "--iters", "1", "--alip-start", "-1")
    assert r.returncode == 2 and "--alip-start takes K >= 0" in r.stderr
    # the environment's side: after a warm-up the first observation is in motion
    e = genv.Env(latent=2, init_alip_steps=100)
    ts = [e.reset(s, command=[1.0, 0.0])[1]["t"] for s in range(4)]
    assert sum(t > 0.5 for t in ts) >= 2, ts
    p = e.priv()
    assert p.shape == (genv.PRIV_DIM,) and abs(abs(p[-1]) - 1) < 1e-12 and 0 <= p[-2] <= 1


@needs_plain_libgait_so
def test_clamp_penalty(tmp_path):
    """--clamp-penalty W reaches the environment (the reward is W lower per moved landing target, the
    trajectory the same), is kept on --resume unless given, and is in the metadata."""
    import numpy as np
    import torch
    from train import env as genv
    e0, e1 = genv.Env(latent=2), genv.Env(latent=2, w_clamp=0.5)
    _, i0 = e0.reset(5, command=[0.3, 0.0])
    e1.reset(5, command=[0.3, 0.0])
    clamped, prev = 0, 0
    for k in range(30):
        a = i0["expert"].copy()
        if k % 10 in (4, 5, 6):
            a[1] = -0.05  # across the stance foot: the controller moves it
        o0, i0 = e0.step(a)
        o1, i1 = e1.step(a)
        assert np.array_equal(o0, o1)
        d = int(i0["target_clamps"]) - prev
        prev = int(i0["target_clamps"])
        if i0["done"]:
            break
        clamped += d > 0
        assert float(i0["reward"]) - float(i1["reward"]) == pytest.approx(0.5 * d, abs=1e-12)
    assert clamped >= 2
    small = ["--latent", "2", "--envs", "2", "--steps", "12", "--max-steps", "10", "--minibatch", "8", "--epochs", "1",
             "--seed", "3"]
    a = tmp_path / "a"
    r = ppo(*small, "--out", str(a), "--iters", "1")
    assert r.returncode == 0, r.stderr
    assert torch.load(a / "state.pt", weights_only=False)["w_clamps"] == []
    r = ppo(*small, "--out", str(a), "--iters", "1", "--resume", "--clamp-penalty", "0.2")
    assert r.returncode == 0, r.stderr
    assert "clamp penalty 0 -> 0.2 per moved landing target from iteration 2" in r.stdout
    r = ppo(*small, "--out", str(a), "--iters", "1", "--resume")
    assert r.returncode == 0, r.stderr
    assert "clamp penalty" not in r.stdout
    assert torch.load(a / "state.pt", weights_only=False)["w_clamps"] == [{"iter": 1, "w_clamp": 0.2}]
    assert "clamp penalty 0.2 per moved landing target from iteration 2" in export(a / "last.pt", tmp_path / "w")
    r = ppo(*small, "--out", str(tmp_path / "bad"), "--iters", "1", "--clamp-penalty", "-1")
    assert r.returncode == 2 and "--clamp-penalty takes W >= 0" in r.stderr


@needs_plain_libgait_so
def test_height_range(tmp_path):
    """--height-range LO HI reaches the environment (the base follows the drawn goals), is kept on
    --resume unless given, and is in the metadata; a bad range is refused."""
    import numpy as np
    import torch
    from train import env as genv
    e = genv.Env(latent=2, height_min=0.9, height_max=1.1, cmd_change_prob=0.05)
    _, info = e.reset(2, command=[0.3, 0.0])
    zs = []
    for _ in range(400):
        _, info = e.step(info["expert"])
        if info["done"]:
            break
        zs.append(float(info["base"][2]))
    assert not info["done"] and np.ptp(zs) > 0.05 and min(zs) > 0.87 and max(zs) < 1.13, (min(zs), max(zs))
    small = ["--latent", "2", "--envs", "2", "--steps", "12", "--max-steps", "10", "--minibatch", "8", "--epochs", "1",
             "--seed", "3"]
    a = tmp_path / "a"
    r = ppo(*small, "--out", str(a), "--iters", "1", "--height-range", "0.85", "1.1")
    assert r.returncode == 0, r.stderr
    r = ppo(*small, "--out", str(a), "--iters", "1", "--resume")
    assert r.returncode == 0, r.stderr
    assert torch.load(a / "state.pt", weights_only=False)["heights"] == [{"iter": 0, "range": [0.85, 1.1]}]
    assert "commanded base heights U[0.85, 1.1] m from iteration 1" in export(a / "last.pt", tmp_path / "w")
    for bad in (["0.4", "1.0"], ["1.0", "0.9"], ["0", "1.0"]):
        r = ppo(*small, "--out", str(tmp_path / "bad"), "--iters", "1", "--height-range", *bad)
        assert r.returncode == 2 and "--height-range takes" in r.stderr, bad


def test_policy_trained_at_1m_walks_the_height_profile(tmp_path):
    """The deployed weights/policy_n2.h was trained at the 1.0 m base height only (train/recipes/n2.toml:
    its dataset, its autoencoder and its imitation; no commanded heights), and gaitctl walks make evaluate's
    base-height profile with it (1.0 -> 0.85 -> 1.1 -> 1.0 m at 0.5 m/s) without a fall: the paper's
    out-of-distribution height claim."""
    cand = ROOT / "weights" / "policy_n2.h"
    text = cand.read_text()
    import hashlib
    recipe = (ROOT / "train" / "recipes" / "n2.toml").read_bytes()
    assert re.search(r'GAIT_W_POLICY_N2_RECIPE_SHA256 "([0-9a-f]{64})"', text).group(1) == hashlib.sha256(recipe).hexdigest()
    assert b"--height-range" not in recipe
    assert "height-range" not in re.search(r'#define GAIT_W_POLICY_N2_PRODUCER "(.*)"', text).group(1)
    assert "#define GAIT_W_POLICY_N2_CMD_HEIGHT_MIN 1.0\n" in text and "#define GAIT_W_POLICY_N2_CMD_HEIGHT_MAX 1.0\n" in text
    r = subprocess.run([GAITCTL, "sim", "--profile", str(ROOT / "docs" / "profiles" / "height.txt"),
                        "--seed", "0", "--log", str(tmp_path / "h.csv")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "result: walked 22.00 s" in r.stdout, r.stdout + r.stderr
    import numpy as np
    names = (tmp_path / "h.csv").read_text().splitlines()[0].split(",")
    a = np.loadtxt(tmp_path / "h.csv", delimiter=",", skiprows=1)
    t, z = a[:, names.index("t")], a[:, names.index("q_base_z")]
    assert abs(np.mean(z[(t > 7) & (t < 10)]) - 0.85) < 0.02 and abs(np.mean(z[(t > 14) & (t < 18)]) - 1.1) < 0.02


def test_gaitctl_with_policy(tmp_path):
    """scripts/gaitctl_with_policy.sh builds a gaitctl with a candidate policy header compiled in (here
    weights/scratch/policy_n2.h, with the encoder beside it that it was trained on) from the build under
    test (GAIT_BUILD, GAIT_MAKEVARS: the script reads them too), leaving that build and weights/ as they
    were; bad arguments are refused."""
    script = ROOT / "scripts" / "gaitctl_with_policy.sh"
    build = Path(os.environ.get("GAIT_BUILD", ROOT / "build"))
    assert (build / "libgait.a").exists(), f"{build} is not built (make)"
    before = (build / "gaitctl").stat().st_mtime, (ROOT / "weights" / "policy_n2.h").read_bytes()
    cand = ROOT / "weights" / "scratch" / "policy_n2.h"
    r = subprocess.run(["bash", str(script), "2", str(cand), str(tmp_path / "c")], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert os.access(tmp_path / "c" / "log_features", os.X_OK)  # what train.evaluate needs beside gaitctl
    sha = re.search(r'GAIT_W_POLICY_N2_SHA256 "([0-9a-f]{16})', cand.read_text()).group(1)
    info = subprocess.run([str(tmp_path / "c" / "gaitctl"), "info"], capture_output=True, text=True, timeout=60).stdout
    assert re.search(rf"policy_n2 .* sha256 {sha}", info), info
    deployed = re.search(r'GAIT_W_POLICY_N2_SHA256 "([0-9a-f]{16})', before[1].decode()).group(1)
    assert deployed != sha and deployed not in re.search(r"policy_n2 .*", info).group(0)
    # the encoder beside the candidate (the one it was trained on) comes with it, and the planner accepts the pair
    enc = re.search(r'GAIT_W_ENCODER_N2_SHA256 "([0-9a-f]{16})', (cand.parent / "encoder_n2.h").read_text()).group(1)
    assert re.search(rf"encoder_n2 .* sha256 {enc}", info), info
    r = subprocess.run([str(tmp_path / "c" / "gaitctl"), "sim", "--planner", "latent", "--duration", "0.5"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "walked 0.50 s" in r.stdout, r.stdout + r.stderr
    assert before == ((build / "gaitctl").stat().st_mtime, (ROOT / "weights" / "policy_n2.h").read_bytes())
    r = subprocess.run(["bash", str(script), "3", str(cand), str(tmp_path / "d")], capture_output=True, text=True)
    assert r.returncode == 2 and "N must be 2, 4 or 8" in r.stderr
    r = subprocess.run(["bash", str(script), "4", str(cand), str(tmp_path / "d")], capture_output=True, text=True)
    assert r.returncode == 2 and "not a policy_n4 header" in r.stderr
