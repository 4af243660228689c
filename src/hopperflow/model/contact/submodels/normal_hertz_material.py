"""normal = "hertz/material": Hertz from the material, F_ne = (4/3) E* a δ, a = sqrt(δ R*)
(Johnson 1985 eq. 4.22; LAMMPS ``hertz/material``). E* from material.youngs_modulus,
poisson_ratio (and the wall's)."""

from __future__ import annotations

import math

import numpy as np

from . import SubModel, register_submodel


def normal_hertz_material(c0, c1, delta, r_eff):
    """c0 = (4/3) E* (Pa). F_ne = c0 a δ (N), a = sqrt(δ R*) (m), k_nf = c0 a (N/m)."""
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
        "hertz/material",
        "Hertz from E and ν",
        "F_ne = (4/3) E* a δ,  a = √(δR*)",
        (),
        lambda v, ctx: (4.0 / 3.0 * ctx.e_star, 0.0),
        normal_hertz_material,
        reference,
        lammps="hertz/material {E} {damp} {nu}",
    )
)
