"""Reading the LAMMPS engine's field dumps back (engines/lammps/fields.py), without LAMMPS: the
multi-frame dump reader, and the second wall contact that LAMMPS's region ``contacts`` array
does not hold, restored from the atom's total force (F = Σ pairs + Σ walls − m g ẑ)."""

from __future__ import annotations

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
