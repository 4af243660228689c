"""normal = "hooke": linear spring, F_ne = k_n δ (LAMMPS ``hooke``). k_n in N/m."""

from __future__ import annotations

import math

import numpy as np

from . import Parameter, SubModel, register_submodel


def normal_hooke(c0, c1, delta, r_eff):
    """F_ne = k_n δ (N); a = sqrt(δ R*) (m); k_nf = k_n (N/m); no pull-off."""
    return c0 * delta, math.sqrt(abs(delta) * r_eff), c0, 0.0


def reference(c0, c1, delta, r_eff):
    delta = np.asarray(delta, float)
    return c0 * delta, np.sqrt(np.abs(delta) * r_eff), np.full_like(delta, c0), np.zeros_like(delta)


SUBMODEL = register_submodel(
    SubModel(
        "normal",
        "hooke",
        "linear spring",
        "F_ne = k_n δ",
        (Parameter("normal_stiffness", "N/m", "k_n", strict=True),),
        lambda v, ctx: (v["normal_stiffness"], 0.0),
        normal_hooke,
        reference,
        lammps="hooke {normal_stiffness} {damp}",
    )
)
