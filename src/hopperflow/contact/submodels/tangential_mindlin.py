"""tangential = "mindlin": Mindlin no-slip stiffness k_t a (k_t = contact.tangential_stiffness
in Pa, default 8 G*), incremental: the history is the elastic tangential force F_e (N),
F_e ← F_e − k_t a v_t dt (rotated onto the tangent plane), F_t = F_e − x_γ η v_t,
|F_t| ≤ μ F_crit (Mindlin 1949; LAMMPS ``tangential mindlin k_t x_γ μ``, k_t = −1 there for
8G*)."""

from __future__ import annotations

import math

from . import Parameter, SubModel, register_submodel
from .tangential_linear_history import TANGENTIAL_DAMPING_RATIO, spring_reference

MINDLIN_STIFFNESS = Parameter(
    "tangential_stiffness", "Pa", "k_t (N/m²) of mindlin; omitted: 8 G* from the material", strict=True, default=-1.0
)


def tangential_mindlin(k, xg, mu, a, m_eff, eta, fncrit, nx, ny, nz, vtx, vty, vtz, h0, h1, h2, h3, dt):
    gt = xg * eta
    ka = k * a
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
    h0 -= ka * vtx * dt
    h1 -= ka * vty * dt
    h2 -= ka * vtz * dt
    ftx = h0 - gt * vtx
    fty = h1 - gt * vty
    ftz = h2 - gt * vtz
    ft2 = ftx * ftx + fty * fty + ftz * ftz
    lim = mu * fncrit
    if ft2 > lim * lim:
        r = lim / math.sqrt(ft2)
        ftx *= r
        fty *= r
        ftz *= r
        h0 = ftx + gt * vtx
        h1 = fty + gt * vty
        h2 = ftz + gt * vtz
    return ftx, fty, ftz, h0, h1, h2, h3, ka, gt


def reference(k, xg, mu, a, m_eff, eta, fncrit, n, vt, h, dt):
    import numpy as np

    return spring_reference(k * np.asarray(a, float), xg * np.asarray(eta, float), mu, fncrit, n, vt, h, dt, True)


def mindlin_coefficients(v, ctx):
    k = v["tangential_stiffness"]
    return (8.0 * ctx.g_star if k < 0 else k, v["tangential_damping_ratio"], ctx.friction)


SUBMODEL = register_submodel(
    SubModel(
        "tangential",
        "mindlin",
        "Mindlin no-slip stiffness, incremental force history",
        "dF_e = −k_t a v_t dt,  F_t = F_e − x_γ η v_t,  |F_t| ≤ μ F_crit",
        (MINDLIN_STIFFNESS, TANGENTIAL_DAMPING_RATIO),
        mindlin_coefficients,
        tangential_mindlin,
        reference,
        history=3,
        lammps="tangential mindlin {tangential_stiffness_lammps} {tangential_damping_ratio:.17g} {friction:.17g}",
    )
)
