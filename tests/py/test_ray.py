"""PPO's rollouts on Ray (train/ppo/ray_sampler.py) against the in-process sampler, on a local Ray instance
(2 CPUs, no dashboard) and the real C environments: the same seeds give the same batch, array for array,
with per-episode randomisation too (its draws and the learner's scale);
a two-iteration PPO run with 2 workers ends where the in-process run does; a worker whose build or
received weights differ from the learner's refuses. The sweeps on Ray tasks (train/sweep.py) against their
runs here: gaitctl logs, scripts/robustness.py --quick, `python -m train evaluate --quick --latent 2` (the
results file) and `python -m train.screen` of three snapshots (rows and pick); a bad --ray address is a
one-line refusal, and a sweep's or a screen's task on another build refuses."""
import argparse
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import needs_plain_libgait_so

ray = pytest.importorskip("ray")

ROOT = Path(__file__).resolve().parents[2]
GAITCTL = os.environ.get("GAITCTL", str(ROOT / "build" / "gaitctl"))
LIB = os.path.join(os.environ.get("GAIT_BUILD", os.path.dirname(os.path.abspath(GAITCTL))), "libgait_env.so")
# short episodes: each environment's next episode starts within the rollout (its seed by the batch's stride)
CFG = dict(max_steps=25, threads=1)
STD = [0.3, 0.3, 0.3, 0.3]

pytestmark = needs_plain_libgait_so


@pytest.fixture(scope="module")
def local_ray():
    kw = dict(num_cpus=2, include_dashboard=False, logging_level="WARNING",
              runtime_env={"env_vars": {"PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}})
    try:
        ray.init(**kw)
    except Exception as e:  # Ray gives its raylet 30 s to register: a second try on a loaded machine
        if "timed out during startup" not in str(e):
            raise
        ray.shutdown()
        ray.init(**kw)
    yield ray
    ray.shutdown()


def assert_same(a, b):
    assert set(a) == set(b)
    for k in a:
        if k == "draws":  # one dict per finished episode, in the episodes' order
            assert a[k] == b[k], k
        elif k == "episodes":
            assert set(a[k]) == set(b[k])
            for e in a[k]:
                assert a[k][e].dtype == b[k][e].dtype and np.array_equal(a[k][e], b[k][e]), f"episodes[{e}]"
        else:
            assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
            assert np.array_equal(a[k], b[k]), k


def test_ray_batch_equals_the_in_process_one(local_ray, request):
    from train import env as genv
    from train import nets
    from train.ppo.ray_sampler import RaySampler
    from train.ppo.sampler import Sampler, make_envs
    torch.manual_seed(0)
    pol = nets.Policy(2)
    n, T = 3, 40  # 2 + 1: slices of unequal sizes
    here = Sampler(make_envs(genv, n, 2, lib=LIB, **CFG), 2, priv=True)
    there = RaySampler("local", 2, n, 2, LIB, CFG, priv=True)
    request.addfinalizer(there.close)  # a failure here must not leave actors holding the CPUs
    assert [w["envs"] for w in there.workers] == [2, 1] and len({w["pid"] for w in there.workers}) == 2
    assert np.array_equal(here.reset(7), there.reset(7)) and np.array_equal(here.cur_priv, there.cur_priv)
    ends = 0
    for it in range(2):  # two rollouts, the second with other weights and command weights
        a = here.sample(pol.state_dict(), STD, T, 100 + it, [5, it], 10.0)
        b = there.sample(pol.state_dict(), STD, T, 100 + it, [5, it], 10.0)
        assert_same(a, b)
        ends += int(a["done"].sum())
        assert [s["worker"] for s in there.stats] == [0, 1] and all(s["sample_s"] > 0 for s in there.stats)
        with torch.no_grad():
            for q in pol.net.parameters():
                q.add_(0.1 * torch.randn_like(q))
        w = np.arange(1.0, 9.0)
        here.set_vx_weights(w)
        there.set_vx_weights(w)
    assert ends >= 2 * n  # every environment restarted within each rollout
    # another seed, another batch: the equality is not two constant arrays
    c = here.sample(pol.state_dict(), STD, T, 999, [6, 0], 10.0)
    assert not np.array_equal(c["obs"], a["obs"])
    there.close()
    here.close()


# pushes and a mass range, ramped in C over the whole batch's samples (until set_rand_scale stops the ramp)
RAND = dict(push_prob=0.7, push_force=[20, 60], push_dir=3.1, push_onset=[0.05, 0.3], push_dur=[0.05, 0.2],
            mass_scale=[0.85, 1.15], ramp_samples=200)


def test_ray_batch_with_randomisation_equals_the_in_process_one(local_ray, request):
    from train import env as genv
    from train import nets
    from train.ppo.ray_sampler import RaySampler
    from train.ppo.sampler import Sampler, make_envs
    torch.manual_seed(1)
    pol = nets.Policy(2)
    cfg = dict(CFG, rand=RAND)
    n, T = 3, 60  # every environment's second episode ends within the first rollout, started on the ramp
    here = Sampler(make_envs(genv, n, 2, lib=LIB, **cfg), 2)
    there = RaySampler("local", 2, n, 2, LIB, cfg)
    request.addfinalizer(there.close)
    rolls = []
    for it, scale in enumerate((None, 0.5)):  # the second rollout at the scale the learner sets
        if scale is not None:
            here.set_rand_scale(scale)
            there.set_rand_scale(scale)
        a = here.sample(pol.state_dict(), STD, T, 200 + it, [8, it], 10.0)
        b = there.sample(pol.state_dict(), STD, T, 200 + it, [8, it], 10.0)
        assert_same(a, b)
        assert len(a["draws"]) == len(a["episodes"]["ret"]) >= n
        rolls.append(a)
    ramp, fixed = rolls[0]["draws"], rolls[1]["draws"]
    # on the ramp: the reset's episodes at 0, later ones by the 3 environments' samples (a slice's own
    # count would give other scales)
    assert {d["scale"] for d in ramp if d["scale"] > 0} and all(d["scale"] < 1 for d in ramp)
    assert all(d["scale"] == 0.5 for d in fixed)
    masses = [d["world_mass_scale"] for d in fixed]
    assert len(set(masses)) == len(masses) and all(0.925 - 1e-9 <= m <= 1.075 + 1e-9 for m in masses)
    assert any(d["push"] and abs(d["push_force_x"]) + abs(d["push_force_y"]) > 0 for d in fixed)
    there.close()
    here.close()


def ppo_args(out, **kw):
    from train.ppo import add_args
    p = argparse.ArgumentParser()
    add_args(p)
    argv = ["--latent", "2", "--envs", "4", "--steps", "16", "--iters", "2", "--max-steps", "20", "--epochs", "2",
            "--minibatch", "32", "--std", "0.2", "--seed", "3", "--out", str(out), "--lib", LIB, "--quiet"]
    for k, v in kw.items():
        argv += [f"--{k.replace('_', '-')}", str(v)]
    return p.parse_args(argv)


def test_two_iterations_of_ppo_with_two_workers_end_where_the_in_process_run_does(local_ray, tmp_path):
    from train.ppo import main
    assert main(ppo_args(tmp_path / "here")) == 0
    assert main(ppo_args(tmp_path / "ray", ray="local", workers=2)) == 0
    a, b = (torch.load(tmp_path / d / "state.pt", weights_only=False) for d in ("here", "ray"))
    assert a["iter"] == b["iter"] == 2 and a["samples"] == b["samples"] == 2 * 4 * 16
    for k in ("policy", "critic"):
        for name in a[k]:
            assert torch.equal(a[k][name], b[k][name]), f"{k}.{name}"
    assert np.array_equal(a["norm"]["mean"], b["norm"]["mean"]) and np.array_equal(a["norm"]["m2"], b["norm"]["m2"])
    # the logs agree but for the timing columns; the Ray run logs each worker per iteration
    import csv
    timing = {"wall_s", "sps", "sample_s", "learn_s"}
    ra, rb = (list(csv.DictReader(open(tmp_path / d / "log.csv"))) for d in ("here", "ray"))
    assert [{k: v for k, v in r.items() if k not in timing} for r in ra] == \
           [{k: v for k, v in r.items() if k not in timing} for r in rb]
    w = list(csv.DictReader(open(tmp_path / "ray" / "workers.csv")))
    assert [(r["iter"], r["worker"], r["envs"]) for r in w] == [("1", "0", "2"), ("1", "1", "2"), ("2", "0", "2"),
                                                                ("2", "1", "2")]
    assert all(float(r["sps"]) > 0 and float(r["cpu_s"]) > 0 and float(r["overhead_s"]) >= 0 and
               float(r["queue_s"]) >= 0 for r in w)


def test_a_worker_refuses_another_build_and_other_weights(local_ray, tmp_path):
    from train import nets
    from train.ppo.ray_sampler import BuildMismatch, SamplerWorker, WeightsMismatch, build_hashes, weights_sha, \
        with_model
    learner = build_hashes(LIB, with_model(CFG)["model_path"])
    other = tmp_path / "build"
    other.mkdir()
    for f in ("libgait_env.so", "libgait_sim.so", "libgait.so"):
        shutil.copy(Path(LIB).parent / f, other / f)
    with open(other / "libgait.so", "ab") as f:
        f.write(b"\0")  # another build of the core library: still loads, another hash
    Actor = ray.remote(SamplerWorker)
    bad = Actor.remote(0, 0, 1, 1, 2, str(other / "libgait_env.so"), CFG, False, learner)
    with pytest.raises(BuildMismatch, match=r"ray worker 0 on .*/build/libgait\.so has sha256 [0-9a-f]{12}, the "
                                            r"learner's sha256 [0-9a-f]{12}: every node must run the learner's build"):
        ray.get(bad.hello.remote())
    part = tmp_path / "part"  # a node with the learner's libgait_env.so and libgait.so, no libgait_sim.so
    part.mkdir()
    for f in ("libgait_env.so", "libgait.so"):
        shutil.copy(Path(LIB).parent / f, part / f)
    gone = Actor.remote(0, 0, 1, 1, 2, str(part / "libgait_env.so"), CFG, False, learner)
    with pytest.raises(BuildMismatch, match=r"/part/libgait_sim\.so is missing, the learner's sha256 [0-9a-f]{12}"):
        ray.get(gone.hello.remote())
    good = Actor.remote(0, 0, 1, 1, 2, LIB, CFG, False, learner)
    assert ray.get(good.hello.remote())["envs"] == 1
    st = nets.Policy(2).state_dict()
    with pytest.raises(WeightsMismatch, match="the weights it received differ from the learner's"):
        ray.get(good.sample.remote(st, "0" * 64, 0.0, STD, 2, 1, [0, 0], 10.0))
    r = ray.get(good.sample.remote(st, weights_sha(st), 0.0, STD, 2, 1, [0, 0], 10.0))
    assert r["obs"].shape == (2, 1, 10)


def test_ray_options_need_ray_and_fit_the_workspaces(tmp_path, capsys):
    from train.ppo import main
    for extra, msg in (({"workers": 2}, "--workers, --worker-cpus and --ray-ship are for --ray"),
                       ({"envs": 0}, "--envs takes N >= 1"),
                       ({"envs": 3, "ray": "local", "workers": 4}, "--workers takes 1..--envs actors")):
        assert main(ppo_args(tmp_path / "o", **extra)) == 2
        err = capsys.readouterr().err
        assert msg in err and err.count("\n") == 1, err


def test_sweep_runs_the_same_here_and_as_ray_tasks(local_ray, tmp_path):
    from train import sweep
    jobs = [["--planner", "alip", "--speed", str(v), "--duration", "0.4", "--seed", str(s), "--push", "0.1,40,0,0.1"]
            for v, s in ((0.3, 1), (0.5, 2), (0.0, 3))]
    logs = {}
    for where in ("here", "ray"):
        sweep.connect(None if where == "here" else "local")
        procs = []
        for k, args in enumerate(jobs):
            log = tmp_path / where / f"run{k}.csv"
            log.parent.mkdir(exist_ok=True)
            of = open(tmp_path / where / f"run{k}.out", "w")
            procs.append((sweep.popen([GAITCTL, "sim", *args, "--log", log], stdout=of, outputs=[log]), of))
        for p, of in procs:
            assert p.wait() == 0
            of.close()
        logs[where] = [(tmp_path / where / f"run{k}.csv").read_bytes() for k in range(len(jobs))]
        assert all("result:" in (tmp_path / where / f"run{k}.out").read_text() for k in range(len(jobs)))
    sweep.connect(None)
    assert logs["here"] == logs["ray"] and len(set(logs["here"])) == 3 and all(logs["here"])


def test_robustness_sweep_on_ray_gives_the_local_results(local_ray, tmp_path):
    """scripts/robustness.py --ray: its runs as Ray tasks (on this test's instance) give the failure points,
    the points and the closed-loop row of the same sweep run here, and the same runs but for their wall times."""
    import json
    import subprocess
    import sys
    address = local_ray.get_runtime_context().gcs_address
    env = dict(os.environ, GAITCTL=os.path.abspath(GAITCTL))
    res, runs = {}, {}
    for where, extra in (("here", []), ("ray", ["--ray", address])):
        out = tmp_path / where
        r = subprocess.run([sys.executable, str(ROOT / "scripts" / "robustness.py"), "--quick", "--quiet", "--jobs", "2",
                            "--out", str(out)] + extra, capture_output=True, text=True, timeout=900, cwd=ROOT, env=env)
        assert r.returncode == 0, r.stdout + r.stderr
        res[where] = json.load(open(out / "robustness_results.json"))
        # every field of every run but its wall time
        runs[where] = sorted(json.dumps({k: v for k, v in json.loads(x).items() if k != "wall"}, sort_keys=True)
                             for x in (out / "robustness_runs.jsonl").read_text().splitlines())
    assert res["here"]["info"]["runs"] == res["ray"]["info"]["runs"] > 0 and res["ray"]["info"]["reused"] == 0
    for k in ("failure", "points", "closed"):
        assert res["ray"][k] == res["here"][k], k
    assert runs["ray"] == runs["here"]



def run_watching(cmd, log, watch=None, timeout=600):
    """cmd in the repository, its output to log: (returncode, output, the fewest CPUs the instance watch had
    free while it ran: below its CPUs when tasks ran there)."""
    env = dict(os.environ, GAITCTL=os.path.abspath(GAITCTL))
    low, t0 = float("inf"), time.monotonic()
    with open(log, "w") as f:
        p = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=f, stderr=subprocess.STDOUT)
        while p.poll() is None:
            if time.monotonic() - t0 > timeout:
                p.kill()
                p.wait()
                raise AssertionError(f"{cmd[:4]} ran past {timeout} s: " + open(log).read()[-2000:])
            if watch is not None:
                low = min(low, watch.available_resources().get("CPU", 0.0))
            time.sleep(0.1)
    return p.returncode, open(log).read(), low


# eval_results.json's fields of wall time and load: the only ones a run on Ray may change
EVAL_TIMING = [("info", "wall_s"), ("info", "load_start"), ("info", "load_end"), ("info", "machine", "loadavg")]
EVAL_RUN_TIMING = ("wall", "rtf")  # each tracking run's wall time and real-time factor


def without_timing(R):
    R = json.loads(json.dumps(R))
    for path in EVAL_TIMING:
        d = R
        for k in path[:-1]:
            d = d[k]
        assert path[-1] in d, path  # the names are the results file's
        del d[path[-1]]
    for c, row in R["tracking"].items():
        for k in EVAL_RUN_TIMING:
            assert k in row, (c, k)
            del row[k]
    return R


def numbers(o):
    if isinstance(o, dict):
        return [x for v in o.values() for x in numbers(v)]
    if isinstance(o, list):
        return [x for v in o for x in numbers(v)]
    return [o] if isinstance(o, float) and np.isfinite(o) else []


def test_evaluate_on_ray_gives_the_local_results_file(local_ray, tmp_path):
    """evaluate --quick --latent 2 (ALIP, N = 2 with and without the speed trim and the two compiled N = 2 variants,
    57 runs) here and with --ray on this test's instance, into the same --out: eval_results.json alike but for the
    fields of wall time and load, named above."""
    address = local_ray.get_runtime_context().gcs_address
    out = tmp_path / "docs"
    cmd = [sys.executable, "-m", "train", "evaluate", "--quick", "--latent", "2", "--quiet", "--seed", "3",
           "--gaitctl", os.path.abspath(GAITCTL), "--out", str(out)]
    res, low = {}, {}
    for where, extra in (("here", []), ("ray", ["--ray", address])):
        rc, text, low[where] = run_watching(cmd + extra, tmp_path / f"{where}.log", local_ray)
        assert rc == 0, text[-3000:]
        res[where] = json.loads((out / "eval_results.json").read_text())
    assert low["here"] == 2 and low["ray"] < 2  # the runs were the instance's tasks only with --ray
    a, b = without_timing(res["here"]), without_timing(res["ray"])
    assert a["info"]["runs"] == 57 and "--ray" not in b["info"]["command"]
    assert len(numbers(a)) > 150 and 0 < a["tracking"]["ALIP"]["rms"] < 1 and len(a["push"]["latent N=2"]) == 3
    for k in sorted(set(a) | set(b)):
        assert a.get(k) == b.get(k), k
    assert a == b


def test_screen_on_ray_picks_the_local_screen_pick(local_ray, tmp_path):
    """train.screen of three snapshots (the deployed and the scratch N = 2 headers, an untrained checkpoint)
    on a 5 s gate profile, seeds 3,4, rank seed 0: here (one environment for all, in turn) and with --ray (a
    task and an environment per snapshot), the same rows, bit for bit, and the same pick."""
    from train import nets
    torch.manual_seed(0)
    nets.save_policy_checkpoint(tmp_path / "untrained.pt", nets.Policy(2), {})
    prof = tmp_path / "gate.txt"
    prof.write_text("# time_s vx_mps vy_mps\n0 0 0\n1 0.5 0\n3 0.5 0\n3 1.0 0\n5 1.0 0\n")
    snaps = ["weights/policy_n2.h", "weights/scratch/policy_n2.h", str(tmp_path / "untrained.pt")]
    address = local_ray.get_runtime_context().gcs_address
    rows, pick, low = {}, {}, {}
    for where, extra in (("here", []), ("ray", ["--ray", address])):
        csv = tmp_path / f"{where}.csv"
        rc, text, low[where] = run_watching([sys.executable, "-m", "train.screen", *snaps, "--profile", str(prof),
                                             "--gate-seeds", "3,4", "--rank-seeds", "0", "--lib", LIB,
                                             "--csv", str(csv)] + extra, tmp_path / f"{where}.log", local_ray)
        assert rc == 0, text[-3000:]
        rows[where] = csv.read_text()
        pick[where] = [l for l in text.splitlines() if "; pick: " in l]
    assert low["here"] == 2 and low["ray"] < 2
    assert rows["ray"] == rows["here"] and pick["ray"] == pick["here"] and len(pick["here"]) == 1
    import csv as csvmod
    r = list(csvmod.DictReader(open(tmp_path / "here.csv")))
    assert [x["name"] for x in r] == snaps
    walked = [x for x in r if x["gate_walked"] == "2"]
    assert len(walked) == 2 and all(0 < float(x["gate_rms"]) < 1 and x["rank_runs"] == "1" for x in walked)
    assert walked[0]["gate_rms"] != walked[1]["gate_rms"]  # the rank is by real, differing scores
    assert r[2]["gate_walked"] == "0" and float(r[2]["gate_fall_s"]) > 0
    best = min(walked, key=lambda x: (-int(x["rank_walked"]), float(x["gate_rms"])))
    assert f"pick: {best['name']} (gate RMS {float(best['gate_rms']):.3f}" in pick["here"][0]


def test_evaluate_and_screen_say_what_ray_does_and_refuse_a_bad_address(tmp_path):
    with socket.socket() as s:  # a port of this machine that nothing listens on while s holds it
        s.bind(("127.0.0.1", 0))
        bad = f"127.0.0.1:{s.getsockname()[1]}"
        for cmd in ([sys.executable, "-m", "train", "evaluate", "--quick", "--out", str(tmp_path / "o")],
                    [sys.executable, "-m", "train.screen", "weights/policy_n2.h", "--lib", LIB]):
            h = subprocess.run(cmd[:4 if "evaluate" in cmd else 3] + ["--help"], cwd=ROOT, capture_output=True,
                               text=True, timeout=120)
            assert h.returncode == 0 and "--ray ADDRESS" in h.stdout and "Ray tasks" in " ".join(h.stdout.split())
            t0 = time.monotonic()
            r = subprocess.run(cmd + ["--ray", bad], cwd=ROOT, capture_output=True, text=True, timeout=120,
                               env=dict(os.environ, GAITCTL=os.path.abspath(GAITCTL)))
            err = r.stderr.strip()
            assert r.returncode == 2 and err.count("\n") == 0 and f"--ray {bad}: nothing accepts connections" in err, \
                r.stderr
            assert time.monotonic() - t0 < 60 and not (tmp_path / "o" / "eval_results.json").exists()


def test_a_sweep_task_and_a_screen_task_refuse_another_build(tmp_path):
    """The task functions themselves, as a node runs them, told the caller's hashes differ from the node's."""
    from train import screen, sweep
    exe = os.path.relpath(os.path.abspath(GAITCTL), ROOT)
    rc, out, files, refusal = sweep._run([exe, "--help"], [], [], "0" * 64)
    assert rc is None and files == [] and re.fullmatch(
        r"on \S+: \S+/gaitctl has sha256 [0-9a-f]{12}, the caller's sha256 0{12}: every node must run the "
        r"caller's build \(docs/TRAINING.md, On a cluster\)", refusal), refusal
    rc, out, files, refusal = sweep._run([exe, "--help"], [], [("%s/in.txt" % tmp_path, b"x")],
                                         sweep._sha(os.path.abspath(GAITCTL)))
    assert rc == 0 and refusal is None and b"sim" in out and (tmp_path / "in.txt").read_bytes() == b"x"
    want = dict(screen.expected_build(LIB), **{"libgait.so": "1" * 64})
    row, refusal, error = screen.ray_task("weights/policy_n2.h", b"", 2, LIB, want, None, [3], None, [])
    assert row is None and error is None and "/libgait.so has sha256" in refusal and "caller's sha256 111111111111" \
        in refusal
