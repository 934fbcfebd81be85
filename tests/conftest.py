import atexit
import os
import shutil
import tempfile

import numpy as np
import pytest

# the suite's programs go to a persistent compilation cache of its own, made empty for each run
# and removed after it: every program is compiled once per run, and a test that builds the same
# program as an earlier one (or as the other worker) loads it instead of compiling it again.
# The user's cache is never read or written (its behaviour is tested on its own in
# tests/test_compile.py); a caller's own JAXMPS_CACHE_DIR ("off": compile every program in every
# test) is kept. The process that made the folder (pytest's, or the xdist controller's, whose
# environment the workers inherit) removes it.
if "JAXMPS_CACHE_DIR" not in os.environ:
    _suite_cache = tempfile.mkdtemp(prefix="jaxmps-test-cache-")
    os.environ["JAXMPS_CACHE_DIR"] = _suite_cache
    atexit.register(shutil.rmtree, _suite_cache, ignore_errors=True)


@pytest.fixture(scope="session")
def rng():
    return np.random.default_rng(1234)
