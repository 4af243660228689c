import os

import pytest

# keep numba's thread count fixed so that tests are deterministic on any machine
os.environ.setdefault("NUMBA_NUM_THREADS", "2")


@pytest.fixture
def tmp_run(tmp_path):
    return tmp_path / "run"
