"""twisting = "none": no twisting resistance."""

from __future__ import annotations

import numpy as np

from . import SubModel, register_submodel


def twisting_none(c0, c1, c2, a, kt, gt, mu, fncrit, wn, h, dt):
    return 0.0, h


def reference(c0, c1, c2, a, kt, gt, mu, fncrit, wn, h, dt):
    return np.zeros_like(np.asarray(wn, float)), np.asarray(h, float).copy()


SUBMODEL = register_submodel(
    SubModel(
        "twisting",
        "none",
        "no twisting resistance",
        "τ_tw = 0",
        (),
        lambda v, ctx: (0.0, 0.0, 0.0),
        twisting_none,
        reference,
        lammps="",
    )
)
