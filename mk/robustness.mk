# Robustness: `make robustness` runs scripts/robustness.py -- ALIP and the latent policies against each
# perturbation and terrain of the simulated world, and on the closed-loop plant -- and writes
# docs/ROBUSTNESS.md, docs/robustness_*.png, docs/robustness_results.json (the summary) and
# docs/robustness_runs.jsonl (one line per run), two simulations at a time. Stopped, it resumes from the runs file.
# Not part of `make check` (its --quick mode is: tests/py/test_sim_world.py).
#   make robustness [ROBUSTNESS_ARGS="--jobs 1" | ROBUSTNESS_ARGS=--fresh]
ROBUSTNESS_ARGS ?=
.PHONY: robustness
robustness: all
	GAITCTL=$(abspath $(GAITCTL)) $(PY) scripts/robustness.py --gaitctl $(abspath $(GAITCTL)) --out docs $(ROBUSTNESS_ARGS)
