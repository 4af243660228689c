"""cohesion = "none": no additive cohesion."""

from __future__ import annotations

import numpy as np

from . import SubModel, register_submodel


def cohesion_none(c, delta, r_eff):
    return 0.0


def reference(c, delta, r_eff):
    return np.zeros_like(np.asarray(delta, float))


SUBMODEL = register_submodel(
    SubModel(
        "cohesion",
        "none",
        "no additive cohesion",
        "F_coh = 0",
        (),
        lambda v, ctx: (0.0,),
        cohesion_none,
        reference,
        lammps="",
    )
)
