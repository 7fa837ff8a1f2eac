"""train/gym.py: GaitEnv passes gymnasium's env checker and keeps falls (terminated) apart from the step
limit (truncated); GaitVecEnv is the C batch with same-step autoreset."""
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from conftest import needs_plain_libgait_so

gymnasium = pytest.importorskip("gymnasium")

ROOT = Path(__file__).resolve().parents[2]
GAITCTL = os.environ.get("GAITCTL", str(ROOT / "build" / "gaitctl"))
LIB = os.path.join(os.environ.get("GAIT_BUILD", os.path.dirname(os.path.abspath(GAITCTL))), "libgait_env.so")
pytestmark = needs_plain_libgait_so


def test_env_checker():
    from gymnasium.utils.env_checker import check_env
    from train.gym import GaitEnv
    env = GaitEnv(latent=2, lib=LIB, max_steps=30)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    # the only complaints: the observation (latent z, velocities, actions) has no finite bounds
    other = [str(x.message) for x in w if "infinity" not in str(x.message)]
    assert other == [], other
    assert env.action_space.shape == (4,) and np.allclose(env.action_space.high, [0.8, 0.8, 0.5, 0.5])
    env.close()


def test_truncation_and_termination_are_apart():
    from train.gym import GaitEnv
    env = GaitEnv(latent=2, lib=LIB, max_steps=25)
    # ALIP's own actions walk: the episode reaches max_steps, truncated, not terminated
    obs, info = env.reset(seed=4, options={"command": (0.3, 0.0)})
    assert obs.shape == (10,) and env.observation_space.contains(obs)
    for k in range(25):
        obs, r, term, trunc, info = env.step(info["expert"])
        assert isinstance(r, float) and r > 0
        if term or trunc:
            break
    assert (k, term, trunc) == (24, False, True) and info["steps"] == 25
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(4))
    # every action at its upper bound: a fall, terminated, not truncated, long before the limit
    env2 = GaitEnv(latent=2, lib=LIB, max_steps=600)
    env2.reset(seed=4, options={"command": (0.3, 0.0)})
    for k in range(600):
        _, r, term, trunc, info = env2.step(env2.action_space.high)
        if term or trunc:
            break
    assert term and not trunc and k < 100 and info["fell"] == 1
    # the same seed, the same episode
    a, _ = env.reset(seed=9)
    b, _ = env.reset(seed=9)
    assert np.array_equal(a, b)
    env.close()
    env2.close()


def test_vector_env_is_the_c_batch_with_same_step_autoreset():
    from gymnasium.vector import AutoresetMode
    from train import env as genv
    from train.gym import GaitVecEnv
    v = GaitVecEnv(3, latent=2, lib=LIB, max_steps=6)
    assert v.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert v.observation_space.shape == (3, 10) and v.action_space.shape == (3, 4)
    obs, _ = v.reset(seed=5)
    # the raw batch from the seed GaitVecEnv drew: the same observations, rewards and final states
    rng, _ = gymnasium.utils.seeding.np_random(5)
    raw = genv.Envs(n=3, latent=2, lib=LIB, max_steps=6)
    robs = raw.reset(int(rng.integers(2 ** 63 - 1)))
    assert np.array_equal(obs, robs)
    acts = np.random.default_rng(0).uniform(-0.1, 0.1, size=(8, 3, 4)) + np.array([0, 0.135, 0, 0])
    seen_final = 0
    for t in range(8):
        obs, rew, term, trunc, infos = v.step(acts[t])
        robs, rrew, rdone, rfin, rinfo = raw.step(acts[t])
        assert np.array_equal(obs, robs) and np.array_equal(rew, rrew)
        assert np.array_equal(term | trunc, rdone) and not (term & trunc).any()
        assert np.array_equal(term, rdone & (rinfo["fell"] != 0))
        if rdone.any():
            assert np.array_equal(infos["_final_obs"], rdone)
            for i in np.nonzero(rdone)[0]:
                assert np.array_equal(infos["final_obs"][i], rfin[i])
                seen_final += 1
        else:
            assert "final_obs" not in infos
    assert seen_final >= 3  # max_steps 6 within 8 steps: every environment ended once
    raw.close()
    v.close()


def test_randomised_env_passes_the_checker_and_draws_per_episode():
    """The per-episode randomisation (config rand) through GaitEnv: still a valid gymnasium.Env, each reset
    a new world (its draw readable from the wrapped environment)."""
    from gymnasium.utils.env_checker import check_env
    from train.gym import GaitEnv
    rand = dict(push_prob=1, push_force=[-100, 60], push_onset=[0.1, 0.3], push_dur=[0.1, 0.5],
                mass_scale=[0.8, 1.2], delay_ticks=[0, 3], slope_pitch=0.05)
    env = GaitEnv(latent=2, lib=LIB, max_steps=30, rand=rand)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    assert [str(x.message) for x in w if "infinity" not in str(x.message)] == []
    masses = set()
    for seed in range(4):
        env.reset(seed=seed)
        d = env._env.drawn()
        assert 0.8 <= d["world_mass_scale"] <= 1.2 and abs(d["world_slope_pitch"]) <= 0.05
        masses.add(float(d["world_mass_scale"]))
    assert len(masses) == 4
    env.close()
