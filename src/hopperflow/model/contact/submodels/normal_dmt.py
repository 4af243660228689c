"""normal = "dmt": Derjaguin–Muller–Toporov, Hertz plus a constant adhesion inside the contact,
F_ne = (4/3) E* a δ − 4πγR* (Derjaguin et al. 1975; LAMMPS ``dmt``, whose γ convention this
is: the pull-off force is 4πγR*). γ = contact.surface_energy (J/m²)."""

from __future__ import annotations

import math

import numpy as np

from . import Parameter, SubModel, register_submodel


def normal_dmt(c0, c1, delta, r_eff):
    """c0 = (4/3) E* (Pa), c1 = γ (J/m²). F_ne = c0 a δ − 4πγR* (N), a = sqrt(δ R*),
    k_nf = c0 a (N/m), F_pulloff = 4πγR* (N)."""
    a = math.sqrt(abs(delta) * r_eff)
    kf = c0 * a
    fpull = 4.0 * math.pi * c1 * r_eff
    return kf * delta - fpull, a, kf, fpull


def reference(c0, c1, delta, r_eff):
    delta = np.asarray(delta, float)
    a = np.sqrt(np.abs(delta) * r_eff)
    fpull = 4.0 * np.pi * c1 * np.broadcast_to(r_eff, delta.shape)
    return c0 * a * delta - fpull, a, c0 * a, fpull


SURFACE_ENERGY = Parameter(
    "surface_energy", "J/m^2", "γ, LAMMPS's convention: JKR pull-off 3πγR*, DMT 4πγR*", strict=True
)

SUBMODEL = register_submodel(
    SubModel(
        "normal",
        "dmt",
        "Hertz + constant DMT adhesion",
        "F_ne = (4/3) E* a δ − 4πγR*",
        (SURFACE_ENERGY,),
        lambda v, ctx: (4.0 / 3.0 * ctx.e_star, v["surface_energy"]),
        normal_dmt,
        reference,
        lammps="dmt {E} {damp} {nu} {surface_energy}",
        adhesive=True,
    )
)
