"""The native engine end to end: run directory, reproducibility, bit-for-bit resume, starting
from a saved bed, blow-up diagnosis, requested vs inserted counts."""

import numpy as np
import pytest

from hopperflow.engines.base import SimulationError
from hopperflow.io.particles import load_bed, read_lammps_data, write_csv, write_lammps_data
from hopperflow.model.scenario import load_scenario
from hopperflow.workflows.api import run_scenario
from hopperflow.workflows.runner import read_timeseries

TINY = [
    "particles.count=400",
    "hopper.cylinder_radius=0.6",
    "hopper.cone_height=0.4",
    "hopper.outlet_diameter=0.5",
    "hopper.outlet_length=0.1",
    "hopper.cylinder_height=1.0",
    "protocol.fill_time=0.8",
    "protocol.run_time=1.5",
    "output.sample_interval=0.05",
    "name='tiny'",
]


def tiny(*extra):
    return load_scenario("quick", TINY + list(extra))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny")
    res = run_scenario(tiny(), out)
    return out, res.summary


def test_run_directory_is_complete(tiny_run):
    out, sm = tiny_run
    for f in (
        "scenario.toml",
        "versions.json",
        "timeseries.csv",
        "fill_timeseries.csv",
        "summary.json",
        "bed.npz",
        "particles_final.dump",
        "particles_final.vtu",
        "walls.stl",
        "flow_rate.png",
        "progress.json",
    ):
        assert (out / f).is_file(), f
    assert not (out / "checkpoint.npz").exists()
    for k in (
        "engine",
        "law",
        "timestep_s",
        "particles_requested",
        "particles_inserted",
        "bed_height_m",
        "bed_height_above_outlet_m",
        "packing_fraction",
        "regime",
        "steady_flow_rate_kg_s",
        "discharged_mass_kg",
        "simulated_time_s",
        "wall_time_s",
        "particle_steps_per_s",
        "hopperflow_version",
        "seed",
    ):
        assert k in sm, k
    ts = read_timeseries(out / "timeseries.csv")
    assert list(ts) == [
        "time_s",
        "discharged_mass_kg",
        "flow_rate_kg_s",
        "particles_in_hopper",
        "kinetic_energy_J",
        "max_overlap_ratio",
    ]
    assert sm["particles_inserted"] == 400
    # the mass balance: discharged + still in the hopper = inserted
    m = 3000 * np.pi / 6 * 0.1**3
    assert ts["discharged_mass_kg"][-1] + ts["particles_in_hopper"][-1] * m == pytest.approx(400 * m)
    assert np.all(np.diff(ts["discharged_mass_kg"]) >= -1e-9)
    assert ts["discharged_mass_kg"][-1] > 0.5 * 400 * m
    # the written scenario reproduces the run's scenario
    assert load_scenario(str(out / "scenario.toml")) == tiny()
    # the dump is LAMMPS dump text with the atoms left
    text = (out / "particles_final.dump").read_text().splitlines()
    assert text[0] == "ITEM: TIME" and "ITEM: ATOMS id type x y z" in "\n".join(text)


def test_bed_height_and_packing_are_physical(tiny_run):
    _, sm = tiny_run
    assert 0.3 < sm["packing_fraction"] < 0.68
    # the settled bed volume must match the measured surface within a layer
    from hopperflow.model.geometry import volume_below

    s = tiny()
    solid = 400 * np.pi / 6 * 0.1**3
    v = volume_below(s.hopper, sm["bed_height_m"])
    assert solid / v == pytest.approx(sm["packing_fraction"], rel=0.25)


def test_same_seed_same_result(tiny_run, tmp_path):
    out, _ = tiny_run
    run_scenario(tiny(), tmp_path)
    a = (out / "timeseries.csv").read_text()
    b = (tmp_path / "timeseries.csv").read_text()
    assert a == b
    run_scenario(tiny("protocol.seed=7"), tmp_path / "other")
    assert (tmp_path / "other" / "timeseries.csv").read_text() != a


class _Interrupt:
    """Progress sink that interrupts the run after a number of reports (like Ctrl-C)."""

    def __init__(self, after):
        self.after = after
        self.calls = 0

    def update(self, **kw):
        self.calls += 1
        if self.calls == self.after:
            raise KeyboardInterrupt


@pytest.mark.parametrize("after", [10, 30])  # during the fill, during the discharge
def test_interrupted_run_resumes_bit_for_bit(tiny_run, tmp_path, after):
    out, _ = tiny_run
    s = tiny("output.checkpoint_interval=0.000001")
    with pytest.raises(KeyboardInterrupt):
        run_scenario(s, tmp_path, progress=_Interrupt(after))
    assert (tmp_path / "checkpoint.npz").exists()
    assert not (tmp_path / "summary.json").exists()
    run_scenario(s, tmp_path)
    assert (tmp_path / "timeseries.csv").read_text() == (out / "timeseries.csv").read_text()
    # the saved bed keeps its contact histories through the interruption
    a, b = load_bed(out / "bed.npz"), load_bed(tmp_path / "bed.npz")
    assert sorted(a.extra) == sorted(b.extra) and len(a.extra["pair_hist"]) > 0
    np.testing.assert_array_equal(a.extra["pair_hist"], b.extra["pair_hist"])


def test_discharge_from_saved_bed_is_identical(tiny_run, tmp_path):
    out, sm = tiny_run
    res = run_scenario(tiny(), tmp_path, from_bed=out / "bed.npz")
    a = read_timeseries(out / "timeseries.csv")
    b = read_timeseries(tmp_path / "timeseries.csv")
    np.testing.assert_allclose(b["discharged_mass_kg"], a["discharged_mass_kg"], rtol=0, atol=1e-9)
    assert res.summary["bed_height_m"] == pytest.approx(sm["bed_height_m"])


def test_discharge_from_csv_and_lammps_data(tiny_run, tmp_path):
    out, sm = tiny_run
    bed = load_bed(out / "bed.npz")
    write_csv(tmp_path / "bed.csv", bed)
    write_lammps_data(tmp_path / "bed.data", bed, np.array([[-1, 1], [-1, 1], [-1, 2]]))
    back = read_lammps_data(tmp_path / "bed.data")
    np.testing.assert_allclose(back.positions, bed.positions, rtol=1e-11)
    for src in ("bed.csv", "bed.data"):
        res = run_scenario(tiny(), tmp_path / src.replace(".", "_"), from_bed=tmp_path / src)
        # no contact history in these files: the same bed, statistically the same discharge
        assert res.summary["particles_inserted"] == 400
        assert res.summary["discharged_mass_kg"] == pytest.approx(sm["discharged_mass_kg"], rel=0.1)


def test_blow_up_stops_with_diagnosis_and_keeps_what_it_wrote(tmp_path):
    s = tiny("protocol.timestep=0.004", "protocol.force_timestep=true", "material.youngs_modulus=1e5")
    with pytest.raises(SimulationError) as e:
        run_scenario(s, tmp_path)
    msg = str(e.value)
    assert any(w in msg for w in ("overlap", "non-finite", "wall", "left the domain"))
    assert (tmp_path / "error.txt").exists()
    assert (tmp_path / "fill_timeseries.csv").exists()


def test_requested_versus_inserted_when_the_hopper_is_full(tmp_path):
    s = tiny("particles.count=5000", "protocol.fill_time=1.2", "protocol.run_time=0.1")
    res = run_scenario(s, tmp_path)
    assert res.summary["particles_requested"] == 5000
    assert 400 < res.summary["particles_inserted"] < 5000


@pytest.mark.parametrize("after", [10, 31])  # during the fill, during the discharge (off the grid)
def test_resumed_run_writes_snapshots_on_the_same_grid(tmp_path, after):
    """The snapshot counter is in the checkpoint: an interrupted and resumed run writes its particle
    snapshots at the same steps as an uninterrupted one (ab06e25 wrote an extra, off-grid one
    right after the resume)."""
    snap = ["output.snapshot_interval=0.2", "output.checkpoint_interval=0.000001"]
    full, part = tmp_path / "full", tmp_path / "resumed"
    run_scenario(tiny(*snap), full)
    with pytest.raises(KeyboardInterrupt):
        run_scenario(tiny(*snap), part, progress=_Interrupt(after))
    run_scenario(tiny(*snap), part)
    names = sorted(p.name for p in (full / "snapshots").glob("*.dump"))
    assert len(names) >= 10
    assert sorted(p.name for p in (part / "snapshots").glob("*.dump")) == names


def test_versions_json_carries_what_the_engine_says_of_itself(tmp_path):
    """versions.json: the libraries, plus an engine module's own ``versions()`` (LAMMPS's
    version here; the GPU engine's device name is checked in tests/test_gpu.py)."""
    import json

    from hopperflow.engines import lammps
    from hopperflow.workflows import runner

    v = runner._versions("lammps", lammps)
    assert v["engine"] == "lammps" and "lammps" in v and v["numba"]

    class Broken:
        @staticmethod
        def versions():
            raise RuntimeError("no driver")

    v = runner._versions("x", Broken)
    assert v["engine_versions_error"] == "RuntimeError: no driver"
    assert json.loads(json.dumps(v)) == v


def test_threads_are_set_per_simulation_not_inherited():
    """numba's thread count is process-wide: a Simulation with threads=None (every core) made
    after one with threads=1 runs on every core, not on the 1 the first one left behind (before,
    it did: a run's speed and its parallel summation order depended on what ran before it in the
    same process)."""
    import numba

    from hopperflow.engines.native.simulation import Simulation
    from hopperflow.model.scenario import load_scenario

    s = load_scenario("quick", ["particles.count=10"])
    every = numba.config.NUMBA_NUM_THREADS
    Simulation(s, threads=1)
    assert numba.get_num_threads() == 1
    sim = Simulation(s, threads=None)
    assert numba.get_num_threads() == every and sim.nchunk == every
    Simulation(s, threads=0)
    assert numba.get_num_threads() == every
