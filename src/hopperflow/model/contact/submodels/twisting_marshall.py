"""twisting = "marshall": the twisting constants from the tangential ones and the contact
radius (Marshall 2009; LAMMPS ``twisting marshall``): k_tw = ½ k_t a², γ_tw = ½ γ_t a²,
μ_tw = (2/3) a μ, then the sds rule τ = −k_tw θ − γ_tw Ω, |τ| ≤ μ_tw F_crit. k_t (N/m) and γ_t
(kg/s) are the tangential sub-model's of this step (mindlin: k_t a)."""

from __future__ import annotations

import numpy as np

from . import SubModel, register_submodel
from .twisting_sds import sds_reference


def twisting_marshall(c0, c1, c2, a, kt, gt, mu, fncrit, wn, h, dt):
    k = 0.5 * kt * a * a
    g = 0.5 * gt * a * a
    h += wn * dt
    m = -(k * h + g * wn)
    lim = 2.0 / 3.0 * a * mu * fncrit
    if abs(m) > lim:
        m = lim if m > 0.0 else -lim
        if k > 0.0:
            h = -(m + g * wn) / k
    return m, h


def reference(c0, c1, c2, a, kt, gt, mu, fncrit, wn, h, dt):
    a = np.asarray(a, float)
    return sds_reference(0.5 * kt * a**2, 0.5 * gt * a**2, 2.0 / 3.0 * a * mu * np.asarray(fncrit, float), wn, h, dt)


SUBMODEL = register_submodel(
    SubModel(
        "twisting",
        "marshall",
        "twisting from the tangential constants (Marshall 2009)",
        "k_tw = ½k_t a², γ_tw = ½γ_t a², μ_tw = ⅔ a μ",
        (),
        lambda v, ctx: (0.0, 0.0, 0.0),
        twisting_marshall,
        reference,
        history=1,
        lammps="twisting marshall",
    )
)
