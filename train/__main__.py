"""python -m train COMMAND ...  (python -m train --help lists them)

Each command lives in its own module with add_args(parser) and main(args) -> exit status.
"""
import argparse
import importlib
import os
import sys

# numpy's OpenBLAS threads spin while the environment's C threads work: on 2 cores that costs ~3 %
# of the environment's CPU (perf), and nothing here needs a threaded BLAS. Set before numpy loads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

COMMANDS = {
    "export": ("train.export", "torch checkpoints -> weight headers in weights/"),
    "collect": ("train.collect", "run the ALIP controller over the data grid -> dataset"),
    "ae": ("train.ae", "train the autoencoder on the dataset"),
    "imitate": ("train.imitate", "DAgger imitation of the ALIP planner: a warm start for ppo --init"),
    "ppo": ("train.ppo", "train the latent-state gait policy with PPO"),
    "bench": ("train.bench", "torch eager baselines for gaitctl bench"),
    "evaluate": ("train.evaluate", "the paper's experiments: figures and docs/RESULTS.md"),
}


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m train", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    mods = {}
    for name, (modname, helptext) in COMMANDS.items():
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as e:
            if e.name != modname:
                raise
            continue  # not written yet: the command is not offered
        mods[name] = mod
        mod.add_args(sub.add_parser(name, help=helptext, description=helptext))
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    return mods[args.command].main(args) or 0


if __name__ == "__main__":
    sys.exit(main())
