"""tangential = "linear_nohistory": viscous friction without history, F_t = −min(μ F_crit,
γ_t |v_t|) v_t/|v_t| with γ_t = x_γ η (LAMMPS ``tangential linear_nohistory x_γ μ``)."""

from __future__ import annotations

import math

import numpy as np

from . import Parameter, SubModel, register_submodel


def tangential_linear_nohistory(k, xg, mu, a, m_eff, eta, fncrit, nx, ny, nz, vtx, vty, vtz, h0, h1, h2, h3, dt):
    gt = xg * eta
    vt = math.sqrt(vtx * vtx + vty * vty + vtz * vtz)
    ftx = 0.0
    fty = 0.0
    ftz = 0.0
    if vt > 0.0:
        f = min(mu * fncrit, gt * vt) / vt
        ftx = -f * vtx
        fty = -f * vty
        ftz = -f * vtz
    return ftx, fty, ftz, h0, h1, h2, h3, 0.0, gt


def reference(k, xg, mu, a, m_eff, eta, fncrit, n, vt, h, dt):
    vt = np.asarray(vt, float)
    speed = np.linalg.norm(vt, axis=1)
    f = np.minimum(mu * np.asarray(fncrit, float), xg * np.asarray(eta, float) * speed)
    ft = -np.where(speed[:, None] > 0, vt * (f / np.where(speed > 0, speed, 1.0))[:, None], 0.0)
    return ft, np.asarray(h, float).copy()


TANGENTIAL_DAMPING_RATIO = Parameter(
    "tangential_damping_ratio", "1", "x_γ: γ_t = x_γ η_n (LAMMPS's xgammat)", default=0.5
)

SUBMODEL = register_submodel(
    SubModel(
        "tangential",
        "linear_nohistory",
        "viscous friction, no history",
        "F_t = −min(μF_crit, x_γ η |v_t|) v̂_t",
        (TANGENTIAL_DAMPING_RATIO,),
        lambda v, ctx: (0.0, v["tangential_damping_ratio"], ctx.friction),
        tangential_linear_nohistory,
        reference,
        lammps="tangential linear_nohistory {tangential_damping_ratio} {friction}",
    )
)
