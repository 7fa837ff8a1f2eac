# MLP inference (libgait/src/mlp.c, weights.c) and its tests: include paths and per-file flags.
# weights.c and the tests include the generated headers in weights/ (see mk/weights.mk).
$(BUILD)/obj/libgait/src/weights.o: CFLAGS += -Iweights
$(BUILD)/obj/tests/c/test_mlp.o: CFLAGS += -Iweights
# mlp.c: -O3 for full unrolling of the constant-size layers; -ffp-contract=fast lets the compiler
# fuse multiply-adds (C99 mode turns contraction off by default); no -ffast-math: the sums keep
# their order, which keeps the results within 1e-5 of torch.
MLP_CFLAGS ?= -O3 -ffp-contract=fast
$(BUILD)/obj/libgait/src/mlp.o: CFLAGS += $(MLP_CFLAGS)
