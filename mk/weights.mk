# Network weights: `make weights` regenerates every header in weights/ (and weights/vectors/, the
# C test's reference outputs) from the training outputs. Retrain, then run it: that is the one step.
#   make weights                               checkpoints found in train/runs/ (ae_nN/model.pt, ppo_nN/model.pt)
#   make weights AE_N2=path.pt POLICY_N4=p.pt  given checkpoints win over train/runs/
# A network with no checkpoint is exported from a seeded random initialisation marked untrained,
# except that a header already marked trained is kept (checkpoints are not committed).
# `make bench` runs bench-mlp: libgait's encoder + policy latency beside torch eager (one thread).
WEIGHTS_RUNS ?= train/runs
WEIGHTS_ARGS = $(foreach n,2 4 8,$(if $(AE_N$(n)),--ae $(n)=$(AE_N$(n))) $(if $(POLICY_N$(n)),--policy $(n)=$(POLICY_N$(n))))

weights:
	$(PY) -m train export --all --runs $(WEIGHTS_RUNS) $(WEIGHTS_ARGS)

.PHONY: bench-mlp
bench-mlp: $(BUILD)/gaitctl
	$(BUILD)/gaitctl bench mlp --python $(PY)
BENCH_TARGETS += bench-mlp
