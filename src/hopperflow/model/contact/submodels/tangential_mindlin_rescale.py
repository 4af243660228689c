"""tangential = "mindlin_rescale": as mindlin, and when the contact shrinks (a < a_prev) the
stored slip is scaled by a / a_prev first (unloading, Mindlin & Deresiewicz 1953; LAMMPS
``tangential mindlin_rescale``). History: s (3) and a_prev (1), 4 floats."""

from __future__ import annotations

import math

import numpy as np

from . import SubModel, register_submodel
from .tangential_linear_history import TANGENTIAL_DAMPING_RATIO, spring_reference
from .tangential_mindlin import MINDLIN_STIFFNESS, mindlin_coefficients


def tangential_mindlin_rescale(k, xg, mu, a, m_eff, eta, fncrit, nx, ny, nz, vtx, vty, vtz, h0, h1, h2, h3, dt):
    if a < h3 and h3 > 0.0:
        f = a / h3
        h0 *= f
        h1 *= f
        h2 *= f
    h3 = a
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
    h = np.array(h, float)
    a = np.broadcast_to(np.asarray(a, float), (len(h),))
    shrink = (a < h[:, 3]) & (h[:, 3] > 0)
    h[:, :3] *= np.where(shrink, a / np.where(h[:, 3] > 0, h[:, 3], 1.0), 1.0)[:, None]
    h[:, 3] = a
    ft, h = spring_reference(k * a, xg * np.asarray(eta, float), mu, fncrit, n, vt, h, dt)
    return ft, h


SUBMODEL = register_submodel(
    SubModel(
        "tangential",
        "mindlin_rescale",
        "mindlin with the stored force rescaled on unloading",
        "as mindlin; s ← s a/a_prev when a < a_prev",
        (MINDLIN_STIFFNESS, TANGENTIAL_DAMPING_RATIO),
        mindlin_coefficients,
        tangential_mindlin_rescale,
        reference,
        history=4,
        history_flips=3,
        lammps="tangential mindlin_rescale {tangential_stiffness_lammps} {tangential_damping_ratio} {friction}",
    )
)
