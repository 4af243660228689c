"""LAMMPS against our contact law, one binary collision at a time (docs/spec.md §3).

The reference is hopperflow's own law (:func:`hopperflow.model.contact.laws.contact_force`) driven by
an integrator that repeats LAMMPS's ``fix nve/sphere`` step exactly (half kick, drift, forces at
the new positions with the half-step velocities, half kick; I = 2/5 m r²). Both sides then solve
the same discrete equations, so the force–time histories must agree to round-off: we require
1e-9 of the peak force (round-off is ~1e-13; any difference in the law — a constant, a
stiffness, the damping form, the Coulomb rescale — shows up at 1e-5 or far more, e.g. the
LAMMPS 2025 wall hertz/history rescale at 0.18 and the granular torque arm at 1e-3).

Two LAMMPS conventions of ``pair granular`` (hertz_mindlin, sphere–sphere only) are mirrored in
the reference and documented in docs/lammps.md: the torque arm is r − δ/2 (not r) and the
stored tangential displacement is rotated onto the new tangent plane *before* the step's slip
is added. ``test_mindlin_pair_conventions_matter`` shows that each is visible at the tolerance.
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

from hopperflow.engines.lammps.collide import lammps_collision  # noqa: E402
from hopperflow.engines.lammps.laws import scenario_law_parameters  # noqa: E402
from hopperflow.model.contact.laws import contact_force  # noqa: E402
from hopperflow.model.materials import sphere_mass  # noqa: E402
from hopperflow.model.scenario import Scenario  # noqa: E402

TOL = 1e-9


def reference_collision(
    s, *, speed, angle_deg, spin, wall, dt, steps, torque_arm_half=False, rotate_history_first=False
):
    """nve/sphere-identical velocity Verlet around our contact law (same set-up as
    :func:`lammps_collision`)."""
    d = s.particles.diameter
    r = 0.5 * d
    m = sphere_mass(d, s.particles.density)
    inertia = 0.4 * m * r * r
    pp, pw = scenario_law_parameters(s)
    p = (pw if wall else pp).pack()
    vn = speed * math.cos(math.radians(angle_deg))
    vt = speed * math.sin(math.radians(angle_deg))
    gap = 1.5 * vn * dt
    if wall:
        x = np.array([[r + gap, 0.0, 0.0]])
        v = np.array([[-vn, 0.0, vt]])
    else:
        x = np.array([[0.0, 0.0, 0.0], [d + gap, 0.0, 0.0]])
        v = np.array([[vn, 0.0, vt], [0.0, 0.0, 0.0]])
    w = np.zeros_like(x)
    w[0, 1] = spin
    hist = np.zeros(3)

    def forces():
        nonlocal hist
        f = np.zeros_like(x)
        tq = np.zeros_like(x)
        if wall:
            n = np.array([1.0, 0.0, 0.0])
            delta, reff, meff = r - x[0, 0], r, m
            vrel = v[0] + np.cross(n, r * w[0])
        else:
            rel = x[0] - x[1]
            dist = np.linalg.norm(rel)
            n = rel / dist
            delta, reff, meff = d - dist, 0.5 * r, 0.5 * m
            vrel = v[0] - v[1] + np.cross(n, r * w[0] + r * w[1])
        if delta <= 0.0:
            hist[:] = 0.0
            return f, tq, 0.0
        if rotate_history_first:
            hm = np.linalg.norm(hist)
            hist = hist - (hist @ n) * n
            hn = np.linalg.norm(hist)
            if hn > 0:
                hist *= hm / hn
        out = contact_force(
            int(p[0]),
            *p[1:7],
            p[7],
            n[0],
            n[1],
            n[2],
            delta,
            reff,
            meff,
            vrel[0],
            vrel[1],
            vrel[2],
            hist[0],
            hist[1],
            hist[2],
            dt,
        )
        F, Ft = np.array(out[:3]), np.array(out[3:6])
        hist = np.array(out[6:9])
        arm = r - 0.5 * delta if (torque_arm_half and not wall) else r
        f[0], tq[0] = F, -arm * np.cross(n, Ft)
        if not wall:
            f[1], tq[1] = -F, -arm * np.cross(n, Ft)
        return f, tq, out[9]

    f, tq, _ = forces()
    fn = []
    for _ in range(steps):
        v += 0.5 * dt * f / m
        x += dt * v
        w += 0.5 * dt * tq / inertia
        f, tq, fnk = forces()
        v += 0.5 * dt * f / m
        w += 0.5 * dt * tq / inertia
        fn.append(fnk)
    return np.array(fn), v[0].copy(), w[0].copy()


CASES = [(0.0, 0.0), (30.0, 0.0), (60.0, 20.0), (80.0, -50.0)]


@pytest.mark.parametrize("law", ["hertz_mindlin", "hertz_history"])
@pytest.mark.parametrize("wall", [False, True], ids=["sphere", "wall"])
@pytest.mark.parametrize("angle,spin", CASES)
def test_force_history_matches_our_law(law, wall, angle, spin):
    s = Scenario.model_validate({"contact": {"law": law}, "material": {"friction": 0.3}})
    L = lammps_collision(s, speed=1.0, angle_deg=angle, spin=spin, wall=wall)
    mirror = law == "hertz_mindlin" and not wall
    fn, v_out, w_out = reference_collision(
        s,
        speed=1.0,
        angle_deg=angle,
        spin=spin,
        wall=wall,
        dt=L["dt"],
        steps=L["steps"],
        torque_arm_half=mirror,
        rotate_history_first=mirror,
    )
    peak = np.abs(fn).max()
    assert peak > 0 and np.count_nonzero(fn) > 50  # a resolved contact
    assert np.abs(L["normal_force"] - fn).max() <= TOL * peak
    assert np.abs(L["v1"][-1] - v_out).max() <= TOL * 1.0
    assert np.abs(L["w1"][-1] - w_out).max() <= TOL * max(1.0, np.abs(w_out).max())


def test_mindlin_pair_conventions_matter():
    """Without mirroring LAMMPS's torque arm the oblique sphere–sphere impact differs at 1e-3:
    the tolerance above is tight enough to see a convention, not only a wrong constant."""
    s = Scenario.model_validate({"contact": {"law": "hertz_mindlin"}, "material": {"friction": 0.3}})
    L = lammps_collision(s, speed=1.0, angle_deg=30.0, spin=0.0)
    _, _, w_out = reference_collision(s, speed=1.0, angle_deg=30.0, spin=0.0, wall=False, dt=L["dt"], steps=L["steps"])
    assert np.abs(L["w1"][-1] - w_out).max() > 1e-4 * np.abs(w_out).max()


def test_restitution_of_hertz_mindlin_is_the_input():
    """coeff_restitution damping with a Hertzian normal force gives the requested e (head-on)."""
    for e in (0.3, 0.7):
        s = Scenario.model_validate({"material": {"restitution": e}})
        L = lammps_collision(s, speed=1.0, wall=True)
        assert L["restitution"] == pytest.approx(e, abs=0.01)
