# Locomotion dataset and autoencoder latent space (train/collect.py, train/ae.py, train/latent_report.py).
#   make ae-data     python -m train collect: the ALIP grid -> $(AE_DATA) (refuses to overwrite; delete it first)
#   make ae-train    python -m train ae --latent N for N in $(AE_LATENTS) (400 epochs each, CPU; each N with its
#                    recipe's options: AE_TRAIN_FLAGS_N)
#   make ae-report   docs/AUTOENCODER.md and docs/ae_*.png from the dataset and checkpoints
#   make ae-all      all three, then `make weights` exports the headers
# The dataset and checkpoints live in train/runs/ (git-ignored); figures and docs are committed.
AE_DATA ?= train/runs/dataset.npz
AE_LATENTS ?= 2 4 8
AE_SEED ?= 0
AE_COLLECT_FLAGS ?=
AE_TRAIN_FLAGS ?=
# each N's options beyond those: the `ae` stage of its recipe (train/recipes/nN.toml), so that the encoders
# made here are the deployed ones (N = 2 with its landing head, whose ALIP walks load $(ENVSO))
AE_TRAIN_FLAGS_2 ?= --batch 512 --landing-steps 8000 --landing-weight 10 --lib $(abspath $(ENVSO))
AE_MODELS := $(AE_LATENTS:%=train/runs/ae_n%/model.pt)

.PHONY: ae-data ae-train ae-report ae-all
ae-data: $(AE_DATA)
$(AE_DATA): | $(BUILD)/gaitctl $(BUILD)/log_features
	$(PY) -m train collect --gaitctl $(GAITCTL) --out $@ --seed $(AE_SEED) $(AE_COLLECT_FLAGS)

ae-train: $(AE_MODELS)
train/runs/ae_n%/model.pt: $(AE_DATA) train/ae.py $(wildcard train/nets.py) | $(ENVSO)
	$(PY) -m train ae --latent $* --data $(AE_DATA) --seed $(AE_SEED) --force $(AE_TRAIN_FLAGS) $(AE_TRAIN_FLAGS_$*)

ae-report: $(AE_MODELS)
	$(PY) -m train.latent_report --data $(AE_DATA) --latent $(shell echo $(AE_LATENTS) | tr ' ' ,) \
	  --extra train/ae_report_notes.md

ae-all: ae-report
	@$(MAKE) --no-print-directory weights

# log_features: the encoder input of every row of a gaitctl log (MuJoCo kinematics for the stance
# sole, then libgait's gait_features), for the dataset; built with everything else so `train collect`
# and its test find it next to gaitctl.
AE_FEAT := $(BUILD)/log_features
all: $(AE_FEAT)
$(AE_FEAT): train/csrc/log_features.c $(BUILD)/libgait.a
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -o $@ $< $(LIBA) $(LDLIBS)
