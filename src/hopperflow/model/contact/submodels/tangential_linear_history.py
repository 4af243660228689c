"""tangential = "linear_history": a tangential spring on the contact's slip s (history, m),
F_t = −k_t s − x_γ η v_t, |F_t| ≤ μ F_crit with s rescaled at the limit (Cundall & Strack 1979;
LAMMPS ``tangential linear_history k_t x_γ μ``). s is kept on the tangent plane with its
length (rotated, not shortened). k_t = contact.tangential_stiffness (N/m)."""

from __future__ import annotations

import math

import numpy as np

from . import Parameter, SubModel, register_submodel
from .tangential_linear_nohistory import TANGENTIAL_DAMPING_RATIO


def tangential_linear_history(k, xg, mu, a, m_eff, eta, fncrit, nx, ny, nz, vtx, vty, vtz, h0, h1, h2, h3, dt):
    gt = xg * eta
    # rotate the stored slip onto the tangent plane, keeping its length, then add this step's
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
    ftx = -(k * h0 + gt * vtx)
    fty = -(k * h1 + gt * vty)
    ftz = -(k * h2 + gt * vtz)
    ft2 = ftx * ftx + fty * fty + ftz * ftz
    lim = mu * fncrit
    if ft2 > lim * lim:
        r = lim / math.sqrt(ft2)
        ftx *= r
        fty *= r
        ftz *= r
        if k > 0.0:
            h0 = -(ftx + gt * vtx) / k
            h1 = -(fty + gt * vty) / k
            h2 = -(ftz + gt * vtz) / k
    return ftx, fty, ftz, h0, h1, h2, h3, k, gt


def rotate_history(h, n):
    """h (M, 3+) with its first 3 columns put on the plane ⊥ n, keeping their length."""
    h = np.array(h, float)
    s = h[:, :3]
    m0 = np.linalg.norm(s, axis=1)
    s = s - np.sum(s * n, axis=1, keepdims=True) * n
    m1 = np.linalg.norm(s, axis=1)
    h[:, :3] = s * np.where(m1 > 0, m0 / np.where(m1 > 0, m1, 1.0), 1.0)[:, None]
    return h


def spring_reference(k_eff, gt, mu, fncrit, n, vt, h, dt, force_history=False):
    """Shared by the NumPy twins of linear_history and mindlin: k_eff (M,) N/m, gt (M,) kg/s."""
    vt = np.asarray(vt, float)
    k_eff = np.broadcast_to(np.asarray(k_eff, float), (len(vt),))
    gt = np.broadcast_to(np.asarray(gt, float), (len(vt),))
    h = rotate_history(h, np.asarray(n, float))
    if force_history:  # the history is the elastic force (mindlin): F_e ← F_e − k_eff v_t dt
        h[:, :3] -= k_eff[:, None] * vt * dt
        fe = h[:, :3]
    else:
        h[:, :3] += vt * dt
        fe = -k_eff[:, None] * h[:, :3]
    ft = fe - gt[:, None] * vt
    mag = np.linalg.norm(ft, axis=1)
    lim = mu * np.asarray(fncrit, float)
    slide = mag > lim
    r = np.where(slide, lim / np.where(mag > 0, mag, 1.0), 1.0)
    ft = ft * r[:, None]
    if force_history:
        h[:, :3] = np.where(slide[:, None], ft + gt[:, None] * vt, h[:, :3])
    else:
        kk = np.where(k_eff > 0, k_eff, 1.0)[:, None]
        h[:, :3] = np.where(slide[:, None] & (k_eff[:, None] > 0), -(ft + gt[:, None] * vt) / kk, h[:, :3])
    return ft, h


def reference(k, xg, mu, a, m_eff, eta, fncrit, n, vt, h, dt):
    return spring_reference(k, xg * np.asarray(eta, float), mu, fncrit, n, vt, h, dt)


SUBMODEL = register_submodel(
    SubModel(
        "tangential",
        "linear_history",
        "linear tangential spring with Coulomb slip",
        "F_t = −k_t s − x_γ η v_t,  |F_t| ≤ μ F_crit",
        (Parameter("tangential_stiffness", "N/m", "k_t", strict=True), TANGENTIAL_DAMPING_RATIO),
        lambda v, ctx: (v["tangential_stiffness"], v["tangential_damping_ratio"], ctx.friction),
        tangential_linear_history,
        reference,
        history=3,
        history_flips=3,
        lammps="tangential linear_history {tangential_stiffness} {tangential_damping_ratio} {friction}",
    )
)
