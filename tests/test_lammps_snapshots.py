"""The snapshot reporter on the LAMMPS engine (docs/INTERFACES.md): ``output.snapshot_interval`` becomes
dump commands in the deck (fill and discharge, on the native grid from the fill's start), and a
LAMMPS run leaves the native run directory's ``snapshots/`` series (numbered dumps, .vtu files,
``particles.pvd`` with negative times during the fill) from which the movie is made.

Kept tiny: tests/test_snapshots_movie.py's 300-sphere hopper, with a time step that puts the
snapshot interval (0.25 s = 2000 steps) on the time series' rows (0.05 s = 400 steps) so that each
snapshot can be checked against the row of the same time.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from hopperflow.engines.lammps import deck as D
from hopperflow.model.protocol import reporter
from hopperflow.model.scenario import load_scenario

HAS_LAMMPS = importlib.util.find_spec("lammps") is not None
needs_lammps = [
    pytest.mark.lammps,
    pytest.mark.skipif(not HAS_LAMMPS, reason="LAMMPS (lammps[mpi]) not installed"),
]

TINY = [
    "particles.count=300",
    "hopper.cylinder_radius=0.6",
    "hopper.cone_height=0.4",
    "hopper.outlet_diameter=0.5",
    "hopper.outlet_length=0.1",
    "hopper.cylinder_height=1.0",
    "protocol.fill_time=0.6",
    "protocol.run_time=0.9",
    "protocol.timestep=1.25e-4",
    "output.sample_interval=0.05",
    "output.snapshot_interval=0.25",
    "engine.name=lammps",
    "name='lsnap'",
]


def _bed(s, n=60):
    from hopperflow.io.particles import ParticleSet

    rng = np.random.default_rng(3)
    # a loose column of spheres in the cylinder, well apart (spacing 0.15 m > d = 0.1 m)
    g = np.array(
        [(x, y, z) for x in (-0.3, -0.15, 0.0, 0.15, 0.3) for y in (-0.15, 0.0, 0.15) for z in (0.2, 0.4, 0.6, 0.8)]
    )
    g = g + rng.uniform(-0.01, 0.01, g.shape)
    return ParticleSet(g[:n], np.full(len(g[:n]), s.particles.diameter), s.particles.density)


def test_deck_writes_the_snapshot_reporter_as_dumps(tmp_path):
    """With snapshot_interval: a dump every reporter(s, "snapshots").every_steps(dt) steps, the
    fill's (fill.*.dump) undumped at the release and the discharge's (particles.*.dump) kept on
    the fill's grid; in the --deck-only deck, the driven pair and the deck from a bed. Without
    snapshot_interval, no dump at all."""
    s = load_scenario("quick", TINY)
    n = reporter(s, "snapshots").every_steps(1.25e-4)
    assert n == 2000
    cols = "id type x y z vx vy vz omegax omegay omegaz radius diameter mass"
    fill_dump = f"dump snapf all custom {n} snapshots/fill.*.dump {cols}"
    dis_dump = f"dump snapd all custom {n} snapshots/particles.*.dump {cols}"
    info = D.write_deck(s, tmp_path / "sched")
    text = info.path.read_text()
    for needle in (fill_dump, dis_dump, "dump_modify snapd every v_snapnext", "undump snapf", "pad 9", "sort id"):
        assert needle in text, needle
    assert info.snapshot_steps == n
    lines = text.splitlines()
    assert lines.index(fill_dump) < lines.index("undump snapf") < lines.index("reset_timestep 0 time 0.0")
    assert lines.index("reset_timestep 0 time 0.0") < lines.index(dis_dump)
    assert "colname omegax wx colname omegay wy colname omegaz wz" in text  # the native dump's columns
    D.write_deck(s, tmp_path / "driven", fill="driven")
    assert fill_dump in (tmp_path / "driven" / D.SETUP).read_text()
    dis = (tmp_path / "driven" / D.DISCHARGE).read_text()
    assert dis_dump in dis and "undump snapf" in dis and fill_dump not in dis
    bed_text = D.write_deck(s, tmp_path / "bed", bed=_bed(s)).path.read_text()
    assert dis_dump in bed_text and "snapf" not in bed_text and "snapnext" not in bed_text
    off = load_scenario("quick", [o for o in TINY if not o.startswith("output.snapshot_interval")])
    info = D.write_deck(off, tmp_path / "off")
    assert info.snapshot_steps is None
    for t in (info.path.read_text(), D.write_deck(off, tmp_path / "off_bed", bed=_bed(off)).path.read_text()):
        assert "dump snap" not in t and "shell mkdir" not in t and "undump" not in t


@pytest.fixture(scope="module")
def lammps_snap_run(tmp_path_factory):
    from hopperflow.workflows.api import run_scenario

    out = tmp_path_factory.mktemp("lsnap")
    r = run_scenario(load_scenario("quick", TINY + ["output.movie=true"]), out)
    return out, r.summary


@pytest.mark.lammps
@pytest.mark.skipif(not HAS_LAMMPS, reason="LAMMPS (lammps[mpi]) not installed")
def test_lammps_run_writes_the_native_snapshot_series(lammps_snap_run):
    """A LAMMPS run with snapshot_interval: snapshots/particles.<step>.{dump,vtu} and
    particles.pvd as the native engine's: times increasing, −(fill length) at the first (the
    first wave in), negative during the fill, 0.25 s apart on the grid from the fill's start;
    each snapshot's time is a row of the time series (or the fill's) with the same count of
    spheres above the pipe exit; the dumps carry the same time and positions as the .vtu."""
    from hopperflow.io.vtk import read_particles_vtu, read_pvd
    from hopperflow.present.movie import _read_dump
    from hopperflow.workflows.runner import read_timeseries

    out, summary = lammps_snap_run
    d = out / "snapshots"
    entries = read_pvd(d / "particles.pvd")
    assert sorted(f for _, f in entries) == sorted(p.name for p in d.glob("particles.*.vtu"))
    times = np.array([t for t, _ in entries])
    fill_len = summary["engine_info"]["fill_time_s"]
    assert len(times) >= 5 and np.all(np.diff(times) > 0)
    assert times[0] == pytest.approx(-fill_len, abs=1e-9) and times[0] < 0 < times[-1]
    assert np.allclose(np.diff(times), 0.25, atol=1e-9)  # on the grid, across the opening
    steps = [int(f.split(".")[1]) for _, f in entries]
    assert steps == sorted(steps) and steps[0] == 0
    assert not (out / "lammps" / "snapshots").exists()  # LAMMPS's own files moved
    z_exit = load_scenario("quick", TINY).hopper.z_exit
    ts = read_timeseries(out / "timeseries.csv")
    fts = read_timeseries(out / "fill_timeseries.csv")
    for t, f in entries:
        v = read_particles_vtu(d / f)
        td, arr = _read_dump(d / f.replace(".vtu", ".dump"))
        assert td == pytest.approx(t, abs=1e-9)
        assert np.allclose(v["positions"], arr["positions"], rtol=1e-7, atol=1e-9)
        assert len(np.unique(v["id"])) == len(v["id"]) and set(v["id"]) <= set(range(1, 301))
        series = ts if t > 1e-9 else fts
        k = int(np.argmin(np.abs(series["time_s"] - t)))
        assert series["time_s"][k] == pytest.approx(t, abs=1e-6), (t, f)
        above = int(np.sum(v["positions"][:, 2] >= z_exit))
        assert above == series["particles_in_hopper"][k], (t, f)
    last = read_particles_vtu(d / entries[-1][1])
    k = int(np.argmin(np.abs(ts["time_s"] - times[-1])))
    assert int(np.sum(last["positions"][:, 2] >= z_exit)) == ts["particles_in_hopper"][k]


@pytest.mark.lammps
@pytest.mark.skipif(not HAS_LAMMPS, reason="LAMMPS (lammps[mpi]) not installed")
def test_lammps_run_makes_the_movie(lammps_snap_run):
    """output.movie on the LAMMPS engine: movie.gif, one frame per snapshot."""
    from PIL import Image

    from hopperflow.io.vtk import read_pvd

    out, _ = lammps_snap_run
    assert not (out / "movie.gif.error.txt").exists()
    with Image.open(out / "movie.gif") as im:
        assert im.n_frames == len(read_pvd(out / "snapshots" / "particles.pvd"))


@pytest.mark.lammps
@pytest.mark.skipif(not HAS_LAMMPS, reason="LAMMPS (lammps[mpi]) not installed")
def test_lammps_snapshots_from_a_bed_without_dumps(tmp_path):
    """From a bed (the outlet opens at once): snapshots from t = 0 every interval; with
    output.lammps_dump = false only the .vtu series stays (no dump in snapshots/ or lammps/)."""
    from hopperflow.engines import lammps
    from hopperflow.io.vtk import read_particles_vtu, read_pvd

    s = load_scenario(
        "quick", TINY + ["protocol.run_time=0.3", "output.snapshot_interval=0.1", "output.lammps_dump=false"]
    )
    o = lammps.run(s, tmp_path, bed=_bed(s))
    d = tmp_path / "snapshots"
    entries = read_pvd(d / "particles.pvd")
    assert [round(t, 9) for t, _ in entries] == [0.0, 0.1, 0.2, 0.3]
    assert o.info["snapshots"] == 4
    assert not list(tmp_path.rglob("particles.*.dump")) and not list(tmp_path.rglob("fill.*.dump"))
    assert not (tmp_path / "lammps" / "snapshots").exists()
    assert len(read_particles_vtu(d / entries[0][1])["id"]) == 60
    assert len(read_particles_vtu(d / entries[-1][1])["id"]) == len(o.final)


@pytest.mark.lammps
@pytest.mark.skipif(not HAS_LAMMPS, reason="LAMMPS (lammps[mpi]) not installed")
def test_deck_only_fill_on_the_grid_keeps_the_opening_once(tmp_path):
    """The --deck-only deck (``lmp -in in.hopper``, scheduled fill) with the snapshot interval one
    time-series row: the fill ends on the grid, so its last dump is the opening (t = 0) and the
    discharge's dump, kept on the fill's grid, does not write it again; the series is evenly spaced
    from −(fill length) through 0."""
    from hopperflow.engines import lammps

    ov = ["protocol.fill_time=0.2", "protocol.max_fill_time=0.4", "protocol.run_time=0.2"]
    s = load_scenario("quick", TINY + ov + ["output.snapshot_interval=0.05", "output.vtk=false"])
    o = lammps.run(s, tmp_path, fill="scheduled")
    fill_len = o.info["fill_time_s"]
    d = tmp_path / "snapshots"
    dumps = sorted(d.glob("particles.*.dump"))
    assert not list(d.glob("*.vtu")) and not (d / "particles.pvd").exists()
    from hopperflow.present.movie import snapshot_frames

    times = np.array([t for t, _ in snapshot_frames(tmp_path)])
    assert [p.name for _, p in snapshot_frames(tmp_path)] == [p.name for p in dumps]
    assert times[0] == pytest.approx(-fill_len, abs=1e-9)
    assert np.allclose(np.diff(times), 0.05, atol=1e-9) and times[-1] == pytest.approx(0.2, abs=1e-9)
    assert int(np.sum(np.abs(times) < 1e-9)) == 1
    assert len(times) == int(round((fill_len + 0.2) / 0.05)) + 1


def test_one_dump_reader_for_both_column_namings(tmp_path):
    """io.particles.read_lammps_dump reads the native dump (wx wy wz) and LAMMPS's own
    (omegax …), sorted by id, with header time and step; a dump without a needed column is a
    ParticleFileError naming the file and the column."""
    from hopperflow.io.particles import ParticleFileError, ParticleSet, read_lammps_dump, write_lammps_dump
    from hopperflow.model.geometry import box_bounds

    s = load_scenario("quick", TINY)
    p = ParticleSet(np.array([[0.0, 0.0, 0.5], [0.1, 0.2, 0.3]]), [0.1, 0.12], 2500.0, [[1, 2, 3], [4, 5, 6]])
    p.omegas[:] = [[7, 8, 9], [10, 11, 12]]
    write_lammps_dump(tmp_path / "n.dump", p, box_bounds(s.hopper), timestep=42, time=-0.5)
    d = read_lammps_dump(tmp_path / "n.dump")
    assert (d.timestep, d.time, list(d.ids)) == (42, -0.5, [1, 2])
    assert np.allclose(d.particles.omegas, p.omegas) and np.allclose(d.particles.densities, 2500.0)
    text = (tmp_path / "n.dump").read_text().replace("wx wy wz", "omegax omegay omegaz").splitlines()
    k = next(i for i, ln in enumerate(text) if ln.startswith("ITEM: ATOMS"))
    (tmp_path / "l.dump").write_text("\n".join(text[: k + 1] + text[k + 2 :] + text[k + 1 : k + 2]) + "\n")
    d2 = read_lammps_dump(tmp_path / "l.dump")  # rows out of id order, LAMMPS's column names
    assert list(d2.ids) == [1, 2] and np.allclose(d2.particles.positions, p.positions)
    assert np.allclose(d2.particles.omegas, p.omegas)
    (tmp_path / "bad.dump").write_text("ITEM: ATOMS id x y z\n1 0 0 0\n")
    with pytest.raises(ParticleFileError, match=r"bad\.dump.*diameter"):
        read_lammps_dump(tmp_path / "bad.dump")
