"""twisting = "sds": spring–dashpot–slider on the twist angle (Luding 2008; LAMMPS ``twisting
sds k_tw γ_tw μ_tw``): Ω = (ω_i − ω_j)·n; θ ← θ + Ω dt (history, rad);
τ = −k_tw θ − γ_tw Ω, |τ| ≤ μ_tw F_crit (θ rescaled at the limit); τ_i = τ n, τ_j = −τ n.
μ_tw is a length (m): the torque limit over the normal force."""

from __future__ import annotations

import numpy as np

from . import Parameter, SubModel, register_submodel


def twisting_sds(c0, c1, c2, a, kt, gt, mu, fncrit, wn, h, dt):
    h += wn * dt
    m = -(c0 * h + c1 * wn)
    lim = c2 * fncrit
    if abs(m) > lim:
        m = lim if m > 0.0 else -lim
        if c0 > 0.0:
            h = -(m + c1 * wn) / c0
    return m, h


def sds_reference(k, g, lim, wn, h, dt):
    wn = np.asarray(wn, float)
    h = np.asarray(h, float) + wn * dt
    m = -(k * h + g * wn)
    over = np.abs(m) > lim
    m = np.where(over, np.sign(m) * lim, m)
    kk = np.where(np.asarray(k) > 0, k, 1.0)
    h = np.where(over & (np.asarray(k) > 0), -(m + g * wn) / kk, h)
    return m, h


def reference(c0, c1, c2, a, kt, gt, mu, fncrit, wn, h, dt):
    return sds_reference(c0, c1, c2 * np.asarray(fncrit, float), wn, h, dt)


SUBMODEL = register_submodel(
    SubModel(
        "twisting",
        "sds",
        "twisting spring–dashpot–slider",
        "τ = −k_tw θ − γ_tw Ω, |τ| ≤ μ_tw F_crit",
        (
            Parameter("twisting_stiffness", "N m/rad", "k_tw", strict=True),
            Parameter("twisting_damping", "N m s/rad", "γ_tw", default=0.0),
            Parameter("twisting_friction", "m", "μ_tw: the torque limit over F_crit"),
        ),
        lambda v, ctx: (v["twisting_stiffness"], v["twisting_damping"], v["twisting_friction"]),
        twisting_sds,
        reference,
        history=1,
        lammps="twisting sds {twisting_stiffness} {twisting_damping} {twisting_friction}",
    )
)
