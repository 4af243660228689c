"""numba's disk cache holds the composed contact models' kernels, one entry per choice of
sub-models (engines/native/kernels_model.py, ``cache_tag``): a second process loads the kernels of
a model the first compiled (no compile, the same trajectory), and another choice compiles its own
instead of loading the first's — the copies share source, file and line, so without the per-choice
name numba would load one for the other."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [
    pytest.mark.slow,  # two compiles of the composed kernels (~40 s each)
    pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1", reason="needs numba's compiler"),
]

HERE = Path(__file__).resolve().parent


def _run(rolling: str, cache: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_DISABLE_JIT"}
    env.update(NUMBA_CACHE_DIR=str(cache), NUMBA_NUM_THREADS="1")
    env["PYTHONPATH"] = os.pathsep.join([str(HERE.parent / "src"), env.get("PYTHONPATH", "")])
    out = subprocess.run(
        [sys.executable, str(HERE / "jitcache_model_run.py"), rolling],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_composed_model_is_loaded_from_the_disk_cache_and_another_compiles_its_own(tmp_path):
    first = _run("sds", tmp_path)
    assert first["misses"] >= 1 and first["hits"] == 0  # compiled, and stored
    assert first["name"].startswith("run_steps__m")
    again = _run("sds", tmp_path)
    assert again["hits"] >= 1 and again["misses"] == 0  # loaded: no compile
    assert again["digest"] == first["digest"]
    other = _run("epsd", tmp_path)
    assert other["misses"] >= 1 and other["hits"] == 0  # its own kernels, not the sds model's
    assert other["name"] != first["name"]
    assert other["digest"] != first["digest"]
