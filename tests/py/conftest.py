"""Shared pytest settings for libgait's Python tests."""
import ctypes as C
import os

import pytest

# In `make check SAN=1` libgait.so is built with ASan, whose runtime must be the first library of the
# process; an uninstrumented Python cannot load it through ctypes. The C tests (test_env, test_walk,
# ...) cover the same code under the sanitizers; these Python-binding tests run in the normal build.
needs_plain_libgait_so = pytest.mark.skipif(
    bool(os.environ.get("GAIT_SANFLAGS")),
    reason="sanitizer build: an ASan libgait.so cannot be loaded into uninstrumented Python (the C tests cover it)")


class GaitCmdEnvelope(C.Structure):  # gait_cmd_envelope (gait/mlp.h)
    _fields_ = [("known", C.c_int), ("lo", C.c_double * 3), ("hi", C.c_double * 3), ("source", C.c_char_p)]


class GaitNet(C.Structure):  # gait_net (gait/mlp.h): the tests' one ctypes mirror of it, field for field
    _fields_ = [("name", C.c_char_p), ("kind", C.c_int), ("latent_n", C.c_int), ("n_layers", C.c_int),
                ("dims", C.c_int * 5), ("hidden_act", C.c_int), ("out_act", C.c_int), ("w", C.c_void_p * 4),
                ("b", C.c_void_p * 4), ("in_mean", C.c_void_p), ("in_std", C.c_void_p),
                ("out_scale", C.c_void_p), ("out_bias", C.c_void_p), ("in_clip", C.c_float),
                ("sha256", C.c_char_p), ("trained", C.c_int), ("producer", C.c_char_p), ("data", C.c_char_p),
                ("training", C.c_char_p), ("final_loss", C.c_char_p), ("source", C.c_char_p),
                ("encoder_sha256", C.c_char_p), ("envelope", GaitCmdEnvelope), ("layout", C.c_int)]
