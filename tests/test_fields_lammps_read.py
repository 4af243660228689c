"""Reading the LAMMPS engine's field dumps back (engines/lammps/fields.py), without LAMMPS: the
multi-frame dump reader, and the second wall contact that LAMMPS's region ``contacts`` array
does not hold, restored from the atom's total force (F = Σ pairs + Σ walls − m g ẑ)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from hopperflow.engines.lammps.fields import _sample_from, frames
from hopperflow.model.materials import GRAVITY
from hopperflow.model.scenario import load_scenario

BASE = ["particles.count=400", "hopper.cylinder_radius=0.5", "hopper.cylinder_height=1.5", "hopper.outlet_diameter=0.5"]


def _frame(step: int, kind: str, cols: str, rows: list[list[float]]) -> str:
    head = f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF {kind}\n{len(rows)}\nITEM: BOX BOUNDS ff ff ff\n"
    head += "-1 1\n-1 1\n-2 2\n" + f"ITEM: {kind} {cols}\n"
    return head + "".join(" ".join(f"{v:.12g}" for v in r) + "\n" for r in rows)


def test_frames_reads_every_frame_including_empty_ones(tmp_path):
    p = tmp_path / "x.dump"
    p.write_text(
        _frame(0, "ENTRIES", "c_a[1] c_a[2]", [[1, 2], [3, 4]])
        + _frame(10, "ENTRIES", "c_a[1] c_a[2]", [])
        + _frame(20, "ENTRIES", "c_a[1] c_a[2]", [[5, 6]])
    )
    got = list(frames(p))
    assert [g[0] for g in got] == [0, 10, 20]
    assert got[0][1] == ["c_a[1]", "c_a[2]"]
    assert got[0][2].shape == (2, 2) and got[1][2].shape == (0, 2) and got[2][2].tolist() == [[5.0, 6.0]]


def _junction_sphere(model):
    """One sphere (radius 0.05 m) just above the cone–pipe junction, overlapping both Segments."""
    pipe = next(e for e in model.elements if e.name == "outlet_pipe")
    r_v, z_v = pipe.r1, pipe.z1  # the vertex
    centre = np.array([[r_v - 0.045, 0.0, z_v + 0.02]])
    return centre, r_v, z_v


@pytest.mark.parametrize("restored", [True, False])
def test_a_lost_second_wall_contact_is_restored_from_the_total_force(restored):
    from hopperflow.engines.lammps.resolved import deck_setup

    model = deck_setup(load_scenario("quick", BASE)).walls
    x, r_v, z_v = _junction_sphere(model)
    m, rad = 5.0, 0.05
    # the reported contact (on the pipe's edge) and the lost one (the cone's), both at the vertex
    c_pt = np.array([r_v, 0.0, z_v])
    f_rep = np.array([-3.0, 0.0, 1.0])
    f_lost = np.array([-4.0, 0.0, 2.0])
    total = f_rep + f_lost + np.array([0.0, 0.0, -m * GRAVITY])  # no pair: F = walls − m g
    wa = np.array([[1.0, 1.0, *f_rep, *c_pt, rad, *total]])  # id, the region's 8 columns, fx fy fz
    pc = np.zeros((0, 8))
    kw = dict(radii=np.array([rad]), masses=np.array([m])) if restored else {}
    c = _sample_from(np.array([1.0]), x, model, pc, wa, ((1, False),), **kw)
    if not restored:  # without the total force: only what LAMMPS's array holds
        assert len(c.wall_i) == 1
        return
    assert len(c.wall_i) == 2
    assert c.wall_f[1] == pytest.approx(f_lost, abs=1e-12)
    assert c.wall_force_total() == pytest.approx(f_rep + f_lost, abs=1e-12)
    names = [model.names[e] for e in c.wall_e]
    assert set(names) == {"outlet_pipe", "cone"}
    # its contact point lies on the cone, on the sphere's azimuth, within the sphere
    assert np.linalg.norm(x[0] - c.wall_c[1]) < rad
    cone = next(e for e in model.elements if e.name == "cone")
    t = np.array([cone.r1 - cone.r0, cone.z1 - cone.z0])
    d = np.array([c.wall_c[1, 0] - cone.r0, c.wall_c[1, 2] - cone.z0])
    assert abs(t[0] * d[1] - t[1] * d[0]) < 1e-12  # on the cone's line


def test_a_sphere_on_one_surface_gets_no_second_contact():
    from hopperflow.engines.lammps.resolved import deck_setup

    model = deck_setup(load_scenario("quick", BASE)).walls
    x = np.array([[0.46, 0.0, 0.8]])  # against the cylinder only
    m, rad = 5.0, 0.05
    f_rep = np.array([-10.0, 0.0, 0.5])
    total = f_rep + np.array([0.0, 0.0, -m * GRAVITY]) + np.array([1.0, 0.0, 0.0])  # an unexplained 1 N
    wa = np.array([[1.0, 1.0, *f_rep, 0.5, 0.0, 0.8, rad, *total]])
    c = _sample_from(
        np.array([1.0]), x, model, np.zeros((0, 8)), wa, ((1, False),), radii=np.array([rad]), masses=np.array([m])
    )
    assert len(c.wall_i) == 1 and model.names[c.wall_e[0]] == "cylinder"


@pytest.mark.parametrize(("interval", "period"), [(None, 10), (0.05, 1), (0.12, 2), (0.5, 10), (2.0, 40)])
def test_the_full_frames_fall_on_the_recorders_sample_rows(interval, period):
    """The deck's full frames (every atom and contact) come at rows 1, 1 + m, 1 + 2m, … of the
    discharge (:func:`sample_period`); the rows at which the native engine's recorder takes its
    field samples (``FieldRecorder.sample``, its own rule, driven row by row) are exactly those.
    m = 10 at the default interval (10 × sample_interval); 0.12 s at 0.05 s rows: every other row
    (t + 0.025 ≥ 0.05 + 0.12 first at t = 0.15)."""
    from hopperflow.engines.lammps.fields import sample_period
    from hopperflow.engines.lammps.resolved import deck_setup
    from hopperflow.measure.fields_run import FieldRecorder

    more = ["output.fields=true", "protocol.run_time=3.0"]
    if interval is not None:
        more.append(f"output.fields_interval={interval}")
    s = deck_setup(load_scenario("quick", BASE + more))
    dt, every = s.dt, s.protocol.reporter("timeseries").every_steps(s.dt)
    run_steps = int(round(3.0 / dt))
    m = sample_period(s, every, dt, run_steps)
    rec = FieldRecorder(s, None)
    rec._windows = lambda t_end: []  # the sampling rule only (no window: nothing accumulated)
    taken = []
    for k in range(1, run_steps // every + 1):
        before = rec.next_t
        rec.sample(SimpleNamespace(time=0.0 + (k * every) * dt))
        if rec.next_t != before:
            taken.append(k)
    assert taken[0] == 1
    if period is not None:
        assert m == period
    assert taken == list(range(1, run_steps // every + 1, m))


def test_the_outlet_slab_gives_the_outlet_pressure_of_the_whole_frame():
    """p_outlet (:func:`hopperflow.measure.fields_run.outlet_pressure`) from only the atoms within
    SLAB largest diameters of the outlet plane and the pairs among them (what the LAMMPS deck
    dumps at a row without a field sample), with the mean diameter of all atoms, equals the value
    from the whole frame: every pair across the plane and every sphere within d/2 of it is in the
    slab (a touching pair is at most d_max apart)."""
    from hopperflow.engines.lammps.fields import SLAB, _pairs
    from hopperflow.engines.lammps.resolved import deck_setup
    from hopperflow.measure.fields_run import outlet_pressure

    s = deck_setup(load_scenario("quick", BASE))
    h = s.hopper
    z_o, R = -h.cone_height, h.outlet_radius
    rng = np.random.default_rng(3)
    n = 600
    d = rng.uniform(0.08, 0.1, n)
    x = np.column_stack([rng.uniform(-R, R, n), rng.uniform(-R, R, n), z_o + rng.uniform(-0.5, 0.5, n)])
    v = rng.normal(0.0, 1.0, (n, 3))
    mass = 3000.0 * np.pi / 6 * d**3
    ids = rng.permutation(np.arange(1, n + 1)).astype(float)  # ids in no order
    # the touching pairs (centres closer than the sum of the radii), forces at random
    dist = np.linalg.norm(x[:, None] - x[None], axis=2)
    a, b = np.nonzero(np.triu(dist < 0.5 * (d[:, None] + d[None]), 1))
    assert len(a) > 50
    pc = np.column_stack([ids[a], ids[b], rng.normal(0.0, 50.0, (len(a), 6))])
    st = SimpleNamespace(x=x, v=v, rad=0.5 * d, mass=mass, alive=np.ones(n, np.uint8))
    i, j, f = _pairs(ids, pc)
    whole = outlet_pressure(st, SimpleNamespace(pair_i=i, pair_j=j, pair_f=f), z_o, R)
    slab = np.abs(x[:, 2] - z_o) <= SLAB * d.max()
    assert 0 < slab.sum() < n
    keep = np.isin(pc[:, 0], ids[slab]) & np.isin(pc[:, 1], ids[slab])
    ss = SimpleNamespace(
        x=x[slab], v=v[slab], rad=0.5 * d[slab], mass=mass[slab], alive=np.ones(int(slab.sum()), np.uint8)
    )
    i, j, f = _pairs(ids[slab], pc[keep])
    part = outlet_pressure(ss, SimpleNamespace(pair_i=i, pair_j=j, pair_f=f), z_o, R, mean_diameter=float(np.mean(d)))
    assert abs(whole) > 0
    assert part == pytest.approx(whole, rel=1e-12)


def test_an_empty_hopper_has_no_outlet_pressure():
    """A row after the hopper emptied: no atom, and LAMMPS prints a mean diameter of 0 (a run with
    ``stop_when_empty`` ends there). p_outlet is 0, not a division by zero."""
    from hopperflow.measure.fields_run import outlet_pressure

    st = SimpleNamespace(
        x=np.zeros((0, 3)), v=np.zeros((0, 3)), rad=np.zeros(0), mass=np.zeros(0), alive=np.zeros(0, np.uint8)
    )
    c = SimpleNamespace(pair_i=np.zeros(0, np.int64), pair_j=np.zeros(0, np.int64), pair_f=np.zeros((0, 3)))
    assert outlet_pressure(st, c, -0.8, 0.35, mean_diameter=0.0) == 0.0


def test_a_step_printed_twice_keeps_its_first_row(tmp_path):
    """``fix print`` prints a step again at the next run's setup (a chunk boundary), after that
    run's force evaluation; the dumps wrote the step once, at its end: the first row is kept. A
    file with its title only has no rows."""
    from hopperflow.engines.lammps.fields import ROW_COLUMNS, _row_sums

    p = tmp_path / "rows.txt"
    p.write_text(f"# {ROW_COLUMNS}\n0 -1.5 10 0.1 400\n298 -2.5 10 0.1 400\n298 -2.25 10 0.1 400\n596 -3 9 0.1 399\n")
    got = _row_sums(p)
    assert sorted(got) == [0, 298, 596]
    assert got[298].tolist() == [-2.5, 10.0, 0.1, 400.0]
    assert got[596][3] == 399
    p.write_text(f"# {ROW_COLUMNS}\n")
    assert _row_sums(p) == {}
