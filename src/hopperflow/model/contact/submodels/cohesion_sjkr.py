"""cohesion = "sjkr": the simplified JKR cohesion of LIGGGHTS (``cohesion_model sjkr``): an
attraction proportional to the area of the overlap circle,

  F_coh = k_coh A,  A = π a_o²,  a_o² = 2 R* δ     (N, pulling the bodies together)

with k_coh = contact.cohesion_energy_density (J/m³). a_o is the radius of the circle where the
undeformed spheres intersect, to first order in δ (exact: 2R*δ − O(δ²)). Additive to a
non-adhesive normal model (refused with dmt and jkr). LAMMPS has no sjkr."""

from __future__ import annotations

import math

import numpy as np

from . import Parameter, SubModel, register_submodel


def cohesion_sjkr(c, delta, r_eff):
    """F_coh = c π 2R*δ (N, ≥ 0: attractive), c = k_coh (J/m³)."""
    return c * math.pi * 2.0 * r_eff * delta


def reference(c, delta, r_eff):
    return c * np.pi * 2.0 * np.asarray(r_eff, float) * np.asarray(delta, float)


SUBMODEL = register_submodel(
    SubModel(
        "cohesion",
        "sjkr",
        "simplified JKR cohesion (LIGGGHTS)",
        "F_coh = k_coh π a_o²,  a_o² = 2R*δ",
        (Parameter("cohesion_energy_density", "J/m^3", "k_coh", strict=True),),
        lambda v, ctx: (v["cohesion_energy_density"],),
        cohesion_sjkr,
        reference,
        lammps=None,
    )
)
