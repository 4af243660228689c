"""Binary VTK XML snapshots, the .pvd series, walls.stl, and the movie, from one tiny native run."""

import json
import re

import meshio
import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from hopperflow.cli import app
from hopperflow.io.particles import ParticleSet
from hopperflow.io.vtk import SnapshotSeries, read_particles_vtu, read_pvd, wall_surface
from hopperflow.model.scenario import load_scenario
from hopperflow.present.movie import _read_dump, snapshot_frames
from hopperflow.workflows.api import run_scenario

TINY = [
    "particles.count=300",
    "hopper.cylinder_radius=0.6",
    "hopper.cone_height=0.4",
    "hopper.outlet_diameter=0.5",
    "hopper.outlet_length=0.1",
    "hopper.cylinder_height=1.0",
    "protocol.fill_time=0.6",
    "protocol.run_time=0.9",
    "output.sample_interval=0.05",
    "output.snapshot_interval=0.25",
    "output.movie=true",
    "engine.threads=1",
    "name='snap'",
]


@pytest.fixture(scope="module")
def snap_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("snap")
    run_scenario(load_scenario("quick", TINY), out)
    return out


def test_pvd_lists_every_snapshot_with_its_time(snap_run):
    d = snap_run / "snapshots"
    entries = read_pvd(d / "particles.pvd")
    vtus = sorted(p.name for p in d.glob("*.vtu"))
    assert sorted(f for _, f in entries) == vtus and len(vtus) >= 5
    times = [t for t, _ in entries]
    # the first snapshot at the start of the fill: t = −(fill length), which is longer than the
    # nominal 0.6 s when the fill is extended until the bed settles (its snapshots end at 0)
    fill_s = json.loads((snap_run / "summary.json").read_text())["fill_time_s"]
    assert times == sorted(times) and times[0] == pytest.approx(-fill_s, abs=1e-6) and times[-1] > 0
    for t, f in entries:  # the dump of the same step holds the same time and positions
        dump = d / f.replace(".vtu", ".dump")
        td, arr = _read_dump(dump)
        assert td == pytest.approx(t, rel=1e-9, abs=1e-12)
        v = read_particles_vtu(d / f)
        assert np.allclose(v["positions"], arr["positions"], rtol=1e-8, atol=1e-12)
        assert np.allclose(v["diameter"], arr["diameter"], rtol=1e-6)
        assert set(v) >= {"diameter", "velocity", "speed", "angular_velocity", "id"}


def test_ids_are_stable_across_snapshots(snap_run):
    """The same sphere keeps its id: its position changes little between two close snapshots
    during the discharge, whatever the engine's memory order."""
    ent = read_pvd(snap_run / "snapshots" / "particles.pvd")
    first = read_particles_vtu(snap_run / "snapshots" / ent[0][1])
    last = read_particles_vtu(snap_run / "snapshots" / ent[-1][1])
    assert len(np.unique(first["id"])) == len(first["id"])
    assert set(last["id"]) <= set(range(1, 301))
    a, b = read_particles_vtu(snap_run / "snapshots" / ent[-2][1]), last
    common, ia, ib = np.intersect1d(a["id"], b["id"], return_indices=True)
    assert len(common) > 0
    step = np.linalg.norm(a["positions"][ia] - b["positions"][ib], axis=1)
    # a sphere cannot travel a metre in 0.25 s at these speeds: matched ids are the same spheres
    assert np.median(step) < 0.5


def test_walls_and_final_state_files(snap_run):
    m = meshio.read(snap_run / "walls.stl")
    pts, tris = wall_surface(load_scenario("quick", TINY).hopper)
    assert len(m.cells_dict["triangle"]) == len(tris)
    r = np.hypot(m.points[:, 0], m.points[:, 1])
    assert r.max() == pytest.approx(0.6, rel=1e-5) and r.min() == pytest.approx(0.25, rel=1e-5)
    for f in ("bed.vtu", "particles_final.vtu"):
        assert len(meshio.read(snap_run / f).points) >= 0


def test_movie_has_one_frame_per_snapshot(snap_run):
    n = len(snapshot_frames(snap_run))
    assert (snap_run / "movie.gif").is_file()  # output.movie = true
    assert Image.open(snap_run / "movie.gif").n_frames == n
    r = CliRunner().invoke(app, ["movie", str(snap_run), "--max-frames", "3", "-o", str(snap_run / "m3.gif")])
    assert r.exit_code == 0, r.output
    assert Image.open(snap_run / "m3.gif").n_frames == 3


def test_movie_without_snapshots_is_a_clear_error(tmp_path):
    (tmp_path / "scenario.toml").write_text(load_scenario("quick").to_toml())
    r = CliRunner().invoke(app, ["movie", str(tmp_path)])
    assert r.exit_code == 2 and "no snapshots" in r.output and "snapshot_interval" in r.output


def test_series_replaces_a_rewritten_snapshot(tmp_path):
    """After a resume the same step is written again: one entry, not two."""
    p = ParticleSet(np.random.default_rng(0).uniform(size=(10, 3)), np.full(10, 0.1), np.full(10, 3000.0))
    s = SnapshotSeries(tmp_path)
    s.add(5, 0.5, p)
    s.add(3, 0.3, p)
    s.add(5, 0.5, p)
    assert [f for _, f in read_pvd(tmp_path / "particles.pvd")] == [
        "particles.000000003.vtu",
        "particles.000000005.vtu",
    ]
    assert re.search(r'timestep="0.3"', (tmp_path / "particles.pvd").read_text())
    assert np.array_equal(read_particles_vtu(tmp_path / "particles.000000003.vtu")["positions"], p.positions)
