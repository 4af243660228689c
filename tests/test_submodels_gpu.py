"""Contact sub-models (docs/physics.md): the composed sub-models compiled for CUDA (``numba.cuda.jit(device=True)`` of the
same sources, through numba's CUDA simulator: CI has no GPU) give the same collisions as the
CPU (``numba.njit``) within 1e-9 relative — sphere–wall and sphere–sphere, every kind of
sub-model in at least one case. Runs in a subprocess (tests/submodel_gpu_check.py) so that the
simulator does not change the other tests' numba."""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = [
    pytest.mark.slow,
    pytest.mark.gpu,
    pytest.mark.skipif(importlib.util.find_spec("numba_cuda") is None, reason="needs the gpu extra (numba-cuda)"),
]


def test_cuda_compiled_submodels_collide_as_the_cpu_ones():
    env = dict(os.environ, NUMBA_ENABLE_CUDASIM="1")
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    r = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "submodel_gpu_check.py"), "wall", "sphere"],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert len(out) == 6
    for case, d in out.items():
        assert d["steps"] > 300, case
        assert d["rel"] <= 1e-9 and d["history_abs"] <= 1e-9, (case, d)
