"""rolling = "sds": spring–dashpot–slider on the rolling displacement (Luding 2008; LAMMPS
``rolling sds k_r γ_r μ_r``):

  v_r = R* (ω_i − ω_j) × n                      rolling velocity (m/s)
  s_r ← s_r (rotated onto the tangent plane) + v_r dt          history (m)
  F_r = −k_r s_r − γ_r v_r,  |F_r| ≤ μ_r F_crit (s_r rescaled at the limit)
  τ_i = R* n × F_r,  τ_j = −τ_i                  (N·m)

Rolling on a wall at the limit: |τ| = μ_r R* m g, so a sphere rolling without slip decelerates
at (5/7) μ_r g and stops after 7V²/(10 μ_r g)."""

from __future__ import annotations

import math

import numpy as np

from . import Parameter, SubModel, register_submodel
from .tangential_linear_history import rotate_history

ROLLING_FRICTION = Parameter("rolling_friction", "1", "μ_r: the rolling torque is at most μ_r R* F_n")


def rolling_sds(c0, c1, c2, r_eff, knf, fncrit, nx, ny, nz, wx, wy, wz, h0, h1, h2, dt):
    vx = r_eff * (wy * nz - wz * ny)
    vy = r_eff * (wz * nx - wx * nz)
    vz = r_eff * (wx * ny - wy * nx)
    m0 = h0 * h0 + h1 * h1 + h2 * h2
    sn = h0 * nx + h1 * ny + h2 * nz
    h0 -= sn * nx
    h1 -= sn * ny
    h2 -= sn * nz
    m1 = h0 * h0 + h1 * h1 + h2 * h2
    if m1 > 0.0:
        f = math.sqrt(m0 / m1)
        h0 *= f
        h1 *= f
        h2 *= f
    h0 += vx * dt
    h1 += vy * dt
    h2 += vz * dt
    fx = -(c0 * h0 + c1 * vx)
    fy = -(c0 * h1 + c1 * vy)
    fz = -(c0 * h2 + c1 * vz)
    f2 = fx * fx + fy * fy + fz * fz
    lim = c2 * fncrit
    if f2 > lim * lim:
        r = lim / math.sqrt(f2)
        fx *= r
        fy *= r
        fz *= r
        if c0 > 0.0:
            h0 = -(fx + c1 * vx) / c0
            h1 = -(fy + c1 * vy) / c0
            h2 = -(fz + c1 * vz) / c0
    return r_eff * (ny * fz - nz * fy), r_eff * (nz * fx - nx * fz), r_eff * (nx * fy - ny * fx), h0, h1, h2


def reference(c0, c1, c2, r_eff, knf, fncrit, n, w, h, dt):
    n = np.asarray(n, float)
    r = np.broadcast_to(np.asarray(r_eff, float), (len(n),))[:, None]
    vr = r * np.cross(np.asarray(w, float), n)
    h = rotate_history(h, n)
    h[:, :3] += vr * dt
    f = -(c0 * h[:, :3] + c1 * vr)
    mag = np.linalg.norm(f, axis=1)
    lim = c2 * np.asarray(fncrit, float)
    slide = mag > lim
    f = f * np.where(slide, lim / np.where(mag > 0, mag, 1.0), 1.0)[:, None]
    if c0 > 0:
        h[:, :3] = np.where(slide[:, None], -(f + c1 * vr) / c0, h[:, :3])
    return r * np.cross(n, f), h


SUBMODEL = register_submodel(
    SubModel(
        "rolling",
        "sds",
        "rolling spring–dashpot–slider",
        "F_r = −k_r s_r − γ_r v_r, |F_r| ≤ μ_r F_crit, τ = R* n × F_r",
        (
            Parameter("rolling_stiffness", "N/m", "k_r", strict=True),
            Parameter("rolling_damping", "kg/s", "γ_r", default=0.0),
            ROLLING_FRICTION,
        ),
        lambda v, ctx: (v["rolling_stiffness"], v["rolling_damping"], v["rolling_friction"]),
        rolling_sds,
        reference,
        history=3,
        lammps="rolling sds {rolling_stiffness} {rolling_damping} {rolling_friction}",
    )
)
