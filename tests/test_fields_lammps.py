"""Fields from the LAMMPS engine (docs/fields.md, part 7): its deck dumps the bed's contacts at the
opening (engines/lammps/fields.py) and hopperflow computes the fields from them; the fields of
the same bed from the two engines agree."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(importlib.util.find_spec("lammps") is None, reason="LAMMPS (lammps[mpi]) not installed"),
]

from hopperflow.io.particles import ParticleSet, load_bed  # noqa: E402
from hopperflow.model.scenario import load_scenario  # noqa: E402
from hopperflow.workflows.api import run_scenario  # noqa: E402

BASE = [
    "particles.count=400",
    "protocol.fill_time=1.0",
    "hopper.cylinder_radius=0.5",
    "hopper.cylinder_height=1.5",
    "hopper.outlet_diameter=0.5",
    "output.fields=true",
]


def test_deck_dumps_the_contacts_only_with_fields(tmp_path):
    from hopperflow.engines.lammps.deck import write_deck

    on = write_deck(load_scenario("quick", BASE), tmp_path / "on").path.read_text()
    off = write_deck(load_scenario("quick", BASE[:-1]), tmp_path / "off").path.read_text()
    assert "compute hf_pl all pair/local fx fy fz" in on and "region hopper contacts" in on
    assert "hf_pl" not in off and "region hopper contacts" not in off and "NULL contacts" not in off


def test_native_and_lammps_fields_of_the_same_bed_agree(tmp_path):
    """A native bed (histories and velocities dropped, so that both engines start from the same
    state) run from by both engines: the fields of the bed at the opening agree within 3 % (of
    each field's largest magnitude), and so do the force balances."""
    native = run_scenario(load_scenario("quick", BASE + ["protocol.run_time=0.1"]), tmp_path / "fill", resume=False)
    assert native.summary["static_force_balance"]["imbalance"] == pytest.approx(0.0, abs=0.01)
    b = load_bed(tmp_path / "fill" / "bed.npz")
    bed = ParticleSet(b.positions, b.diameters, b.densities)
    out = {}
    summaries = {}
    for eng in ("native", "lammps"):
        s = load_scenario("quick", BASE + ["protocol.run_time=0.05", f"engine.name={eng}"])
        r = run_scenario(s, tmp_path / eng, resume=False, from_bed=bed)
        summaries[eng] = r.summary
        out[eng] = np.load(tmp_path / eng / "fields" / "fill_end.npz")
    a, c = out["native"], out["lammps"]
    for k in ("phi", "vz", "sigma_rr", "sigma_zz", "sigma_rz", "sigma_tt", "rho"):
        scale = float(np.abs(a[k]).max()) or 1.0
        assert float(np.abs(a[k] - c[k]).max()) <= 0.03 * scale, k
    assert float(np.abs(a["sigma_zz"]).max()) > 1000.0  # a loaded bed, not two empty grids
    fa, fc = summaries["native"]["static_force_balance"], summaries["lammps"]["static_force_balance"]
    for k in ("weight_N", "walls_z_N", "bottom_z_N"):
        assert fc[k] == pytest.approx(fa[k], rel=0.03)
    assert (tmp_path / "lammps" / "wall_stress_fill_end.csv").exists()
