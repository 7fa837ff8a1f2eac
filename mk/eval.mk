# The paper's experiments: `make evaluate` runs train/evaluate.py -- tracking, actions, base height,
# pushes, latent PCA -- and writes docs/RESULTS.md and docs/eval_*.png, two simulations at a time.
# Not part of `make check` (its --quick mode is: tests/py/test_evaluate.py).
#   make evaluate [EVAL_ARGS="--seed 1"]
#   make evaluate EVAL_ARGS="--ray HEAD:6379 --jobs 16"   the runs as Ray tasks (docs/TRAINING.md, On a cluster)
EVAL_ARGS ?=
.PHONY: evaluate
evaluate: all
	GAITCTL=$(abspath $(GAITCTL)) $(PY) -m train evaluate --gaitctl $(abspath $(GAITCTL)) --out docs $(EVAL_ARGS)
