"""The Python binding of libgait's training environment (train/env.py): shapes, same seed -> same
trajectory through the batch API, and the reward recomputed from what the step reports."""
import os

import numpy as np
import pytest

from conftest import needs_plain_libgait_so
from train import env as genv
from train.env import INFO_FIELDS, Env, Envs

pytestmark = needs_plain_libgait_so

GAITCTL = os.environ.get("GAITCTL", "build/gaitctl")
LIB = os.path.join(os.environ.get("GAIT_BUILD", os.path.dirname(os.path.abspath(GAITCTL))), "libgait_env.so")


# Runs in a fresh process with the environments of both runs alive at once: each then has a QP
# workspace nobody used before. (A workspace keeps OSQP's adapted rho across gait_reset and across
# controllers, so a reused one need not repeat a fresh one's trajectory bit for bit.)
SCRIPT = r"""
import sys, numpy as np
from train.env import Envs
def rollout(envs, seed, steps=25):
    obs, rews, bases = [envs.reset(seed)], [], []
    for k in range(steps):
        a = envs.expert + 0.02 * np.sin(np.arange(8).reshape(2, 4) + k)
        o, r, d, fin, info = envs.step(a)
        obs.append(o); rews.append(r); bases.append(info["base"])
    return np.array(obs), np.array(rews), np.array(bases)
lib = sys.argv[1]
A, B, C = (Envs(n=2, latent=2, lib=lib, cmd_change_prob=0.1) for _ in range(3))
o1, r1, b1 = rollout(A, 5); o2, r2, b2 = rollout(B, 5); o3, r3, b3 = rollout(C, 6)
np.savez(sys.argv[2], o1=o1, o2=o2, o3=o3, r1=r1, r2=r2, b1=b1, b2=b2, b3=b3)
"""


def test_same_seed_same_trajectory_batch(tmp_path):
    import subprocess
    import sys
    out = tmp_path / "t.npz"
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    r = subprocess.run([sys.executable, "-c", SCRIPT, LIB, str(out)], cwd=root, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    t = np.load(out)
    assert t["o1"].shape == (26, 2, 10)
    assert np.array_equal(t["o1"], t["o2"]) and np.array_equal(t["r1"], t["r2"]) and np.array_equal(t["b1"], t["b2"])
    # the two environments of a batch start from different seeds: different states
    assert not np.array_equal(t["b1"][:, 0], t["b1"][:, 1])
    assert not np.array_equal(t["b1"], t["b3"])  # another seed


def test_reward_is_the_papers_formula():
    env = Env(latent=2, lib=LIB)
    obs, info = env.reset(3, command=[0.5, 0.1])
    assert obs.shape == (10,)
    assert np.allclose(obs[4:6], [0.5, 0.1], atol=0.05)  # v^d (heading frame, yaw ~ 0)
    assert np.all(obs[6:] == 0)                            # a_{-1} = 0
    assert info["ticks"] == 0 and info["qp_iters"] == 0
    a_prev = np.zeros(4)
    for k in range(15):
        a = info["expert"].copy()
        obs, info = env.step(a)
        assert not info["done"]
        ev = np.sum((info["vbar"] - info["cmd"]) ** 2)
        eL = np.sum(info["L_com"] ** 2)
        ea = np.sum((a - a_prev) ** 2)
        assert info["r_v"] == pytest.approx(np.exp(-ev), rel=1e-12)
        assert info["r_L"] == pytest.approx(np.exp(-eL), rel=1e-12)
        assert info["r_a"] == pytest.approx(np.exp(-ea), rel=1e-12)
        assert info["reward"] == pytest.approx(0.6 * np.exp(-ev) + 0.3 * np.exp(-eL) + 0.1 * np.exp(-ea), rel=1e-12)
        assert np.allclose(obs[6:], a)                     # the observation carries a_k as a_prev
        a_prev = a
    assert info["steps"] == 15
    # 20 controller ticks per 50 Hz step, each with one QP of at least 2 iterations (residuals are
    # checked every 2nd) and at most max_iter (200)
    assert info["ticks"] == 15 * 20
    assert 2 * info["ticks"] <= info["qp_iters"] <= 200 * info["ticks"]
    env.close()
    # v_sigma narrows the velocity term, the same walk otherwise
    env = Env(latent=2, lib=LIB, v_sigma=0.25)
    obs, info = env.reset(3, command=[0.5, 0.1])
    for k in range(5):
        obs, info = env.step(info["expert"].copy())
        ev = np.sum((info["vbar"] - info["cmd"]) ** 2)
        assert ev > 1e-4 and info["r_v"] == pytest.approx(np.exp(-ev / 0.0625), rel=1e-12)
    env.close()


def test_actions_are_clipped_and_fall_ends_the_episode():
    env = Env(latent=2, lib=LIB)
    obs, info = env.reset(4, command=[0.0, 0.0])
    # a swing foot thrown far forward every step: clipped to the bound, and the robot falls
    for k in range(400):
        obs, info = env.step([5.0, 0.0, -5.0, 0.0])
        assert np.allclose(obs[6:], [0.8, 0.0, -0.5, 0.0])
        if info["done"]:
            break
    assert info["done"] and info["fell"] and info["reward"] == 0
    with pytest.raises(RuntimeError):
        env.step([0, 0, 0, 0])  # no episode after the end: GAIT_E_STATE
    env.close()


def test_info_dict_reads_each_struct_field():
    """Envs.step's infos come through one structured numpy view of the C array: each field must equal
    what ctypes reads from each struct, with the same dtype (integers as int64)."""
    envs = Envs(n=3, latent=2, lib=LIB)
    try:
        envs.reset(2)
        for _ in range(3):
            _, _, _, _, info = envs.step(envs.expert)
        assert set(info) == set(INFO_FIELDS)
        for f in INFO_FIELDS:
            want = np.array([np.array(getattr(s, f)) for s in envs._info])
            assert info[f].dtype == want.dtype and info[f].shape == want.shape, f
            assert np.array_equal(info[f], want), f
        assert np.all(info["steps"] == 3) and np.any(info["reward"] != 0)
    finally:
        envs.close()


def test_bench_env_counts_qp_iterations_and_noise_costs_more(capsys):
    """make bench-env's QP iteration count per tick: under PPO's exploration noise the swing-foot
    target jumps every planner step, and the QP needs more iterations than under ALIP's actions
    (deterministic: the environments and the noise are seeded)."""
    import re
    from train import bench_env
    per_tick = []
    for extra in ([], ["--noise", "0.1", "0.1", "0.05", "0.05"]):
        assert bench_env.main(["--steps", "60", "--repeats", "1", "--configs", "1:1", "--lib", LIB, *extra]) == 0
        out = capsys.readouterr().out
        m = re.search(r"([\d.]+) QP iterations per tick", out)
        assert m, out
        per_tick.append(float(m.group(1)))
    assert 2 <= per_tick[0] < 20, per_tick
    assert per_tick[1] > 1.3 * per_tick[0], per_tick
    with pytest.raises(SystemExit):
        bench_env.main(["--noise", "0.1", "0.1"])


def test_world_and_plant_fields_reach_the_plant():
    """EnvConfig's world and plant_path mirror gait_env_config: a field set from Python is the one the C
    side range-checks and uses."""
    w_bad = config_world(delay_ticks=-1)
    with pytest.raises(RuntimeError, match="delay_ticks"):
        Envs(n=1, latent=2, lib=LIB, world=w_bad)
    w_ok = config_world(seed=4, slope_pitch=0.02, enc_noise=0.001)
    a, b = (Envs(n=1, latent=2, lib=LIB, world=w_ok, plant_path="models/digit.xml") for _ in range(2))
    oa, ob = a.reset(seed=1), b.reset(seed=1)
    assert np.array_equal(oa, ob)
    assert a.cfg.world.slope_pitch == 0.02 and a.cfg.plant_path == b"models/digit.xml"


def config_world(**kw):
    """gait_world_default with the given fields, through the library's own default."""
    from train.env import config
    w = config(LIB).world
    for k, v in kw.items():
        setattr(w, k, v)
    return w


# The default configuration's rollouts recorded before the per-episode randomisation existed: with no
# randomisation configured the environment still gives them bit for bit (sha256 of the arrays). Fresh
# process, fresh QP workspaces, as above. The observations' z (their first N = 2 columns) is left out: it is
# the compiled encoder's, which retraining changes, while ALIP's actions drive the robot without it.
RECORDED = r"""
import hashlib, sys, numpy as np
from train.env import Env, Envs
lib = sys.argv[1]
def digest(*arrs):
    h = hashlib.sha256()
    for a in arrs:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()
e = Env(latent=2, lib=lib, cmd_change_prob=0.2)
obs, info = e.reset(7, [0.4, 0.0])
O, R, B = [obs], [], []
for k in range(40):
    obs, info = e.step(info["expert"] + 0.01 * np.sin(1.7 * k + np.arange(4)))
    O.append(obs); R.append(float(info["reward"])); B.append(np.array(info["base"]))
print(digest(np.array(O)[..., 2:], np.array(R), np.array(B)))
v = Envs(n=2, latent=2, lib=lib, max_steps=15, threads=1)
obs = v.reset(3)
O, F, R, D = [obs], [], [], []
for k in range(40):
    obs, rew, done, fin, info = v.step(v.expert + 0.01 * np.sin(1.7 * k + np.arange(4)))
    O.append(obs); F.append(fin); R.append(rew); D.append(done)
print(digest(np.array(O)[..., 2:], np.array(F)[..., 2:], np.array(R), np.array(D, dtype=np.int8)))
"""
RECORDED_SHA = ["75b7a73b2dccf1e07484f54aa66d968f117fe43a8782136ac2d88132fbfbcf26",   # Env, seed 7
                "2ab24d706ea5275c988670491934998750bf34420cc52b381c60c6b2fa742e76"]   # Envs, seed 3, resets


def test_default_config_repeats_the_recorded_trajectories():
    import subprocess
    import sys
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    r = subprocess.run([sys.executable, "-c", RECORDED, LIB], cwd=root, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == RECORDED_SHA


RAND = dict(push_prob=1, push_force=[-100, 60], push_dir=0.3, push_onset=[0.2, 0.5], push_dur=[0.1, 1.5],
            mass_scale=[0.8, 1.2], friction=[0.6, 1.4], delay_ticks=[0, 3], gyro_bias=0.02, slope_pitch=0.05)


def test_rand_fields_and_draws():
    """config's rand dict: shorthands, refusals, and what the batch drew (the episodes in progress, and the
    finished ones' beside them) within the ranges; the scale set from Python reaches the draws."""
    from train.env import EnvConfig, rand_dict, randomised, set_rand
    c = set_rand(EnvConfig(), {"push_dir": 0.3, "rough_amplitude": 0.02, "push_prob": 0.5})
    assert (c.rand.push_dir.lo, c.rand.push_dir.hi) == (-0.3, 0.3)
    assert (c.rand.rough_amplitude.lo, c.rand.rough_amplitude.hi) == (0, 0.02)
    assert rand_dict(c)["push_dir"] == [-0.3, 0.3] and randomised(c)
    assert not randomised(EnvConfig())
    with pytest.raises(ValueError, match="unknown field"):
        set_rand(EnvConfig(), {"push_force_max": 60})
    with pytest.raises(RuntimeError, match="mass_scale"):
        Envs(n=1, latent=2, lib=LIB, rand={"mass_scale": [0.1, 1]})
    envs = Envs(n=2, latent=2, lib=LIB, rand=RAND, max_steps=8, threads=1)
    try:
        envs.reset(5)
        cur, fin = envs.drawn()
        assert np.all(cur["scale"] == 1) and np.all(cur["push"] == 1)
        f = np.hypot(*cur["push_force"].T)
        assert np.all(f <= 100 + 1e-9) and np.all((0.2 <= cur["push_onset"]) & (cur["push_onset"] <= 0.5))
        assert np.all((0.8 <= cur["world_mass_scale"]) & (cur["world_mass_scale"] <= 1.2))
        assert np.all((0 <= cur["world_delay_ticks"]) & (cur["world_delay_ticks"] <= 3))
        assert np.all(np.abs(cur["world_gyro_bias"]) <= 0.02) and cur["world_gyro_bias"].shape == (2, 3)
        assert cur["world_mass_scale"][0] != cur["world_mass_scale"][1]  # each environment its own draw
        first = {k: v.copy() for k, v in cur.items()}
        envs.set_rand_scale(0)
        with pytest.raises(ValueError):
            envs.set_rand_scale(1.5)
        for k in range(8):
            _, _, done, _, _ = envs.step(envs.expert)
        assert done.all()
        cur, fin = envs.drawn()
        assert np.array_equal(fin["world_mass_scale"], first["world_mass_scale"])  # the finished episodes'
        assert np.all(cur["scale"] == 0) and np.all(cur["world_mass_scale"] == 1)   # the new ones: nominal
        assert np.all(cur["push_force"] == 0) and np.all(cur["world_delay_ticks"] == 0)
    finally:
        envs.close()


def test_sampler_records_each_finished_episodes_draws():
    pytest.importorskip("torch")
    from train import nets
    from train.ppo.sampler import Sampler
    envs = Envs(n=2, latent=2, lib=LIB, rand=RAND, max_steps=6, threads=1)
    try:
        s = Sampler(envs, 2)
        roll = s.sample(nets.Policy(2).state_dict(), [0.05] * 4, 13, reset_seed=1, seed=[0, 0], obs_clip=10)
        assert len(roll["draws"]) == len(roll["episodes"]["ret"]) == 4
        d = roll["draws"][0]
        assert {"scale", "push_force_x", "push_force_y", "world_mass_scale", "world_gyro_bias_z"} <= set(d)
        assert all(0.8 <= r["world_mass_scale"] <= 1.2 for r in roll["draws"])
    finally:
        envs.close()


def test_parse_rand_the_one_reader_of_rand_json():
    """train/env.py parse_rand reads ppo's and imitate's --rand and ae's --landing-rand: (rand, world), with
    rand checked field by field, and a one-line reason for what it refuses."""
    rand, world = genv.parse_rand('{"push_prob": 0.5, "push_force": [-100, 60], "world": {"ground_extent": 20}}')
    assert rand == {"push_prob": 0.5, "push_force": [-100, 60]} and world == {"ground_extent": 20}
    assert genv.parse_rand("{}") == ({}, {})
    for bad, why in (("[1]", "not a JSON object"), ("{", "not JSON"), ('{"bogus": 1}', "unknown field"),
                     ('{"push_force": "a"}', "push_force.*number or"), ('{"push_force": [1, 2, 3]}', "number or"), ('{"world": 3}', '"world"')):
        with pytest.raises(ValueError, match=why):
            genv.parse_rand(bad)


def hold_with_alip_landing(v=1.0, steps=500, **cfg):
    """ALIP's landing points executed with zero velocity offsets (as imitate --offsets zero does),
    ramped to a v m/s hold in an Env of config cfg: the mean v_x over the last 3 s."""
    env = Env(latent=2, lib=LIB, cmd_change_prob=0.0, max_steps=steps + 10, **cfg)
    obs, info = env.reset(0, command=[0.0, 0.0])
    vx = []
    for k in range(steps):
        env.set_command([np.sign(v) * min(abs(v), 0.007 * k), 0.0])
        a = info["expert"].copy()
        a[2:] = 0.0
        obs, info = env.step(a)
        assert not info["done"], f"fell at step {k} of a {v} m/s hold"
        if k >= steps - 150:
            vx.append(float(info["vbar"][0]))
    env.close()
    return float(np.mean(vx))


def test_expert_integral_keeps_alips_velocity_correction():
    # ALIP's integral correction lives in its velocity offsets; an imitation that executes zero
    # offsets resets it every step, and the labeller then walks short of the command
    assert 1.0 - hold_with_alip_landing(expert_integral=0) > 0.06
    assert abs(hold_with_alip_landing(expert_integral=0.4) - 1.0) < 0.03
    with pytest.raises(RuntimeError, match="bad environment configuration"):
        Env(latent=2, lib=LIB, expert_integral=-1)


def test_expert_ff_is_the_tables_correction_at_the_command():
    # the labeller's integral state is the table at the command, linear between the knots (17 over
    # vx_min..vx_max = -0.75..1.4), whatever offsets were executed before
    table = [0.02 * k - 0.1 for k in range(genv.FF_KNOTS)]
    env = Env(latent=2, lib=LIB, cmd_change_prob=0.0, expert_vx_ff=table)
    knots = np.linspace(-0.75, 1.4, genv.FF_KNOTS)
    obs, info = env.reset(1, command=[0.0, 0.0])
    for k, (v, a_off) in enumerate([(0.3, 0.2), (0.3, -0.3), (-0.6, 0.0), (1.4, 0.1), (-2.0, 0.0)]):
        env.set_command([v, 0.0])
        obs, info = env.step([0.0, 0.25 if info["stance"] == 1 else -0.25, a_off, 0.0])
        vx = np.clip(v, -0.75, 1.4)  # held past the ends
        # the command in the heading frame: the base's yaw is a few mrad here
        assert info["expert"][2] == pytest.approx(np.interp(vx, knots, table), abs=2e-3), (k, v)
    env.close()
    with pytest.raises(RuntimeError, match="bad environment configuration"):
        Env(latent=2, lib=LIB, expert_vx_ff=table, expert_integral=0.4)  # one or the other
    with pytest.raises(ValueError, match="17 values"):
        Env(latent=2, lib=LIB, expert_vx_ff=table[:9])


def test_expert_ff_measured_table_walks_the_command():
    # expert_ff measures where ALIP's own integral settles; the labeller with that table walks a held
    # command as ALIP with its integral does, and past the fastest knot it reached no faster
    from train.imitate import expert_ff
    knots_ff, vals, walked, vbar = expert_ff(LIB)
    knots = np.linspace(-0.75, 1.4, genv.FF_KNOTS)
    assert np.allclose(knots_ff, knots)
    assert walked[(knots > -0.7) & (knots < 1.0)].all()
    assert np.abs(vbar - knots)[walked].max() < 0.03
    for v in (-0.5, 0.7, 1.0):
        assert abs(hold_with_alip_landing(v, expert_vx_ff=list(vals)) - v) < 0.03, v


def test_cmd_hold_prob_keeps_an_episodes_command():
    # with a command redrawn at every step, an episode drawn to hold keeps its first one; the draw is
    # per episode, so about that share of the episodes hold
    def changes(hold, seed):
        env = Env(latent=2, lib=LIB, cmd_change_prob=1.0, cmd_hold_prob=hold)
        obs, info = env.reset(seed)
        cmds = []
        for k in range(20):
            obs, info = env.step(info["expert"])
            cmds.append(np.array(info["cmd"]))
        env.close()
        return int((np.abs(np.diff(cmds, axis=0)).max(1) > 1e-9).sum())
    assert all(changes(1.0, s) == 0 for s in range(3))
    assert all(changes(0.0, s) > 10 for s in range(3))
    held = [changes(0.5, s) == 0 for s in range(40)]
    assert 8 <= sum(held) <= 32
    with pytest.raises(RuntimeError, match="bad environment configuration"):
        Env(latent=2, lib=LIB, cmd_hold_prob=1.5)
