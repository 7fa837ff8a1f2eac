"""What the environment's per-episode randomisation (config rand) costs: the CPU time of a reset, and the
batch's steps per CPU second, default against the randomised configurations (ALIP's actions, one thread;
CPU time, so the figures hold on a loaded machine). docs/TRAINING.md quotes its output.

    python -m train.bench_rand [--lib build/libgait_env.so]
"""
import argparse
import time

import numpy as np

from train import env as genv

FLAT = dict(push_prob=1, push_force=[-100, 60], push_onset=[1, 6], push_dur=[0.1, 1.5], mass_scale=[0.85, 1.15],
            com_rand=[0, 0.02], friction=[0.6, 1.4], delay_ticks=[0, 3], enc_noise=[0, 0.002], gyro_bias=0.01)
SLOPE = dict(FLAT, slope_pitch=0.05, slope_roll=0.03)
ROUGH = dict(SLOPE, rough_amplitude=[0, 0.02])
CONFIGS = {"default": ({}, {}), "pushes, masses, friction, delay, sensors": (FLAT, {}),
           "the same + slopes": (SLOPE, {}),
           "the same + rough ground, 10 m / 0.02 m (1001^2)": (ROUGH, {}),
           "the same + rough ground, 20 m / 0.05 m (801^2)": (ROUGH, dict(ground_extent=20, ground_cell=0.05))}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--lib", default=None, help="libgait_env.so (default $GAIT_BUILD/ or build/)")
    p.add_argument("--steps", type=int, default=200, help="batch steps per configuration (200)")
    a = p.parse_args(argv)
    for name, (rand, world) in CONFIGS.items():
        e = genv.Env(latent=2, lib=a.lib, rand=rand, world=world)
        e.reset(100)
        ts = []
        for s in range(12):
            t0 = time.process_time()
            e.reset(s, [0.5, 0])
            ts.append(time.process_time() - t0)
        e.close()
        v = genv.Envs(n=4, latent=2, lib=a.lib, rand=rand, world=world, threads=1, max_steps=100)
        v.reset(0)
        t0, resets = time.process_time(), 0
        for _ in range(a.steps):
            resets += int(v.step(v.expert)[2].sum())
        sps = 4 * a.steps / (time.process_time() - t0)
        v.close()
        print(f"{name:50s} reset {1e3 * np.median(ts):6.1f} ms   {sps:6.1f} steps/s "
              f"(4 envs, 100-step episodes, {resets} resets)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
