"""Neighbour lists against brute force, history carried through rebuilds and re-sorts, wall
distances against direct geometry."""

import math

import numpy as np
import pytest

from hopperflow.engines.native import kernels as K
from hopperflow.engines.native.simulation import Simulation
from hopperflow.io.particles import ParticleSet
from hopperflow.model.geometry import build_walls, wall_radius_at
from hopperflow.model.scenario import load_scenario


def _random_gas(n=1500, seed=1, poly=False):
    s = load_scenario("quick")
    rng = np.random.default_rng(seed)
    sim = Simulation(s)
    # random (overlapping allowed) positions inside the cylinder
    r = rng.uniform(0, 0.9, n) ** 0.5
    phi = rng.uniform(0, 2 * np.pi, n)
    x = np.column_stack([r * np.cos(phi), r * np.sin(phi), rng.uniform(-1.0, 1.9, n)])
    d = rng.uniform(0.06, 0.1, n) if poly else np.full(n, 0.1)
    sim.add_particles(ParticleSet(x, d, 3000.0))
    return sim


def _pairs(off, nbr):
    i = np.repeat(np.arange(len(off) - 1), np.diff(off))
    return set(zip(i.tolist(), nbr[: len(i)].tolist()))


@pytest.mark.parametrize("poly", [False, True])
def test_neighbour_list_equals_brute_force(poly):
    sim = _random_gas(poly=poly)
    x, r = sim.x, sim.rad
    d = np.linalg.norm(x[:, None] - x[None, :], axis=2)
    cut = r[:, None] + r[None, :] + sim.skin
    i, j = np.nonzero(np.triu(d < cut, 1))
    assert _pairs(sim.off, sim.nbr) == set(zip(i.tolist(), j.tolist()))
    assert len(i) > 100


def test_history_survives_rebuild_and_resort():
    sim = _random_gas()
    k = sim.off[-1]
    rng = np.random.default_rng(2)
    sim.hist[:k] = rng.normal(size=(k, 3))
    ii = np.repeat(np.arange(sim.n), np.diff(sim.off))
    ids = np.arange(sim.n)  # follow particle identity through the permutation
    before = {(ids[a], ids[b]): sim.hist[q].copy() for q, (a, b) in enumerate(zip(ii, sim.nbr[:k]))}
    # a permutation that reverses the order: every pair flips its owner and its sign
    perm = np.arange(sim.n)[::-1].copy()
    new_x = sim.x[perm].copy()
    off, nbr = K.build_neighbors(new_x, sim.rad[perm], sim.alive[perm], sim.skin, sim.box_lo, sim.inv_cell, sim.dims)
    hist = K.transfer_history(off, nbr, sim.off, sim.nbr, sim.hist, perm)
    ii2 = np.repeat(np.arange(sim.n), np.diff(off))
    checked = 0
    for q, (a, b) in enumerate(zip(ii2, nbr[: off[-1]])):
        oa, ob = perm[a], perm[b]
        key, sign = ((oa, ob), 1.0) if oa < ob else ((ob, oa), -1.0)
        np.testing.assert_array_equal(hist[q], sign * before[key])
        checked += 1
    assert checked == len(before)


def test_wall_gap_matches_direct_geometry():
    s = load_scenario("paper")
    h = s.hopper
    walls = build_walls(h).elements
    rng = np.random.default_rng(5)
    r = 0.05
    for _ in range(400):
        z = rng.uniform(h.z_exit + 0.2, h.cylinder_height - 0.2)
        rw = wall_radius_at(h, z)
        rho = rng.uniform(0, rw)
        phi = rng.uniform(0, 2 * math.pi)
        x, y = rho * math.cos(phi), rho * math.sin(phi)
        gaps = []
        for e in range(walls.shape[0]):
            ok, gap, nx, ny, nz = K.wall_gap(walls, e, x, y, z, r)
            if ok:
                gaps.append(gap)
                assert math.isclose(nx * nx + ny * ny + nz * nz, 1.0, rel_tol=1e-12)
        # direct: distance from (rho, z) to the wall profile polyline, by dense sampling
        prof = np.array(
            [
                [0.0, h.z_exit],
                [h.outlet_radius, h.z_exit],
                [h.outlet_radius, -h.cone_height],
                [h.cylinder_radius, 0.0],
                [h.cylinder_radius, h.cylinder_height],
                [0.0, h.cylinder_height],
            ]
        )  # bottom cap, pipe, cone, cylinder, top cover
        tt = np.linspace(0, 1, 20001)[:, None]
        pts = np.vstack([prof[k] + tt * (prof[k + 1] - prof[k]) for k in range(len(prof) - 1)])
        dist = np.min(np.hypot(pts[:, 0] - rho, pts[:, 1] - z))
        assert min(gaps) == pytest.approx(dist - r, abs=1e-3)


def test_outlet_edge_rim_contact():
    """A sphere just inside the sharp outlet edge touches the rim, not the cone or the pipe."""
    s = load_scenario("paper")
    ws = build_walls(s.hopper)
    e_rim = ws.names.index("outlet_edge")
    # edge at (0.5, −6); a sphere centred 0.04 m from it, in the wedge between the normals
    ang = math.radians(60)
    x, z = 0.5 - 0.04 * math.sin(ang), -6.0 + 0.04 * math.cos(ang)
    hits = [
        e
        for e in range(ws.elements.shape[0])
        if K.wall_gap(ws.elements, e, x, 0.0, z, 0.05)[0] and K.wall_gap(ws.elements, e, x, 0.0, z, 0.05)[1] < 0
    ]
    assert hits == [e_rim]
    ok, gap, nx, ny, nz = K.wall_gap(ws.elements, e_rim, x, 0.0, z, 0.05)
    assert gap == pytest.approx(-0.01)


def _forces_with_chunks(sim, nchunk, hist, v, w):
    """One pair + completion pass with the list split into ``nchunk`` chunks: (f, tq, hist,
    fbuf, tbuf) after it."""
    n = sim.n
    f, tq = np.zeros((n, 3)), np.zeros((n, 3))
    fbuf, tbuf = np.zeros((nchunk, n, 3)), np.zeros((nchunk, n, 3))
    spill_hi = np.zeros(nchunk, np.int64)
    chunks = K.balance_chunks(sim.off, nchunk)
    h = hist.copy()
    v, w = v.copy(), w.copy()
    K.compute_pair_forces(
        sim.x,
        v,
        w,
        f,
        tq,
        sim.rad,
        sim.mass,
        sim.off,
        sim.nbr,
        h,
        chunks,
        fbuf,
        tbuf,
        spill_hi,
        sim.pp,
        sim.dt,
        np.zeros(nchunk),
    )
    K.finish_forces(
        sim.x,
        v,
        w,
        f,
        tq,
        sim.rad,
        sim.mass,
        sim.inv_inertia,
        sim.alive,
        sim.walls,
        sim.wmask,
        sim.whist.copy(),
        fbuf,
        tbuf,
        spill_hi,
        chunks,
        sim.pw,
        sim.gvec,
        sim.dt,
        np.zeros(n),
        False,
        sim.x0,
        0.5 * sim.skin,
    )
    return f, tq, h, fbuf, tbuf


def test_forces_do_not_depend_on_the_chunking():
    """Chunk c accumulates its own particles in place and spills the reactions on later ones;
    any number of chunks must give the same forces, torques and histories (to round-off), and
    leave the spill buffers clean."""
    sim = _random_gas(poly=True)
    rng = np.random.default_rng(3)
    v, w = rng.normal(size=(sim.n, 3)), rng.normal(scale=10.0, size=(sim.n, 3))
    hist = rng.normal(scale=1e-4, size=sim.hist.shape)
    f1, t1, h1, _, _ = _forces_with_chunks(sim, 1, hist, v, w)
    assert np.abs(f1).max() > 0 and np.abs(t1).max() > 0
    for nchunk in (2, 5, 13):
        f, t, h, fbuf, tbuf = _forces_with_chunks(sim, nchunk, hist, v, w)
        np.testing.assert_allclose(f, f1, rtol=0, atol=1e-11 * np.abs(f1).max())
        np.testing.assert_allclose(t, t1, rtol=0, atol=1e-11 * np.abs(t1).max())
        np.testing.assert_array_equal(h, h1)
        assert not fbuf.any() and not tbuf.any()
