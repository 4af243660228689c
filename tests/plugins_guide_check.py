"""The "How to add" guide's plugin toys run on each engine, in a fresh interpreter per engine
(run by tests/test_plugins_guide.py: the plugin package is found through its entry point, and
numba's CUDA simulator must be switched on before numba.cuda is first imported).

Usage: python tests/plugins_guide_check.py MODE with MODE native, gpu, gpu_submodel or lammps; prints one JSON
line of results. The plugin package (``guideplug``, written by the test) registers a vessel
``plug_silo``, a measurement ``plug_top_z_m``, a cohesion sub-model ``plug_bridge`` and an
engine ``plug_engine``.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

import hopperflow as hf  # noqa: E402

TINY = [
    "hopper.shape='plug_silo'",
    "hopper.cylinder_radius=0.3",
    "hopper.cylinder_height=0.5",
    "hopper.cone_height=0.2",
    "hopper.outlet_diameter=0.25",
    "hopper.outlet_length=0.05",
    "particles.diameter=0.06",
    "particles.count=60",
    "material.youngs_modulus=1e6",
    "protocol.fill_time=0.2",
    "protocol.run_time=0.2",
    "protocol.stop_when_empty=false",
    "protocol.seed=3",
    "output.sample_interval=0.05",
    "name='guide'",
]


def _top_z_of(p, z_exit: float) -> float:
    """The measurement's closed form on a particle set: the highest centre with z ≥ z_exit (m)."""
    z = p.positions[:, 2]
    return float(z[z >= z_exit].max())


def _vessel_and_measurement(engine: str) -> dict:
    """A fill and discharge in the plugin's vessel with the plugin's measurement, on ``engine``."""
    s = hf.load_scenario("quick", [*TINY, f"engine.name='{engine}'"])
    with tempfile.TemporaryDirectory() as tmp:
        r = hf.run(s, out_dir=Path(tmp) / "run")
        header = (Path(tmp) / "run" / "timeseries.csv").read_text().splitlines()[0].split(",")
    bed = r.bed
    radial = np.hypot(bed.positions[:, 0], bed.positions[:, 1])
    return dict(
        engine=r.summary["engine"],
        inserted=int(r.summary["particles_inserted"]),
        bed_min_z_m=float(bed.positions[:, 2].min()),
        below_floor=int(np.count_nonzero(bed.positions[:, 2] < 0.0)),
        below_floor_radius_max_m=float(radial[bed.positions[:, 2] < 0.0].max(initial=0.0)),
        bed_max_radius_m=float((radial + 0.5 * bed.diameters).max()),
        radius_m=float(bed.diameters.max()) / 2,
        header_last=header[-1],
        top_z_first_row=float(r.timeseries["plug_top_z_m"][0]),
        top_z_of_bed=_top_z_of(bed, s.hopper.z_exit),
        top_z_all_finite=bool(np.all(np.isfinite(r.timeseries["plug_top_z_m"]))),
        fill_has_column="plug_top_z_m" in r.fill_timeseries,
        timeseries={k: [float(x) for x in v] for k, v in r.timeseries.items()},
    )


def native() -> dict:
    out = _vessel_and_measurement("native")
    out["plug_engine"] = _vessel_and_measurement("plug_engine")  # the plugin engine (it delegates to native)
    from hopperflow.engines.registry import available_engines

    out["available"] = list(available_engines())
    return out


def gpu() -> dict:
    return _vessel_and_measurement("gpu")


def gpu_submodel() -> dict:
    """The plugin's cohesion sub-model on the GPU engine (a composed model: its scalar compiled
    for CUDA in the engine's kernels): two spheres at rest pressed into each other by δ in a
    GpuSimulation of the scenario; one pair-force evaluation against the sub-models' NumPy
    twins (the normal force less the bridge's), then a few steps of the step loop."""
    from hopperflow.engines.gpu import kernels as GK
    from hopperflow.engines.gpu.simulation import GpuSimulation
    from hopperflow.io.particles import ParticleSet
    from hopperflow.model.contact.model import choice_of

    s = hf.load_scenario(
        "quick",
        [*TINY, "engine.name='gpu'", "contact.cohesion='plug_bridge'", "contact.parameters={plug_tension = 0.07}"],
    )
    choice = choice_of(s.contact, s.material)
    assert choice is not None
    g = GpuSimulation(s)
    r, delta = 0.03, 1e-4
    x = np.array([[0.0, 0.0, 0.3], [0.0, 0.0, 0.3 + 2 * r - delta]])
    g.add_particles(ParticleSet(x, np.full(2, 2 * r), s.particles.density, np.zeros((2, 3)), np.zeros((2, 3))))
    GK.pair_forces(g)
    g._touch()
    sms = choice.submodels()
    pp = np.asarray(g.pp)
    r_eff = np.array([r / 2])
    fne = float(np.ravel(sms["normal"].reference(pp[0], pp[1], np.array([delta]), r_eff)[0])[0])
    fcoh = float(np.ravel(sms["cohesion"].reference(pp[12], np.array([delta]), r_eff))[0])
    fz = sorted(float(a) for a in np.asarray(g.f)[:, 2])
    g.advance(5)
    return dict(
        choice=list(choice.key()),
        fz=fz,
        expected=[-(fne - fcoh), fne - fcoh],
        bridge_N=fcoh,
        finite_after_steps=bool(np.all(np.isfinite(np.asarray(g.x)))),
        engine_hist_width=int(g.lists.hist.shape[0]) if g.lists is not None else 0,
    )


def lammps() -> dict:
    from hopperflow.engines.lammps.walls import wall_regions
    from hopperflow.model.vessels import vessel_walls

    s = hf.load_scenario("quick", [*TINY, "engine.name='lammps'"])
    try:
        wall_regions(vessel_walls(s.hopper))
    except ValueError as err:
        return dict(vessel=f"refused: {err}")
    out = _vessel_and_measurement("lammps")
    out["vessel"] = "translated"
    return out


if __name__ == "__main__":
    mode = sys.argv[1]
    print(json.dumps({"native": native, "gpu": gpu, "gpu_submodel": gpu_submodel, "lammps": lammps}[mode]()))
