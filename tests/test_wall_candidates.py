"""Wall candidate masks (docs/physics.md): no wall contact can start between two list builds with an
element that is not in the particle's mask, at every junction of the hopper profile and over
a real fill and discharge."""

import math

import numpy as np
import pytest

from hopperflow.engines.native import kernels as K
from hopperflow.engines.native.simulation import SKIN_FRACTION, Simulation, law_constants
from hopperflow.model.geometry import W_ACTIVE, build_walls
from hopperflow.model.scenario import load_scenario


def _profile_path(h, d, ds):
    """Points (ρ, z) along the inner offset, at distance d, of the closed profile of the hopper
    (top cover → cylinder → cone → outlet edge → pipe → bottom cap), with every junction: a
    concave corner becomes the intersection of the two offset lines, a convex one an arc about
    the vertex. Returns a list of (name, points (M, 2)) windows, one per junction, each crossing
    the junction from one side to the other."""
    R, H, Hc, ro, ze = h.cylinder_radius, h.cylinder_height, h.cone_height, h.outlet_radius, h.z_exit
    prof = [(0.0, H), (R, H), (R, 0.0), (ro, -Hc), (ro, ze), (0.0, ze)]
    names = ["top_cover/cylinder", "cylinder/cone", "cone/outlet_edge/pipe", "pipe/bottom_cap"]
    span = 6.0 * d  # path length on each side of a junction
    out = []
    for k in range(1, len(prof) - 1):
        V = np.array(prof[k])
        t1 = np.array(prof[k]) - np.array(prof[k - 1])
        t1 /= np.linalg.norm(t1)
        t2 = np.array(prof[k + 1]) - np.array(prof[k])
        t2 /= np.linalg.norm(t2)
        n1, n2 = np.array([t1[1], -t1[0]]), np.array([t2[1], -t2[0]])  # inward normals
        cross = t1[0] * t2[1] - t1[1] * t2[0]
        s = np.arange(-span, 0.0, ds)[:, None]
        e = np.arange(ds, span, ds)[:, None]
        if cross < 0:  # concave: offset lines meet at C
            C = V + d * (n1 + n2) / (1.0 + n1 @ n2)
            pts = np.vstack([C + s * t1, C[None, :], C + e * t2])
        else:  # convex: arc of radius d about the vertex
            a1 = math.atan2(n1[1], n1[0])
            a2 = a1 + math.atan2(n1[0] * n2[1] - n1[1] * n2[0], n1 @ n2)  # the short way round
            na = max(2, int(abs(a2 - a1) * d / ds))
            a = (a1 + (np.arange(na) + 0.5) / na * (a2 - a1))[:, None]  # not on a face boundary
            arc = V + d * np.hstack([np.cos(a), np.sin(a)])
            pts = np.vstack([V + d * n1 + s * t1, arc, V + d * n2 + e * t2])
        out.append((names[k - 1], pts))
    # free lower end of the pipe, cap open: down the pipe and around the exit edge
    V = np.array([ro, ze])
    s = np.arange(-span, 0.0, ds)[:, None]
    na = max(2, int(0.5 * math.pi * d / ds))
    a = (math.pi + (np.arange(na) + 0.5) / na * 0.5 * math.pi)[:, None]
    pts = np.vstack([V + np.array([-d, 0.0]) + s * np.array([0.0, -1.0]), V + d * np.hstack([np.cos(a), np.sin(a)])])
    out.append(("pipe/pipe_exit_edge (cap open)", pts))
    return out


def _wall_force(walls, mask, xyz, r, pw, dt):
    x = np.array([xyz], float)
    zero = np.zeros((1, 3))
    whist = np.zeros((1, walls.shape[0], 3))
    fx, fy, fz, *_ = K._wall_forces(
        0, x, zero, zero, np.array([r]), np.array([1.0]), walls, np.array([mask], np.int64), whist, pw, dt
    )
    return np.array([fx, fy, fz])


@pytest.mark.parametrize("law", ["hertz_mindlin", "hertz_history"])
def test_wall_force_is_continuous_across_every_junction_without_a_rebuild(law):
    """A sphere (overlap 15 % of its radius) carried along the wall through every junction of
    the paper hopper, its candidate mask built once and kept while it moves up to skin/2 (the
    engine rebuilds after that), feels the same wall force as with every element a candidate;
    and that force is continuous along the path."""
    s = load_scenario("paper", [f"contact.law='{law}'"])
    h = s.hopper
    r = 0.5 * s.particles.diameter
    skin = SKIN_FRACTION * s.particles.diameter
    _, pw = law_constants(s)
    ws = build_walls(h)
    ds = 2e-4
    all_mask = (1 << ws.elements.shape[0]) - 1
    for name, pts in _profile_path(h, r - 0.15 * r, ds):
        walls = ws.elements.copy()
        if "cap open" in name:
            walls[ws.cap_index, W_ACTIVE] = 0.0
        xyz = np.column_stack([pts[:, 0], np.zeros(len(pts)), pts[:, 1]])
        full = np.array([_wall_force(walls, all_mask, p, r, pw, 1e-6) for p in xyz])
        fmag = np.linalg.norm(full, axis=1)
        assert fmag.min() > 0.0, name  # always touching the wall
        jumps = np.linalg.norm(np.diff(full, axis=0), axis=1)
        assert jumps.max() < 0.05 * fmag.max(), name  # continuous along the path
        for k0 in range(0, len(xyz), 5):  # a build at every 5th point of the path
            x0 = xyz[k0][None, :]
            wmask = np.zeros(1, np.int64)
            K.wall_candidates(
                x0, np.array([r]), np.ones(1, np.uint8), walls, skin, wmask, np.zeros((1, walls.shape[0], 3))
            )
            near = np.nonzero(np.linalg.norm(xyz - x0, axis=1) <= 0.5 * skin)[0]
            for k in near:
                f = _wall_force(walls, int(wmask[0]), xyz[k], r, pw, 1e-6)
                np.testing.assert_allclose(
                    f, full[k], rtol=1e-12, atol=0.0, err_msg=f"{name}: built at {xyz[k0]}, sphere at {xyz[k]}"
                )


def test_no_wall_contact_is_missed_over_a_fill_and_discharge(tmp_path, monkeypatch):
    """A small fill and discharge (the engine's own protocol), stepped 4 steps at a time: after
    those force evaluations no sphere overlaps an active element outside its candidate mask (a
    wall contact lasts tens of steps, so a missed one is seen; on the code before docs/physics.md
    this counted hundreds)."""
    from hopperflow.workflows.api import run_scenario

    s = load_scenario(
        "quick",
        [
            "particles.count=300",
            "hopper.cylinder_radius=0.5",
            "hopper.cone_height=0.35",
            "hopper.outlet_diameter=0.45",
            "hopper.outlet_length=0.1",
            "hopper.cylinder_height=0.8",
            "protocol.fill_time=0.6",
            "protocol.run_time=0.5",
            "output.sample_interval=0.05",
            "name='missed'",
        ],
    )
    counts = {"missed": 0, "checks": 0}
    orig = Simulation.advance

    def stepwise(self, nsteps):
        while nsteps > 0:
            k = min(nsteps, 4)
            orig(self, k)  # bit-identical to one call of nsteps (the drift of a step is split off)
            nsteps -= k
            if self.n:
                counts["missed"] += int(K.missed_wall_contacts(self.x, self.rad, self.alive, self.walls, self.wmask))
            counts["checks"] += 1

    monkeypatch.setattr(Simulation, "advance", stepwise)
    res = run_scenario(s, tmp_path)
    assert counts["checks"] > 1000
    assert res.summary["particles_inserted"] > 250
    assert res.summary["discharged_mass_kg"] > 0
    assert counts["missed"] == 0
