"""numba's disk cache notices an edit of a source that a cached kernel inlines
(:mod:`hopperflow.model.jitcache`): a copy of the package is run, its contact law edited, and run
again. Without the dependency stamp the second run loads the kernel of ``engines/collide.py``
(whose own file did not change) from the disk cache and prints the old force."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "hopperflow"
LAW = Path("model") / "contact" / "laws.py"
ELASTIC = "fn = 4.0 / 3.0 * p1 * a * delta"  # the Hertz elastic term of hertz_mindlin
CODE = (
    "import json; from hopperflow.engines.collide import CollisionSpec, simulate_collision as s; "
    "r = s(CollisionSpec(target='wall', restitution=0.9, speed=1.0)); "
    "print(json.dumps(r['max_normal_force_N']))"
)


def _run(root: Path) -> float:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "NUMBA_DISABLE_JIT")}
    env["PYTHONPATH"] = str(root)
    env["NUMBA_NUM_THREADS"] = "1"
    out = subprocess.run([sys.executable, "-c", CODE], env=env, cwd=root, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1", reason="needs numba's compiler")
def test_editing_an_inlined_law_recompiles_the_cached_kernel(tmp_path):
    root = tmp_path / "src"
    shutil.copytree(SRC, root / "hopperflow", ignore=shutil.ignore_patterns("__pycache__"))
    first = _run(root)
    again = _run(root)  # from the disk cache this time
    assert again == first
    assert list((root / "hopperflow" / "engines" / "__pycache__").glob("collide.*.nbi")), "no cache written"
    law = root / "hopperflow" / LAW
    text = law.read_text()
    assert ELASTIC in text, "the test's edit no longer matches the law's source: update ELASTIC"
    law.write_text(text.replace(ELASTIC, "fn = 8.0 / 3.0 * p1 * a * delta"))  # twice as stiff
    edited = _run(root)
    # a stiffer Hertz spring gives a higher peak force at the same impact speed (F_max ∝ E*^{2/5})
    assert edited > 1.2 * first, (first, edited)
