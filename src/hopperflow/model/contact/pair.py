"""The kinematics of one sphere–sphere contact around the contact law, as a portable scalar
function (docs/spec.md §3): the native pair loop, both GPU pair kernels and ``collide`` call it instead
of each writing the normal, the overlap, the effective radius and mass, the contact-point
velocity and the torque lever out again.

For a pair (a, b) whose centres are closer than r_a + r_b (the caller tests d² < (r_a + r_b)²
first, so that the velocities of a pair out of contact are never loaded):

  d = x_a − x_b,  |d| = sqrt(d²)                               centre distance (m)
  n = d / |d|  (computed as d · (1/|d|))                       unit normal from b to a
  δ = (r_a + r_b) − |d|                                        overlap (m)
  R* = r_a r_b / (r_a + r_b),  m* = m_a m_b / (m_a + m_b)      effective radius (m), mass (kg)
  v = v_a − v_b + n × (r_a ω_a + r_b ω_b)                      contact-point velocity of a
                                                               relative to b (m/s)
  (F, F_t, s′, F_n) = contact_force(law, p…, n, δ, R*, m*, v, s, Δt)    the law (laws.py)
  c = n × F_t                                                  torque lever (N):
                                                               τ_a = −r_a c,  τ_b = −r_b c

The force on b is −F (Newton's third law); s is the pair's tangential history as seen from a
(from b it is −s). The callers keep their own bookkeeping: where the reaction goes (spill
buffer, atomics, the negation of the full list's second thread), the history store and the
overlap ratio δ / (2 min(r_a, r_b)) (the native loop computes it after its reaction stores, the
order measured fastest). The operations are those of the native pair loop before this function
existed, in the same order, so the trajectories are bit for bit the same
(``benchmarks/ab_native.py``, both laws).

numba's disk cache of a kernel is keyed on the kernel's own file: after editing this file (or
laws.py) delete the ``__pycache__`` folders of ``engine/native`` before timing or comparing.

Like the law, it compiles for the CPU (``numba.njit``, inlined) and for the GPU
(``numba.cuda.jit(device=True)``): :func:`compile_for` builds it around a given compiled law
(a registered law's own ``scalar`` gets its own copy, see :func:`hopperflow.model.jitspec.retarget`).
"""

from __future__ import annotations

import math

import numba

from .. import jitcache  # noqa: F401  (before any cache=True kernel: the cache notices inlined sources)
from .laws import contact_force


def _pair_kinematics(dx, dy, dz, d2, ra, rb, ma, mb, v, w, a, b):
    """The geometry and relative motion of a touching pair (see the module docstring): from
    d = x_a − x_b (m), d² (m²), the radii (m) and masses (kg), the velocity (m/s) and angular
    velocity (rad/s) arrays and the rows a, b: (nx, ny, nz, δ, R*, m*, vx, vy, vz), the unit
    normal from b to a, the overlap (m), the effective radius (m) and mass (kg) and the
    contact-point velocity of a relative to b (m/s). The preset laws' pair contact below and
    the composed models' pair loop (engines/native/kernels_model.py) share it."""
    rs = ra + rb
    dist = math.sqrt(d2)
    inv = 1.0 / dist
    nx = dx * inv
    ny = dy * inv
    nz = dz * inv
    delta = rs - dist
    r_eff = ra * rb / rs
    m_eff = ma * mb / (ma + mb)
    # contact-point relative velocity: v_a − v_b + n × (r_a ω_a + r_b ω_b)
    wx = ra * w[a, 0] + rb * w[b, 0]
    wy = ra * w[a, 1] + rb * w[b, 1]
    wz = ra * w[a, 2] + rb * w[b, 2]
    vx = v[a, 0] - v[b, 0] + (ny * wz - nz * wy)
    vy = v[a, 1] - v[b, 1] + (nz * wx - nx * wz)
    vz = v[a, 2] - v[b, 2] + (nx * wy - ny * wx)
    return nx, ny, nz, delta, r_eff, m_eff, vx, vy, vz


def _pair_contact(law, pp, dx, dy, dz, d2, ra, rb, ma, mb, v, w, a, b, sx, sy, sz, dt):
    """One touching pair (see the module docstring for the equations and units).

    Arguments: the law id and its packed constants pp (pp[1…6] = p1…p6, pp[7] = μ; pp[0] is
    the id, read once by the caller), d = x_a − x_b (m) and d² = |d|² (m²), the radii (m) and
    masses (kg) of a and b (the caller holds them in registers), the velocity (m/s) and angular
    velocity (rad/s) arrays with the two row indices a and b (read only here, so only for
    touching pairs), the pair's history s as seen from a (m) and Δt (s).
    Precondition: d² < (r_a + r_b)².

    Returns (fx, fy, fz, cx, cy, cz, sx, sy, sz, fn, delta): the force on a (N), the torque
    lever c = n × F_t (N; τ_a = −r_a c, τ_b = −r_b c), the updated history (m), the normal
    force (N) and the overlap δ (m).
    """
    nx, ny, nz, delta, r_eff, m_eff, vx, vy, vz = pair_kinematics(dx, dy, dz, d2, ra, rb, ma, mb, v, w, a, b)
    fx, fy, fz, ftx, fty, ftz, sx, sy, sz, fn = contact_force(
        law,
        pp[1],
        pp[2],
        pp[3],
        pp[4],
        pp[5],
        pp[6],
        pp[7],
        nx,
        ny,
        nz,
        delta,
        r_eff,
        m_eff,
        vx,
        vy,
        vz,
        sx,
        sy,
        sz,
        dt,
    )
    # n × F_t; torques τ_a = −r_a n×F_t, τ_b = −r_b n×F_t
    cx = ny * ftz - nz * fty
    cy = nz * ftx - nx * ftz
    cz = nx * fty - ny * ftx
    return fx, fy, fz, cx, cy, cz, sx, sy, sz, fn, delta


def compile_for(decorator, contact_force_fn=None):
    """:func:`_pair_contact` compiled with ``decorator`` (``numba.njit(...)`` or
    ``numba.cuda.jit(device=True)``), calling ``contact_force_fn`` (a law compiled for the same
    target; default: the native dispatcher :data:`hopperflow.model.contact.laws.contact_force`)."""
    from ..jitspec import retarget

    if contact_force_fn is None:
        contact_force_fn = contact_force
    return retarget(
        _pair_contact, decorator, contact_force=contact_force_fn, pair_kinematics=decorator(_pair_kinematics)
    )


# the flags of contact_force and of the native kernels that inline it
NJIT_FLAGS = dict(cache=True, inline="always", error_model="numpy", fastmath=True)

pair_kinematics = numba.njit(**NJIT_FLAGS)(_pair_kinematics)
pair_contact = numba.njit(**NJIT_FLAGS)(_pair_contact)


def njit_for(contact_force_fn):
    """The CPU copy of :data:`pair_contact` around another compiled law (a registered law's own
    ``scalar``), for :func:`hopperflow.model.jitspec.specialise` to put in place of ``pair_contact``
    in kernels specialised for that law. Compiled in memory (not cached on disk: its source
    and qualified name are the shared function's)."""
    flags = {k: v for k, v in NJIT_FLAGS.items() if k != "cache"}
    return compile_for(numba.njit(**flags), contact_force_fn)
