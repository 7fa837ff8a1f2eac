# PPO's rollouts on Ray (train/ppo/ray_sampler.py; docs/TRAINING.md, "On a cluster").
#   make bench-ray    samples/s of the in-process sampler against Ray with 1 and 2 workers on a local
#                     instance (the same batches; the overhead ratio), each worker's own throughput and
#                     overhead, and the learner's time per update of a recipe's 8192 samples
BENCH_RAY_FLAGS ?= --envs 2 --threads 2 --steps 64 --repeats 5 --workers 1 2

.PHONY: bench-ray
BENCH_TARGETS += bench-ray
bench-ray: $(ENVSO)
	GAIT_BUILD=$(abspath $(BUILD)) $(PY) -m train.ppo.bench_ray $(BENCH_RAY_FLAGS)
