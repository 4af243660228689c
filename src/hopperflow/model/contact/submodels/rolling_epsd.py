"""rolling = "epsd": the elastic–plastic spring–dashpot of Ai et al. (2011) as LIGGGHTS's
``rolling_model epsd`` has it — a torque spring on the relative rotation, capped:

  k_r = 2.25 k_nf μ_r² R*²                 rolling stiffness (N·m/rad), k_nf = F_ne/δ
  ω_t = (ω_i − ω_j) − ((ω_i − ω_j)·n) n     relative rolling rotation rate (rad/s)
  M ← M (rotated onto the tangent plane) − k_r ω_t dt,  |M| ≤ μ_r R* F_crit     history (N·m)
  τ_i = M − γ_r ω_t (the dashpot only while the spring holds), τ_j = −τ_i

A sphere on an incline of angle θ stays put for tan θ < μ_r and rolls for tan θ > μ_r. LAMMPS
has no epsd (refused on ``--engine lammps``)."""

from __future__ import annotations

import math

import numpy as np

from . import Parameter, SubModel, register_submodel
from .rolling_sds import ROLLING_FRICTION
from .tangential_linear_history import rotate_history


def rolling_epsd(c0, c1, c2, r_eff, knf, fncrit, nx, ny, nz, wx, wy, wz, h0, h1, h2, dt):
    wn = wx * nx + wy * ny + wz * nz
    tx = wx - wn * nx
    ty = wy - wn * ny
    tz = wz - wn * nz
    kr = 2.25 * knf * c0 * c0 * r_eff * r_eff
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
    h0 -= kr * tx * dt
    h1 -= kr * ty * dt
    h2 -= kr * tz * dt
    m2 = h0 * h0 + h1 * h1 + h2 * h2
    lim = c0 * r_eff * fncrit
    if m2 > lim * lim:
        r = lim / math.sqrt(m2)
        return h0 * r, h1 * r, h2 * r, h0 * r, h1 * r, h2 * r
    return h0 - c1 * tx, h1 - c1 * ty, h2 - c1 * tz, h0, h1, h2


def reference(c0, c1, c2, r_eff, knf, fncrit, n, w, h, dt):
    n = np.asarray(n, float)
    w = np.asarray(w, float)
    r = np.broadcast_to(np.asarray(r_eff, float), (len(n),))
    wt = w - np.sum(w * n, axis=1, keepdims=True) * n
    kr = 2.25 * np.asarray(knf, float) * c0**2 * r**2
    h = rotate_history(h, n)
    h[:, :3] -= kr[:, None] * wt * dt
    mag = np.linalg.norm(h[:, :3], axis=1)
    lim = c0 * r * np.asarray(fncrit, float)
    over = mag > lim
    h[:, :3] *= np.where(over, lim / np.where(mag > 0, mag, 1.0), 1.0)[:, None]
    tau = np.where(over[:, None], h[:, :3], h[:, :3] - c1 * wt)
    return tau, h


SUBMODEL = register_submodel(
    SubModel(
        "rolling",
        "epsd",
        "elastic–plastic rolling spring–dashpot (Ai et al. 2011, LIGGGHTS)",
        "k_r = 2.25 k_nf μ_r² R*², dM = −k_r ω_t dt, |M| ≤ μ_r R* F_crit",
        (ROLLING_FRICTION, Parameter("rolling_damping", "N m s", "γ_r (torque per rad/s)", default=0.0)),
        lambda v, ctx: (v["rolling_friction"], v["rolling_damping"], 0.0),
        rolling_epsd,
        reference,
        history=3,
        history_flips=3,  # M is the torque on the lower-index body: seen from the other, −M
        lammps=None,
    )
)
