"""rolling = "none": no rolling resistance."""

from __future__ import annotations

import numpy as np

from . import SubModel, register_submodel


def rolling_none(c0, c1, c2, r_eff, knf, fncrit, nx, ny, nz, wx, wy, wz, h0, h1, h2, dt):
    return 0.0, 0.0, 0.0, h0, h1, h2


def reference(c0, c1, c2, r_eff, knf, fncrit, n, w, h, dt):
    return np.zeros_like(np.asarray(w, float)), np.asarray(h, float).copy()


SUBMODEL = register_submodel(
    SubModel(
        "rolling",
        "none",
        "no rolling resistance",
        "τ_r = 0",
        (),
        lambda v, ctx: (0.0, 0.0, 0.0),
        rolling_none,
        reference,
        lammps="",
    )
)
