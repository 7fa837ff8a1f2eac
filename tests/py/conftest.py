"""Shared pytest settings for libgait's Python tests."""
import os

import pytest

# In `make check SAN=1` libgait.so is built with ASan, whose runtime must be the first library of the
# process; an uninstrumented Python cannot load it through ctypes. The C tests (test_env, test_walk,
# ...) cover the same code under the sanitizers; these Python-binding tests run in the normal build.
needs_plain_libgait_so = pytest.mark.skipif(
    bool(os.environ.get("GAIT_SANFLAGS")),
    reason="sanitizer build: an ASan libgait.so cannot be loaded into uninstrumented Python (the C tests cover it)")
