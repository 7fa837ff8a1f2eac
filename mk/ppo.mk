# The latent-state gait policy (issue 7): training environment (libgait/src/env.c), PPO (train/ppo.py),
# the latent planner in gaitctl sim, and the environment throughput benchmark.
#   make bench-env        environment planner steps per second, 1 and 2 threads (median, p99 over repeats)
#   make ppo-train N=2    PPO in the background: train/runs/ppo_nN/ (git-ignored), log.csv, state.pt
#   make ppo-export N=2   train/runs/ppo_nN/model.pt -> weights/policy_nN.h (python -m train export)
# The training run uses a private copy of libgait.so (a rebuild while it runs must not swap it).
N ?= 2
PPO_FLAGS ?= --envs 2 --steps 1024 --seed 1 --bc-steps 3000
BENCH_ENV_FLAGS ?= --steps 100 --repeats 5

# gaitctl sim walks on the latent planner (gait_tick implements GAIT_PLANNER_LATENT)
$(BUILD)/obj/cli/cmd_sim.o: CFLAGS += -DSIM_LATENT_READY=1

.PHONY: bench-env ppo-train ppo-export
BENCH_TARGETS += bench-env
bench-env: $(LIBSO)
	GAIT_BUILD=$(abspath $(BUILD)) $(PY) -m train.bench_env $(BENCH_ENV_FLAGS)

ppo-train: $(LIBSO)
	@mkdir -p train/runs/ppo_n$(N)
	cp $(LIBSO) train/runs/ppo_n$(N)/libgait.so
	nohup $(PY) -m train ppo --latent $(N) --lib train/runs/ppo_n$(N)/libgait.so $(PPO_FLAGS) \
	  $(if $(wildcard train/runs/ppo_n$(N)/state.pt),--resume) > train/runs/ppo_n$(N)/train.out 2>&1 &
	@echo "ppo-train: N=$(N) in the background; progress: tail -f train/runs/ppo_n$(N)/train.out"

ppo-export:
	$(PY) -m train export train/runs/ppo_n$(N)/model.pt
