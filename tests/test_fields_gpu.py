"""Fields on the GPU engine (docs/fields.md): the per-contact forces the field recorder samples from a
GpuSimulation's state (its host views of the lists and histories) equal the native engine's on
the same state. Through numba's CUDA simulator in a subprocess (tests/gpu_fields_checks.py),
like tests/test_gpu.py; on a GPU machine HOPPERFLOW_GPU_DEVICE=1 runs it on the device."""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HAVE_NUMBA_CUDA = importlib.util.find_spec("numba_cuda") is not None
ON_DEVICE = os.environ.get("HOPPERFLOW_GPU_DEVICE") == "1"

pytestmark = [
    pytest.mark.gpu,
    pytest.mark.slow,
    pytest.mark.skipif(not HAVE_NUMBA_CUDA, reason="needs the gpu extra (numba-cuda)"),
]


@pytest.mark.parametrize("law", ["hertz_mindlin", "hertz_history"])
def test_gpu_contacts_sampled_for_fields_equal_native(law):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("NUMBA_ENABLE_CUDASIM", None)
    if not ON_DEVICE:
        env["NUMBA_ENABLE_CUDASIM"] = "1"
    r = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "gpu_fields_checks.py"), "contacts", law, "120"],
        env=env,
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])["contacts"]
    assert out["pairs"] > 10 and out["walls"] > 10
    assert out["pair_rel_diff"] < 1e-12 and out["wall_rel_diff"] < 1e-12
