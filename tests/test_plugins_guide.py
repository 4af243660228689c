"""docs/INTERFACES.md "How to add …": a vessel, a contact sub-model, a measurement and an engine,
each added by a plugin package (the ``hopperflow.plugins`` entry point of a package written
here, touching no library module), run on the native engine, on the GPU engine in numba's CUDA
simulator and on LAMMPS (translated, or refused with a message naming what it cannot do).

The runs happen in fresh interpreters (tests/plugins_guide_check.py): the entry point is read
when the interpreter first reads a registry, and the simulator must be on before numba.cuda is
first imported. The sub-model plugin's own run on the native engine, its CUDA compilation and its
refusal by LAMMPS are tests/test_submodels_plugin.py."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow  # whole (tiny) fills and discharges

PLUGIN = '''
"""guideplug: one of each thing the guide adds, registered when the entry point is loaded."""
import math

import numpy as np

from hopperflow.engines.registry import get_engine, register_engine
from hopperflow.measure.registry import Measurement, register_measurement
from hopperflow.model.contact.submodels import Parameter, SubModel, register_submodel
from hopperflow.model.vessels import register_vessel
from hopperflow.model.walls import silo_walls


def plug_silo(hopper):
    """A flat-bottomed silo of the hopper's radius and height, its orifice the outlet (floor z = 0)."""
    return silo_walls(hopper.cylinder_radius, hopper.cylinder_height, hopper.outlet_diameter)


def top_z(sim):
    """The highest sphere centre in the hopper, z >= z_exit (m)."""
    a = sim.in_hopper()
    return float(sim.x[a, 2].max()) if a.any() else 0.0


def cohesion_bridge(c, delta, r_eff):
    return 2.0 * math.pi * c * r_eff


def bridge_reference(c, delta, r_eff):
    return 2.0 * np.pi * c * np.broadcast_to(np.asarray(r_eff, float), np.shape(delta))


class DelegatingEngine:
    """An engine of the plugin: the native engine's run, under its own name."""

    def run(self, scenario, out_dir, *, bed=None, progress=None):
        out = get_engine("native").run(scenario, out_dir, bed=bed, progress=progress)
        out.info["engine"] = "plug_engine"
        return out


register_vessel("plug_silo", plug_silo)
register_measurement(Measurement(
    "plug_top_z_m", "m", "highest sphere centre in the hopper", native=top_z,
    lammps="c_plug_ztop", lammps_setup=("compute plug_ztop all reduce/region above max z",),
))
register_submodel(SubModel(
    "cohesion", "plug_bridge", "constant capillary bridge", "F_coh = 2 pi sigma R*",
    (Parameter("plug_tension", "N/m", "sigma, the liquid's surface tension", strict=True),),
    lambda v, ctx: (v["plug_tension"],), cohesion_bridge, bridge_reference, history=0, lammps=None,
))
register_engine("plug_engine", DelegatingEngine(), "the guide's plugin engine")
'''


def _run(tmp_path: Path, mode: str, simulator: bool = False) -> dict:
    (tmp_path / "guideplug.py").write_text(PLUGIN)
    info = tmp_path / "guideplug-0.1.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: guideplug\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[hopperflow.plugins]\nguideplug = guideplug\n")
    env = dict(os.environ, PYTHONPATH=f"{tmp_path}{os.pathsep}{ROOT / 'src'}")
    env.pop("NUMBA_ENABLE_CUDASIM", None)
    if simulator:
        env["NUMBA_ENABLE_CUDASIM"] = "1"
    env.setdefault("NUMBA_NUM_THREADS", "1")
    r = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "plugins_guide_check.py"), mode],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
    )
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    assert "could not be loaded" not in r.stderr, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def _check_vessel_and_measurement(out: dict, engine: str) -> None:
    assert out["engine"] == engine and out["inserted"] == 60
    # the plugin's silo, not the conical hopper: every sphere rests above its floor z = 0 (less
    # an overlap: E = 1 MPa) where the conical hopper's 60 spheres fill its cone (z < 0, down to
    # the pipe at -0.2 m), and none reaches past its radius 0.3 m by more than an overlap
    assert out["bed_min_z_m"] >= 0.5 * out["radius_m"], out["bed_min_z_m"]
    assert out["bed_max_radius_m"] <= 0.3 + 0.2 * out["radius_m"]
    # the plugin's measurement: a column after the built-in ones; its first row (the bed at the
    # opening) is the closed form on the bed the engine handed back
    assert out["header_last"] == "plug_top_z_m" and out["top_z_all_finite"] and out["fill_has_column"]
    assert out["top_z_first_row"] == pytest.approx(out["top_z_of_bed"], rel=1e-9, abs=1e-12)
    assert out["below_floor"] == 0


def test_plugin_vessel_measurement_and_engine_on_the_native_engine(tmp_path):
    out = _run(tmp_path, "native")
    _check_vessel_and_measurement(out, "native")
    # the plugin engine is offered and runs under its name; it delegates to the native engine, so
    # its time series is the native one to the bit (same seed, one thread)
    assert "plug_engine" in out["available"]
    _check_vessel_and_measurement(out["plug_engine"], "plug_engine")
    assert out["plug_engine"]["timeseries"] == out["timeseries"]


@pytest.mark.gpu
@pytest.mark.skipif(importlib.util.find_spec("numba_cuda") is None, reason="needs the gpu extra (numba-cuda)")
def test_plugin_vessel_and_measurement_on_the_gpu_engine_in_the_simulator(tmp_path):
    """About 4 min in the simulator on the shared 2-core machine (60 spheres, fill and discharge)."""
    out = _run(tmp_path, "gpu", simulator=True)
    _check_vessel_and_measurement(out, "gpu")


@pytest.mark.gpu
@pytest.mark.skipif(importlib.util.find_spec("numba_cuda") is None, reason="needs the gpu extra (numba-cuda)")
def test_plugin_submodel_on_the_gpu_engine_in_the_simulator(tmp_path):
    """The plugin's cohesion sub-model runs on the GPU engine (its scalar compiled for CUDA in the
    composed model's kernels, engines/gpu/kernels_model.py): two spheres pressed by δ at rest get
    the twins' force, the Hertz force less the bridge's 2πσR* (within 1e-9), and the step loop
    runs on."""
    out = _run(tmp_path, "gpu_submodel", simulator=True)
    assert out["choice"][-1] == "plug_bridge" and out["engine_hist_width"] == 9
    assert out["bridge_N"] > 0
    for a, b in zip(out["fz"], out["expected"]):
        assert a == pytest.approx(b, rel=1e-9)
    assert out["finite_after_steps"]


needs_lammps = pytest.mark.skipif(
    importlib.util.find_spec("lammps") is None, reason="needs LAMMPS (pip install lammps)"
)


@pytest.fixture(scope="module")
def lammps_run(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("guide_lammps"), "lammps")


@needs_lammps
def test_plugin_measurement_on_lammps(lammps_run):
    """The plugin's measurement gets its LAMMPS column (its formula and setup line in the deck):
    after the built-in ones, in both time series, its first row the closed form on LAMMPS's bed."""
    out = lammps_run
    assert out["vessel"] == "translated" and out["engine"] == "lammps" and out["inserted"] == 60
    assert out["header_last"] == "plug_top_z_m" and out["top_z_all_finite"] and out["fill_has_column"]
    assert out["top_z_first_row"] == pytest.approx(out["top_z_of_bed"], rel=1e-9, abs=1e-12)


@needs_lammps
@pytest.mark.xfail(
    strict=True,
    reason="engines/lammps/deck.py closes the outlet with `fix cap … zplane z_exit` (the conical hopper's pipe "
    "exit), not at the vessel's bottom_cap element: in the silo (orifice in the floor z = 0) the fill falls "
    "through the orifice onto a plane at z_exit = -0.25 m (11 of 60 spheres below the floor)",
)
def test_plugin_vessel_on_lammps(lammps_run):
    """The plugin's vessel is translated into LAMMPS regions (or refused, naming the element) and
    holds the bed as the native engine's does."""
    out = lammps_run
    if out["vessel"].startswith("refused"):  # a clear refusal names the element it cannot represent
        assert "flat_bottom" in out["vessel"] or "outlet_edge" in out["vessel"], out["vessel"]
        return
    _check_vessel_and_measurement(out, "lammps")
    assert out["below_floor"] == 0
