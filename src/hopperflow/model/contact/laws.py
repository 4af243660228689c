"""Contact force laws as portable scalar functions (docs/spec.md §3).

Each function takes and returns scalars only (no arrays, no Python objects), so the same source
compiles with ``numba.njit`` for the CPU engine and with ``numba.cuda.jit(device=True)`` for the
GPU engine (:func:`compile_for`). NumPy twins for the tests live in :mod:`.reference`.

Conventions, for a contact between body i and body j (a wall is j with infinite mass/radius):
  n = (x_i − x_j)/|x_i − x_j|  unit normal pointing from j to i (for walls: from the wall)
  delta                        overlap r_i + r_j − |x_i − x_j| > 0 (m)
  r_eff, m_eff                 effective radius (m) and mass (kg); for a wall r_i and m_i
  (vx, vy, vz)                 velocity of i's contact point relative to j's (m/s):
                               v_i − v_j + n × (r_i ω_i + r_j ω_j)
  (sx, sy, sz)                 stored tangential displacement of the contact (m), the history
Returned: the force on i (N) — normal plus tangential — the tangential part alone (for the
torques: τ_i = −r_i n × F_t, τ_j = −r_j n × F_t), and the updated history.

Law parameters arrive packed as (p1, …, p6, mu) — see materials.LawParameters.pack.
"""

from __future__ import annotations

import math

import numba

from .. import jitcache  # noqa: F401  (before any cache=True kernel: the cache notices inlined sources)

LAW_HERTZ_HISTORY = 0
LAW_HERTZ_MINDLIN = 1
_SQRT_5_6 = math.sqrt(5.0 / 6.0)


def _contact_force(law, p1, p2, p3, p4, p5, p6, mu, nx, ny, nz, delta, r_eff, m_eff, vx, vy, vz, sx, sy, sz, dt):
    """Force on i from one contact, for either law (see module docstring for arguments).

    hertz_history (LAMMPS gran/hertz/history, dampflag 1), p = (kn, kt, γn, γt, −, −):
        a = sqrt(δ R*);  F_n = a (k_n δ − m* γ_n v_n)
        F_t = −a (k_t s + m* γ_t v_t),  |F_t| ≤ μ |F_n|  (s rescaled at the limit)
        s ← s + v_t dt, then projected on the tangent plane.
    hertz_mindlin (Hertz–Mindlin no-slip), p = (E*, G*, β, −, sqrt(2E*), sqrt(8G*)):
        a = sqrt(δ R*);  S_n = 2 E* a;  S_t = 8 G* a
        F_n = (4/3) E* a δ + 2 sqrt(5/6) β sqrt(S_n m*) v_n
        F_t = −S_t s + 2 sqrt(5/6) β sqrt(S_t m*) v_t,  |F_t| ≤ μ |F_n|
        s ← s + v_t dt, then rotated onto the tangent plane keeping |s|.
    Square roots are kept to the minimum (the hot loop is latency bound): the Coulomb test
    compares squares, and sqrt(S m*) = sqrt(2E* or 8G*) · sqrt(a m*) with the constants packed.
    """
    vn = vx * nx + vy * ny + vz * nz
    vtx = vx - vn * nx
    vty = vy - vn * ny
    vtz = vz - vn * nz
    a = math.sqrt(delta * r_eff)
    # history: add this step's tangential slip, then remove the normal component
    sx += vtx * dt
    sy += vty * dt
    sz += vtz * dt
    shr2 = sx * sx + sy * sy + sz * sz
    sn = sx * nx + sy * ny + sz * nz
    sx -= sn * nx
    sy -= sn * ny
    sz -= sn * nz
    if law == LAW_HERTZ_HISTORY:
        fn = a * (p1 * delta - m_eff * p3 * vn)
        kt = a * p2
        ct = a * m_eff * p4
    else:
        s2 = sx * sx + sy * sy + sz * sz
        if s2 > 0.0 and sn != 0.0:
            # keep |s| as it was before the projection (frame rotation, not loss)
            f = math.sqrt(shr2 / s2)
            sx *= f
            sy *= f
            sz *= f
        root = math.sqrt(a * m_eff)
        fn = 4.0 / 3.0 * p1 * a * delta + 2.0 * _SQRT_5_6 * p3 * p5 * root * vn
        kt = 8.0 * p2 * a
        ct = -2.0 * _SQRT_5_6 * p3 * p6 * root
    ftx = -(kt * sx + ct * vtx)
    fty = -(kt * sy + ct * vty)
    ftz = -(kt * sz + ct * vtz)
    ft2 = ftx * ftx + fty * fty + ftz * ftz
    flim = mu * abs(fn)
    if ft2 > flim * flim:
        if shr2 > 0.0 and kt > 0.0:
            ratio = flim / math.sqrt(ft2)
            # the spring is stretched no further than the Coulomb limit allows (LAMMPS rescale)
            c = ct / kt
            sx = ratio * (sx + c * vtx) - c * vtx
            sy = ratio * (sy + c * vty) - c * vty
            sz = ratio * (sz + c * vtz) - c * vtz
            ftx *= ratio
            fty *= ratio
            ftz *= ratio
        else:
            ftx = 0.0
            fty = 0.0
            ftz = 0.0
    return (fn * nx + ftx, fn * ny + fty, fn * nz + ftz, ftx, fty, ftz, sx, sy, sz, fn)


def compile_for(decorator):
    """Compile the law with ``decorator`` (``numba.njit(...)`` or ``numba.cuda.jit(device=True)``)."""
    return decorator(_contact_force)


contact_force = numba.njit(cache=True, inline="always", error_model="numpy", fastmath=True)(_contact_force)
