"""Contact sub-models (docs/physics.md), docs/INTERFACES.md "How to add a sub-model": a toy sub-model registered from a plugin
package (cohesion = "bridge", F = 2πσR*, touching no library module) runs in ``collide``, on the
native engine (same impact, 1e-9) and through the CUDA target (simulator, 1e-9), is accepted by
the scenario with its own parameter, and is refused by name for LAMMPS."""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow  # the engine compiles its kernels for the plugin's model

PLUGIN = '''
import math
import numpy as np
from hopperflow.model.contact.submodels import Parameter, SubModel, register_submodel


def cohesion_bridge(c, delta, r_eff):
    """F_coh = 2 pi sigma R* (N), c = sigma (N/m): a capillary bridge, constant while touching."""
    return 2.0 * math.pi * c * r_eff


def reference(c, delta, r_eff):
    return 2.0 * np.pi * c * np.broadcast_to(np.asarray(r_eff, float), np.shape(delta))


register_submodel(SubModel(
    "cohesion", "bridge", "constant capillary bridge", "F_coh = 2 pi sigma R*",
    (Parameter("bridge_tension", "N/m", "sigma, the liquid's surface tension", strict=True),),
    lambda v, ctx: (v["bridge_tension"],), cohesion_bridge, reference, history=0, lammps=None,
))
'''


def _run(tmp_path, mode, simulator=False):
    (tmp_path / "bridgeplug.py").write_text(PLUGIN)
    info = tmp_path / "bridgeplug-0.1.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: bridgeplug\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[hopperflow.plugins]\nbridgeplug = bridgeplug\n")
    env = dict(os.environ, PYTHONPATH=f"{tmp_path}{os.pathsep}{ROOT / 'src'}")
    env.pop("NUMBA_ENABLE_CUDASIM", None)
    if simulator:
        env["NUMBA_ENABLE_CUDASIM"] = "1"
    r = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "submodel_plugin_check.py"), mode],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_a_plugin_submodel_runs_in_collide_and_on_the_native_engine_and_is_refused_by_lammps(tmp_path):
    out = _run(tmp_path, "cpu")
    assert out["choice"][-1] == "bridge"
    # undamped: the most tensile force is the bridge's 2πσR* less the Hertz force of that step
    assert out["min_normal_force_N"] == pytest.approx(out["expected_min_N"], rel=1e-9)
    assert out["pull_off_N"] <= out["min_normal_force_N"] < 0.8 * out["pull_off_N"]
    for a, b in zip(out["engine"], out["collide"]):
        assert a == pytest.approx(b, rel=1e-9)
    assert "contact.cohesion = 'bridge': LAMMPS has no such sub-model" in out["lammps"]


@pytest.mark.skipif(importlib.util.find_spec("numba_cuda") is None, reason="needs the gpu extra (numba-cuda)")
def test_a_plugin_submodel_compiles_for_cuda(tmp_path):
    out = _run(tmp_path, "cuda", simulator=True)
    assert out["device"] == "cuda" and out["rel"] <= 1e-9
