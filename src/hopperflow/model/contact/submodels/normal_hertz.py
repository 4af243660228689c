"""normal = "hertz": F_ne = k_n a δ, a = sqrt(δ R*) (LAMMPS ``hertz``). k_n in N/m² (Pa)."""

from __future__ import annotations

import math

import numpy as np

from . import Parameter, SubModel, register_submodel


def normal_hertz(c0, c1, delta, r_eff):
    """F_ne = k_n a δ (N), a = sqrt(δ R*) (m), k_nf = k_n a (N/m); no pull-off."""
    a = math.sqrt(abs(delta) * r_eff)
    kf = c0 * a
    return kf * delta, a, kf, 0.0


def reference(c0, c1, delta, r_eff):
    delta = np.asarray(delta, float)
    a = np.sqrt(np.abs(delta) * r_eff)
    return c0 * a * delta, a, c0 * a, np.zeros_like(delta)


SUBMODEL = register_submodel(
    SubModel(
        "normal",
        "hertz",
        "Hertz with a given stiffness",
        "F_ne = k_n a δ,  a = √(δR*)",
        (Parameter("normal_stiffness", "Pa", "k_n (N/m²)", strict=True),),
        lambda v, ctx: (v["normal_stiffness"], 0.0),
        normal_hertz,
        reference,
        lammps="hertz {normal_stiffness} {damp}",
    )
)
