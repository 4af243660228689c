"""damping = "coeff_restitution": η = β' sqrt(m* k_nf) with β' chosen so that the restitution
is e = material.restitution: for hooke β' = −2 ln e / sqrt(π² + ln² e) (exact for a linear
spring–dashpot), otherwise β' = −sqrt(3/2) · 2 sqrt(5/6) ln e / sqrt(π² + ln² e) (the Hertz–
Mindlin damping of Tsuji et al. 1992 / hopperflow's ``hertz_mindlin``; LAMMPS ``damping
coeff_restitution``)."""

from __future__ import annotations

import math

from . import SubModel, register_submodel
from .damping_tsuji import reference


def beta_prime(e: float, normal: str) -> float:
    if e >= 1.0:
        return 0.0
    le = math.log(e)
    root = math.sqrt(math.pi * math.pi + le * le)
    if normal == "hooke":
        return -2.0 * le / root
    return -math.sqrt(1.5) * 2.0 * math.sqrt(5.0 / 6.0) * le / root


def damping_coeff_restitution(c, m_eff, a, knf):
    """η = c sqrt(m* k_nf) (kg/s), as tsuji with c = β'(e) (self-contained: compiled alone)."""
    return c * math.sqrt(max(m_eff * knf, 0.0))


SUBMODEL = register_submodel(
    SubModel(
        "damping",
        "coeff_restitution",
        "damping that gives the restitution e",
        "η = β'(e) √(m* k_nf)",
        (),
        lambda v, ctx: (beta_prime(ctx.restitution, ctx.chosen.get("normal", "")),),
        damping_coeff_restitution,
        reference,
        lammps="damping coeff_restitution",
        extra={"damp": "restitution"},
    )
)
