"""The LAMMPS engine end to end: deck writing, errors, and a small discharge run from the same
particles as the native engine, for both laws (docs/spec.md §3, §5).

Parity criterion: the two engines integrate the same law from the same bed, but a granular flow
is chaotic, so trajectories decorrelate within a fraction of a second; what must agree is the
statistics. The steady flow rates (block-averaged plateau, ``analysis.regime.classify_run``) must
agree within 3 combined standard errors, and the discharged-mass curves M(t) within 10 % of the
total at every time (about 3 σ of the run-to-run scatter of M(t) we measured between native runs
from perturbed beds of this size). Kept small for CI: 700 spheres, a few seconds per engine.
"""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest

pytestmark = [
    pytest.mark.lammps,
    pytest.mark.skipif(importlib.util.find_spec("lammps") is None, reason="LAMMPS (lammps[mpi]) not installed"),
]

from hopperflow.analysis.regime import classify_run  # noqa: E402
from hopperflow.engines import lammps  # noqa: E402
from hopperflow.engines.lammps.runner import LammpsError, find_lammps, last_error, run_lammps  # noqa: E402
from hopperflow.io.particles import ParticleSet  # noqa: E402
from hopperflow.model.scenario import load_scenario  # noqa: E402

SMALL = ["particles.count=700", "protocol.fill_time=1.5", "protocol.run_time=4.0", "protocol.clog_time=1.0"]


def test_deck_only_writes_deck_data_and_batch_script(tmp_path):
    s = load_scenario("quick", ["engine.name=lammps", "engine.ranks=4"])
    deck = lammps.write_deck(s, tmp_path)
    text = deck.read_text()
    for needle in (
        "units si",
        "atom_style sphere",
        "boundary f f f",
        "comm_modify vel yes",
        "pair_style granular",
        "hertz/material",
        "coeff_restitution",
        "tangential mindlin",
        "region hopper union 3",
        "fix walls all wall/gran/region",
        "unfix cap",
        "processors 1 1 4",
        "fix bal all balance",
        "read_data wave_0.data add append",
        "thermo_modify lost ignore",
    ):
        assert needle in text, needle
    assert "srun lmp -in in.hopper" in (tmp_path / "run_lammps.slurm").read_text()
    assert "fix pour" not in text and (tmp_path / "wave_0.data").exists()  # the native waves (docs/lammps.md)


def test_deck_hertz_history_uses_paper_pair_style(tmp_path):
    s = load_scenario("paper", ["engine.name=lammps"])
    text = lammps.write_deck(s, tmp_path).read_text()
    assert "pair_style gran/hertz/history" in text
    assert "timestep 1e-06" in text
    # walls: same constants through the granular sub-models (see laws.py: LAMMPS 2025 wall bug)
    assert "wall/gran/region granular hertz" in text and "damping viscoelastic" in text


def test_missing_site_command_is_a_clear_error():
    with pytest.raises(LammpsError, match="not an executable"):
        find_lammps(1, "no-such-lmp-binary -in")


def test_failed_run_reports_lammps_message_and_log(tmp_path):
    deck = tmp_path / "in.bad"
    deck.write_text("units si\nthis_is_not_a_command 1 2 3\n")
    with pytest.raises(LammpsError) as err:
        run_lammps(find_lammps(1), deck, tmp_path)
    assert "this_is_not_a_command" in str(err.value) or "Unknown command" in str(err.value)
    assert str(tmp_path / "log.lammps") in str(err.value)
    assert last_error("x\nERROR: Boom (src/a.cpp:1)\n") == "ERROR: Boom (src/a.cpp:1)"


def _steady(o, s):
    ts = o.timeseries
    return classify_run(
        ts["time_s"], ts["discharged_mass_kg"], ts["particles_in_hopper"], sample_interval=s.output.sample_interval
    )


@pytest.mark.parametrize("law", ["hertz_mindlin", "hertz_history"])
def test_discharge_parity_with_native(tmp_path, law):
    from hopperflow.engines.native import driver
    from hopperflow.measure.bed import measure_bed

    s = load_scenario("quick", SMALL + [f"contact.law={law}"])
    filled = driver.run(
        load_scenario("quick", SMALL + [f"contact.law={law}", "protocol.run_time=0.05"]), tmp_path / "fill"
    )
    # the identical initial state for both: LAMMPS cannot read contact histories, so the native
    # run starts from the same bed without them (with them its Q is ~2 % lower here)
    b = filled.bed
    bed = ParticleSet(b.positions, b.diameters, b.densities, b.velocities, b.omegas)
    nat = driver.run(s, tmp_path / "native", bed=bed)
    lam = lammps.run(
        load_scenario("quick", SMALL + [f"contact.law={law}", "engine.name=lammps"]), tmp_path / "lammps", bed=bed
    )
    assert lam.info["engine"] == "lammps" and lam.info["particles_inserted"] == len(bed)
    # the bed LAMMPS started from is the native one: same height
    hb_n = measure_bed(nat.bed, s.hopper).bed_height_m
    hb_l = measure_bed(lam.bed, s.hopper).bed_height_m
    assert abs(hb_n - hb_l) < 0.25 * s.particles.diameter
    # discharged mass curves
    tn, mn = nat.timeseries["time_s"], nat.timeseries["discharged_mass_kg"]
    tl, ml = lam.timeseries["time_s"], lam.timeseries["discharged_mass_kg"]
    total = float(np.sum(bed.masses))
    grid = np.linspace(0.0, min(tn[-1], tl[-1]), 40)
    dm = np.abs(np.interp(grid, tn, mn) - np.interp(grid, tl, ml))
    assert dm.max() < 0.10 * total, (dm.max(), total)
    rn, rl = _steady(nat, s), _steady(lam, s)
    if rn.steady_flow_rate_kg_s is not None and rl.steady_flow_rate_kg_s is not None:
        sig = math.hypot(rn.steady_flow_rate_err_kg_s or 0.0, rl.steady_flow_rate_err_kg_s or 0.0)
        assert abs(rn.steady_flow_rate_kg_s - rl.steady_flow_rate_kg_s) <= 3.0 * sig + 1e-9, (rn, rl)
    else:  # no plateau in one of them: compare the mean flow rates instead
        assert rl.mean_flow_rate_kg_s == pytest.approx(rn.mean_flow_rate_kg_s, rel=0.1)
    assert lam.info["stop_reason"] in ("empty", "no_flow", "run_time")
    assert lam.final is not None and len(lam.final) <= len(bed)
