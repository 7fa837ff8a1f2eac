# The latent-state gait policy: training environment (libgait/env/env.c), DAgger imitation
# of ALIP (train/imitate.py, a warm start), PPO (train/ppo.py), the latent planner in gaitctl sim, and
# the environment throughput benchmark.
#   make bench-env          environment planner steps per second (median, p99 over repeats): 1 environment
#                           on 1 thread, 2, 4 and 8 on one thread per CPU, ALIP's actions driving; then 1
#                           and 8 under PPO's exploration noise, what training costs
#   make bench-env-instr    instructions per controller tick, by part (callgrind: independent of the
#                           machine's load and speed; needs valgrind)
#   make imitate-train N=2  DAgger imitation in the background: train/runs/imitate_nN/ (git-ignored)
#   make imitate-refit N=2 SEED=2   a fresh fit on that aggregate (the deployed policy's last step):
#                           train/runs/refit_nN_sSEED/model.pt; validate seeds, then make weights POLICY_N2=...
#   make ppo-train N=2 SEED=2   PPO fine-tune in the background from PPO_INIT (default: that refit; refused
#                           when it is missing) with --seed SEED: train/runs/ppo_nN/ (git-ignored), log.csv,
#                           tb/, state.pt, model_iK.pt snapshots to validate; resumes a run in progress
#   make ppo-export N=2     train/runs/ppo_nN/model.pt -> weights/policy_nN.h (python -m train export)
#   make policy N=2 SEED=0  the policy from nothing by its recipe train/recipes/nN.toml (train/recipe.py:
#                           dataset, autoencoder, imitation, PPO (n4, n8), the pick, the headers into weights/), in
#                           train/runs/recipe_nN_sSEED/; a rerun resumes where it stopped
#   make policy N=2 RECIPE=train/recipes/n2_scratch.toml RECIPE_OUT=train/runs/scratch_n2_s0   PPO from scratch,
#                           the paper's method (about 10 h on 2 cores)
#   make policy N=2 RECIPE=train/recipes/n2_turn.toml RECIPE_OUT=train/runs/recipe_n2_turn_s0   a fine-tune of
#                           weights/policy_n2.h into the turning layout: weights/policy_n2_turn.h, which is not
#                           in the registry until libgait/src/weights.c lists it (docs/TRAINING.md; about 26 min)
#   make policy N=2 RECIPE=train/recipes/n2_turn_mirror.toml RECIPE_OUT=train/runs/recipe_n2_turn_mirror_s0   the
#                           turning variant: a fine-tune of policy_n2's weights into the turn_mirror layout,
#                           weights/policy_n2_turn_mirror.h (compiled in; about 17 min)
#   make policy N=2 RECIPE=train/recipes/n2_mirror.toml RECIPE_OUT=train/runs/recipe_n2_mirror_s0 \
#                           RECIPE_FLAGS="--weights-out DIR"   the reconstruction-only N = 2 pipeline in the mirror
#                           input layout from the imitation on: DIR/policy_n2_mirror.h (not deployed:
#                           docs/TRAINING.md; about 20 min)
#   make policy N=2 RECIPE=train/recipes/n2_denoise.toml RECIPE_OUT=train/runs/recipe_n2_denoise_s0 \
#                           RECIPE_FLAGS="--weights-out DIR"   n2.toml on a denoising autoencoder: DIR/encoder_n2.h,
#                           decoder_n2.h, policy_n2.h (not deployed: docs/TRAINING.md; about 15 min)
# Training runs use a private copy of the training libraries (a rebuild while they run must not swap
# them): $(TRAIN_SOS), whose libgait_env.so finds the other two beside itself.
N ?= 2
IMITATE_FLAGS ?= --envs 4 --steps 1500 --rounds 10 --beta 0.75 --aprev-noise 0.2 --z-noise 1 --seed 0
REFIT_FLAGS ?= --epochs 30 --aprev-noise 0.2 --z-noise 1 --weight-decay 0.1
SEED ?= 0
# the fine-tune (docs/TRAINING.md): 8192-sample iterations, the policy's epochs stopped at a KL of
# 0.0045 to the rollout policy, a critic with its own learning rate warmed up for 4 iterations first
PPO_FLAGS ?= --envs 4 --steps 2048 --lr 3e-5 --critic-lr 1e-3 --epochs 8 --minibatch 1024 --target-kl 0.003 \
  --std 0.02 0.02 0.01 0.01 --critic-warmup 4 --snapshot-every 5
PPO_INIT ?= train/runs/refit_n$(N)_s$(SEED)/model.pt
BENCH_ENV_FLAGS ?= --steps 400 --repeats 5
# the from-scratch runs' --std (docs/TRAINING.md): the QP takes about twice the iterations of ALIP's
BENCH_ENV_NOISE ?= 0.1 0.1 0.05 0.05

RECIPE ?= train/recipes/n$(N).toml
RECIPE_OUT ?= train/runs/recipe_n$(N)_s$(SEED)
RECIPE_FLAGS ?=

.PHONY: bench-env bench-env-instr imitate-train imitate-refit ppo-train ppo-export policy
BENCH_TARGETS += bench-env
bench-env: $(ENVSO)
	GAIT_BUILD=$(abspath $(BUILD)) $(PY) -m train.bench_env $(BENCH_ENV_FLAGS)
	GAIT_BUILD=$(abspath $(BUILD)) $(PY) -m train.bench_env $(BENCH_ENV_FLAGS) --configs 1:1 8 --noise $(BENCH_ENV_NOISE)

bench-env-instr: $(ENVSO)
	bash scripts/callgrind_env.sh $(BUILD)

imitate-train: $(TRAIN_SOS)
	@mkdir -p train/runs/imitate_n$(N)
	cp $(TRAIN_SOS) train/runs/imitate_n$(N)/
	OPENBLAS_NUM_THREADS=1 nohup $(PY) -m train imitate --latent $(N) --lib train/runs/imitate_n$(N)/libgait_env.so \
	  $(IMITATE_FLAGS) > train/runs/imitate_n$(N)/train.out 2>&1 &
	@echo "imitate-train: N=$(N) in the background; progress: tail -f train/runs/imitate_n$(N)/train.out"

imitate-refit:
	OPENBLAS_NUM_THREADS=1 $(PY) -m train imitate --latent $(N) --refit train/runs/imitate_n$(N)/data.npz \
	  $(REFIT_FLAGS) --seed $(SEED) --out train/runs/refit_n$(N)_s$(SEED)

# PPO_FLAGS are a fine-tune's: without a run to resume, PPO_INIT must exist (a policy from nothing is make policy)
ppo-train: $(TRAIN_SOS)
	@if [ ! -f train/runs/ppo_n$(N)/state.pt ] && [ ! -f "$(PPO_INIT)" ]; then \
	  echo "ppo-train: PPO_INIT=$(PPO_INIT) not found: run make imitate-refit N=$(N) SEED=$(SEED) first (or give PPO_INIT); a policy from nothing is make policy N=$(N)" >&2; exit 2; fi
	@mkdir -p train/runs/ppo_n$(N)
	cp $(TRAIN_SOS) train/runs/ppo_n$(N)/
	OPENBLAS_NUM_THREADS=1 nohup $(PY) -m train ppo --latent $(N) --lib train/runs/ppo_n$(N)/libgait_env.so $(PPO_FLAGS) \
	  --seed $(SEED) $(if $(wildcard train/runs/ppo_n$(N)/state.pt),--resume,--init $(PPO_INIT)) \
	  > train/runs/ppo_n$(N)/train.out 2>&1 &
	@echo "ppo-train: N=$(N) in the background; progress: tail -f train/runs/ppo_n$(N)/train.out"

ppo-export:
	@test -f train/runs/ppo_n$(N)/model.pt || { echo "ppo-export: train/runs/ppo_n$(N)/model.pt not found" >&2; exit 2; }
	$(PY) -m train export train/runs/ppo_n$(N)/model.pt

# the recipe from nothing; it links a private libgait.so (with the run's encoder) from $(BUILD)'s objects, and collects with gaitctl
policy: $(TRAIN_SOS) $(BUILD)/gaitctl $(BUILD)/log_features
	@test -f $(RECIPE) || { echo "policy: $(RECIPE) not found (N must be 2, 4 or 8)" >&2; exit 2; }
	GAIT_BUILD=$(abspath $(BUILD)) OPENBLAS_NUM_THREADS=1 $(PY) -m train.recipe $(RECIPE) --seed $(SEED) \
	  --out $(RECIPE_OUT) --build $(abspath $(BUILD)) $(RECIPE_FLAGS)
