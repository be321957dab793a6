import os

import numpy as np
import pytest

#: Long tests run in a small size unless LASERBENCH_LONG=1 (CI runs the small size).
LONG = os.environ.get("LASERBENCH_LONG", "0") == "1"


@pytest.fixture
def np_rng(request):
    """A generator seeded from the test's name, so each test is reproducible on its own."""
    seed = int.from_bytes(request.node.nodeid.encode()[-8:].rjust(8, b"\0"), "little") % 2**32
    return np.random.default_rng(seed)
