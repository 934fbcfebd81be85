import os

import numpy as np
import pytest

# the suite compiles afresh (JAX's persistent compilation cache, on by default for users, is
# tested on its own in tests/test_compile.py); a caller's own setting is kept
os.environ.setdefault("JAXMPS_CACHE_DIR", "off")


@pytest.fixture(scope="session")
def rng():
    return np.random.default_rng(1234)
