"""damping = "tsuji": η = α(e) sqrt(m* k_nf), α from the restitution by Marshall (2009) eq. 53
times √2 for the effective-mass convention (Tsuji et al. 1992; LAMMPS ``damping tsuji``).
e = material.restitution (material.wall_restitution at walls)."""

from __future__ import annotations

import math

import numpy as np

from . import SubModel, register_submodel


def tsuji_alpha(e: float) -> float:
    """α(e) = √2 (1.2728 − 4.2783 e + 11.087 e² − 22.348 e³ + 27.467 e⁴ − 18.022 e⁵ + 4.8218 e⁶)."""
    c = (1.2728, -4.2783, 11.087, -22.348, 27.467, -18.022, 4.8218)
    return math.sqrt(2.0) * sum(ck * e**k for k, ck in enumerate(c))


def damping_tsuji(c, m_eff, a, knf):
    """η = c sqrt(m* k_nf) (kg/s)."""
    return c * math.sqrt(max(m_eff * knf, 0.0))


def reference(c, m_eff, a, knf):
    return c * np.sqrt(np.maximum(np.asarray(m_eff, float) * np.asarray(knf, float), 0.0))


SUBMODEL = register_submodel(
    SubModel(
        "damping",
        "tsuji",
        "Tsuji damping from the restitution",
        "η = α(e) √(m* k_nf)",
        (),
        lambda v, ctx: (tsuji_alpha(ctx.restitution),),
        damping_tsuji,
        reference,
        lammps="damping tsuji",
        extra={"damp": "restitution"},
    )
)
