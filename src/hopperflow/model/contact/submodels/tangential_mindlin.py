"""tangential = "mindlin": Mindlin no-slip stiffness k_t a (k_t = contact.tangential_stiffness
in Pa, default 8 G*) on the contact's slip s (history, m): s rotated onto the tangent plane
keeping its length, s ← s + v_t dt, F_t = −k_t a s − x_γ η v_t, |F_t| ≤ μ F_crit with s
rescaled at the limit (Mindlin 1949; LAMMPS ``tangential mindlin k_t x_γ μ``, k_t = NULL
there for 8G*; LAMMPS's incremental-force variant is ``mindlin/force``)."""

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
    h0 += vtx * dt
    h1 += vty * dt
    h2 += vtz * dt
    ftx = -(ka * h0 + gt * vtx)
    fty = -(ka * h1 + gt * vty)
    ftz = -(ka * h2 + gt * vtz)
    ft2 = ftx * ftx + fty * fty + ftz * ftz
    lim = mu * fncrit
    if ft2 > lim * lim:
        r = lim / math.sqrt(ft2)
        ftx *= r
        fty *= r
        ftz *= r
        if ka > 0.0:
            h0 = -(ftx + gt * vtx) / ka
            h1 = -(fty + gt * vty) / ka
            h2 = -(ftz + gt * vtz) / ka
    return ftx, fty, ftz, h0, h1, h2, h3, ka, gt


def reference(k, xg, mu, a, m_eff, eta, fncrit, n, vt, h, dt):
    import numpy as np

    return spring_reference(k * np.asarray(a, float), xg * np.asarray(eta, float), mu, fncrit, n, vt, h, dt)


def mindlin_coefficients(v, ctx):
    k = v["tangential_stiffness"]
    return (8.0 * ctx.g_star if k < 0 else k, v["tangential_damping_ratio"], ctx.friction)


SUBMODEL = register_submodel(
    SubModel(
        "tangential",
        "mindlin",
        "Mindlin no-slip stiffness on the slip history",
        "F_t = −k_t a s − x_γ η v_t,  |F_t| ≤ μ F_crit",
        (MINDLIN_STIFFNESS, TANGENTIAL_DAMPING_RATIO),
        mindlin_coefficients,
        tangential_mindlin,
        reference,
        history=3,
        history_flips=3,
        lammps="tangential mindlin {tangential_stiffness_lammps} {tangential_damping_ratio} {friction}",
    )
)
