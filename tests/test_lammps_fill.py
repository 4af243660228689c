"""The LAMMPS engine fills the hopper as the native engine does (docs/lammps.md): the same insertion
waves (engines/native/insertion.py, one ``read_data … add append`` per wave), the same wave and
settle rules, the same requested/inserted counts, for mono- and polydisperse scenarios, and a
``--deck-only`` deck that carries its wave files.

Agreement criteria (a granular fill is chaotic: the waves are identical, the beds are statistically
alike): the same number inserted; packing fraction within 0.02 and bed height within 2 d; the
discharge that follows with steady Q within 3 combined standard errors (the parity criterion of
tests/test_lammps_engine.py) and M(t) within 10 % of the total. Kept small for CI (700–1000
spheres); the full quick scenario is the opt-in test at the end (HOPPERFLOW_FULL_CHECKS=1; its
hand run is recorded in docs/lammps.md).
"""

from __future__ import annotations

import importlib.util
import math
import os

import numpy as np
import pytest

pytestmark = [
    pytest.mark.lammps,
    pytest.mark.skipif(importlib.util.find_spec("lammps") is None, reason="LAMMPS (lammps[mpi]) not installed"),
]

from hopperflow.analysis.regime import classify_run  # noqa: E402
from hopperflow.engines import lammps  # noqa: E402
from hopperflow.engines.lammps.runner import find_lammps, run_lammps  # noqa: E402
from hopperflow.engines.native import driver  # noqa: E402
from hopperflow.measure.bed import measure_bed  # noqa: E402
from hopperflow.model.psd import number_mean_diameter  # noqa: E402
from hopperflow.model.scenario import load_scenario  # noqa: E402

# the quick scenario scaled for CI: 1000 spheres in a narrower cylinder (R = 0.6 m; the preset's
# fill time, one wave as in the preset). fix pour left a denser bed here (phi 0.595 vs 0.567).
NARROW = ["particles.count=1000", "hopper.cylinder_radius=0.6", "protocol.run_time=4.0", "protocol.clog_time=1.0"]
# polydisperse, in a shorter cylinder that the first wave cannot fill (several waves), filled until
# settled. Since docs/physics.md a polydisperse wave is placed by random sequential addition and holds
# all 700 at the default insertion_packing 0.4; at 0.15 the first wave holds 581 (plan: 581 + 119)
POLY = [
    "particles.count=700",
    "protocol.fill_time=4.0",
    "protocol.settle_kinetic_energy=0.01",
    "protocol.run_time=0.05",
    "hopper.cylinder_height=1.0",
    "protocol.insertion_packing=0.15",
    "particles.psd.kind=lognormal",
    "particles.psd.median=0.1",
    "particles.psd.gsd=1.15",
]


def _lammps(ov):
    return load_scenario("quick", ov + ["engine.name=lammps"])


def _assert_beds_agree(nat, lam, s):
    assert lam.info["particles_requested"] == nat.info["particles_requested"] == s.particles.count
    assert lam.info["particles_inserted"] == nat.info["particles_inserted"]
    bn, bl = measure_bed(nat.bed, s.hopper), measure_bed(lam.bed, s.hopper)
    d = number_mean_diameter(s.particles)
    assert abs(bn.packing_fraction - bl.packing_fraction) < 0.02, (bn.packing_fraction, bl.packing_fraction)
    assert abs(bn.bed_height_m - bl.bed_height_m) < 2.0 * d, (bn.bed_height_m, bl.bed_height_m)


def _steady(o, s):
    ts = o.timeseries
    return classify_run(
        ts["time_s"], ts["discharged_mass_kg"], ts["particles_in_hopper"], sample_interval=s.output.sample_interval
    )


def test_fill_and_discharge_match_native(tmp_path):
    """The quick scenario, scaled (NARROW): both engines fill (no bed handed over), then
    discharge; same count, same bed, same flow rate."""
    s = load_scenario("quick", NARROW)
    nat = driver.run(s, tmp_path / "native")
    lam = lammps.run(_lammps(NARROW), tmp_path / "lammps")
    assert lam.info["lammps_fill"] == "driven" and lam.info["insertion_waves"] == 1
    assert nat.info["particles_inserted"] == 1000
    _assert_beds_agree(nat, lam, s)
    # the discharge that follows
    tn, mn = nat.timeseries["time_s"], nat.timeseries["discharged_mass_kg"]
    tl, ml = lam.timeseries["time_s"], lam.timeseries["discharged_mass_kg"]
    total = float(np.sum(nat.bed.masses))
    grid = np.linspace(0.0, min(tn[-1], tl[-1]), 40)
    dm = np.abs(np.interp(grid, tn, mn) - np.interp(grid, tl, ml))
    assert dm.max() < 0.10 * total, (dm.max(), total)
    rn, rl = _steady(nat, s), _steady(lam, s)
    if rn.steady_flow_rate_kg_s is not None and rl.steady_flow_rate_kg_s is not None:
        sig = math.hypot(rn.steady_flow_rate_err_kg_s or 0.0, rl.steady_flow_rate_err_kg_s or 0.0)
        assert abs(rn.steady_flow_rate_kg_s - rl.steady_flow_rate_kg_s) <= 3.0 * sig + 1e-9, (rn, rl)
    else:
        assert rl.mean_flow_rate_kg_s == pytest.approx(rn.mean_flow_rate_kg_s, rel=0.1)
    # the fill's time series runs from −fill_time, as the native one
    assert lam.fill_timeseries["time_s"][0] < -1.4 and len(lam.fill_timeseries["time_s"]) > 20


@pytest.fixture(scope="module")
def poly_native(tmp_path_factory):
    s = load_scenario("quick", POLY)
    return s, driver.run(s, tmp_path_factory.mktemp("poly_native"))


def test_polydisperse_multiwave_fill_matches_native(tmp_path, poly_native):
    """Three waves of a size distribution: LAMMPS, driven by the native rules, inserts the native
    waves (the first one is identical sphere for sphere) and the same count."""
    s, nat = poly_native
    lam = lammps.run(_lammps(POLY), tmp_path / "lammps")
    assert lam.info["insertion_waves"] >= 2
    assert nat.info["particles_inserted"] == 700
    _assert_beds_agree(nat, lam, s)
    # wave 0 = the native engine's first wave: same spheres (diameters and positions)
    from hopperflow.engines.native.insertion import insertion_slab, make_wave
    from hopperflow.io.particles import read_lammps_data

    w0 = make_wave(s, s.particles.count, *insertion_slab(s, -np.inf), np.random.default_rng(s.protocol.seed))
    got = read_lammps_data(tmp_path / "lammps" / "lammps" / "wave_0.data")
    np.testing.assert_allclose(got.diameters, w0.diameters, rtol=1e-11)
    np.testing.assert_allclose(got.positions, w0.positions, rtol=0, atol=1e-11)


def test_deck_only_carries_its_waves_and_runs_without_python(tmp_path, poly_native):
    """``--deck-only``: the deck reads wave_k.data files written beside it and decides the waves
    in LAMMPS (if/jump), so ``lmp -in in.hopper`` in that folder is the whole batch job; the bed
    it leaves matches the native one."""
    s, nat = poly_native
    deck = lammps.write_deck(_lammps(POLY), tmp_path)
    text = deck.read_text()
    assert "fix pour" not in text and "read_data wave_0.data add append" in text
    assert "include wave_${wk}.in" in text and "jump SELF fill" in text
    waves = sorted(p.name for p in tmp_path.glob("wave_*.data"))
    assert len(waves) >= 2 and (tmp_path / "wave_1.in").exists()
    run_lammps(find_lammps(1), deck, tmp_path)
    lam = lammps.read_run_dir(_lammps(POLY), tmp_path)
    _assert_beds_agree(nat, lam, s)


def test_settle_criterion_ends_the_fill_early(tmp_path):
    """``protocol.settle_kinetic_energy``: the fill stops once everything is in and KE/n is below
    it, in the driven fill and in the deck (the fill time series then ends before 0)."""
    ov = [
        "particles.count=300",
        "protocol.fill_time=3.0",
        "protocol.run_time=0.05",
        "protocol.settle_kinetic_energy=0.01",
    ]
    lam = lammps.run(_lammps(ov), tmp_path / "driven")
    assert lam.info["fill_settled"] and lam.info["particles_inserted"] == 300
    t_end = lam.fill_timeseries["time_s"][-1]
    assert t_end < -0.5
    sch = lammps.run(_lammps(ov), tmp_path / "scheduled", fill="scheduled")
    assert sch.info["particles_inserted"] == 300
    assert sch.fill_timeseries["time_s"][-1] < -0.5


# a nominal fill too short to settle (docs/physics.md): the native fill goes on past fill_time
EXTENDED = ["particles.count=300", "protocol.fill_time=0.3", "protocol.max_fill_time=3.0", "protocol.run_time=0.05"]


def test_a_fill_too_short_extends_as_native(tmp_path):
    """fill_time = 0.3 s does not settle 300 spheres: the native fill extends (default settle
    threshold, up to max_fill_time) and so do the driven LAMMPS fill and the deck's if/jump fill;
    same count, same bed, the fill's real length in the info, its time series shifted to end at
    the opening, and summary.json's fill flags clean for LAMMPS too."""
    from hopperflow.workflows.api import run_scenario

    s = load_scenario("quick", EXTENDED)
    nat = driver.run(s, tmp_path / "native")
    assert 0.4 < nat.info["fill_time_s"] < 3.0
    sch = lammps.run(_lammps(EXTENDED), tmp_path / "scheduled", fill="scheduled")
    # the driven fill through the runner: summary.json's fill flags from the engine info
    sm = run_scenario(_lammps(EXTENDED), tmp_path / "driven").summary
    assert sm["fill_complete"] is True and sm["bed_settled"] is True and sm["hopper_full"] is False, sm["fill_problem"]
    lam = lammps.read_run_dir(_lammps(EXTENDED), tmp_path / "driven" / "lammps")
    assert lam.info["fill_time_s"] == pytest.approx(sm["fill_time_s"], abs=1e-9)
    for o in (lam, sch):
        assert 0.4 < o.info["fill_time_s"] < 3.0, o.info["fill_time_s"]
        assert o.info["fill_time_nominal_s"] == 0.3 and o.info["fill_cap_s"] == 3.0
        assert o.info["hopper_full"] is False
        _assert_beds_agree(nat, o, s)
        t = o.fill_timeseries["time_s"]  # shifted: ends at the opening, begins at −(fill length)
        assert -s.output.sample_interval - 1e-9 <= t[-1] <= 1e-9, t[-1]
        assert t[0] == pytest.approx(-o.info["fill_time_s"], abs=1e-6)


def test_a_full_hopper_is_reported_by_the_lammps_engine(tmp_path):
    """More spheres requested than the hopper holds (tests/test_fill.py's full hopper): the driven
    LAMMPS fill finds no room above the settled bed, as native, and says so through the engine
    info (``hopper_full``), so summary.json's fill_state does not flag the bed."""
    from hopperflow.measure.bed import fill_state

    full = [
        "particles.count=2000",
        "particles.diameter=0.15",
        "hopper.cylinder_radius=0.6",
        "hopper.cone_height=0.4",
        "hopper.outlet_diameter=0.5",
        "hopper.outlet_length=0.1",
        "hopper.cylinder_height=1.0",
        "protocol.fill_time=1.0",
        "protocol.run_time=0.05",
    ]
    lam = lammps.run(_lammps(full), tmp_path / "driven")
    assert lam.info["particles_inserted"] < 2000 and lam.info["fill_no_room"] is True
    assert lam.info["hopper_full"] is True
    st = fill_state(lam.bed, lam.info["particles_requested"], None, hopper_full=lam.info["hopper_full"])
    assert st["bed_settled"] is True and st["fill_problem"] == "" and st["fill_complete"] is True


def test_the_end_rule_is_the_native_one():
    """fill.fill_ends is measure.fill_may_end + measure.settle_threshold (the native rule): an
    explicit threshold ends the fill before fill_time, the default one only past it, and never
    while spheres remain to insert (with room)."""
    from hopperflow.engines.lammps.fill import fill_ends

    s = load_scenario("quick", ["particles.count=10"])
    m, d = 3000 * math.pi / 6 * 0.1**3, 0.1
    thr = 1e-3 * m * 9.81 * d  # measure.settle_threshold's default
    calm, busy = 0.5 * thr * 10, 2.0 * thr * 10  # total KE of 10 spheres
    assert not fill_ends(s, False, 10, 10, False, 10, calm, 10 * m, d)  # default: not before fill_time
    assert fill_ends(s, True, 10, 10, False, 10, calm, 10 * m, d)
    assert not fill_ends(s, True, 10, 10, False, 10, busy, 10 * m, d)
    assert not fill_ends(s, True, 8, 10, False, 10, calm, 10 * m, d)  # spheres remain …
    assert fill_ends(s, True, 8, 10, True, 10, calm, 10 * m, d)  # … unless there is no room
    e = load_scenario("quick", ["particles.count=10", "protocol.settle_kinetic_energy=1e-3"])
    assert fill_ends(e, False, 10, 10, False, 10, 0.5e-3 * 10, 10 * m, d)  # explicit: at once
    assert not fill_ends(e, False, 10, 10, False, 10, 2e-3 * 10, 10 * m, d)


@pytest.mark.slow
@pytest.mark.skipif(
    not os.environ.get("HOPPERFLOW_FULL_CHECKS"),
    reason="the full quick fill (minutes on 2 cores); set HOPPERFLOW_FULL_CHECKS=1",
)
def test_cli_quick_lammps_inserts_all_3000(tmp_path):
    """`hopperflow run quick --engine lammps`: 3000 of 3000 inserted (fix pour gave 2293)."""
    from typer.testing import CliRunner

    from hopperflow.cli import app

    r = CliRunner().invoke(
        app,
        ["run", "quick", "--engine", "lammps", "--out", str(tmp_path / "q"), "-q", "--set", "protocol.run_time=0.05"],
    )
    assert r.exit_code == 0, r.output
    assert "3000 of 3000 particles inserted" in r.output


def test_session_queries_and_reports_lammps_errors(tmp_path):
    """The pipe the driven fill talks through: values come back; a LAMMPS error ends the session
    with LAMMPS's own message and the log's path."""
    from hopperflow.engines.lammps.runner import LammpsError, LammpsSession

    sess = LammpsSession(find_lammps(1), tmp_path, transcript=tmp_path / "in.replay")
    sess.send("units si", "variable a equal 3.5")
    assert sess.query("v_a*2", "2^10") == [7.0, 1024.0]
    with pytest.raises(LammpsError) as err:
        sess.send("this_is_not_a_command 1 2")
        sess.query("v_a")
    assert "this_is_not_a_command" in str(err.value) or "Unknown command" in str(err.value)
    assert str(tmp_path / "log.lammps") in str(err.value)
    sess.kill()
    assert "variable a equal 3.5" in (tmp_path / "in.replay").read_text()
