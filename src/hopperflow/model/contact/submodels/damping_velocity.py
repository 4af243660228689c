"""damping = "velocity": F_damp = −η v_n with a constant η = contact.normal_damping (kg/s)
(LAMMPS ``damping velocity``)."""

from __future__ import annotations

import numpy as np

from . import Parameter, SubModel, register_submodel


def damping_velocity(c, m_eff, a, knf):
    """η = c (kg/s)."""
    return c


def reference(c, m_eff, a, knf):
    return np.full_like(np.asarray(a, float), c)


NORMAL_DAMPING = Parameter("normal_damping", "kg/s", "η_n of damping velocity", default=0.0)

SUBMODEL = register_submodel(
    SubModel(
        "damping",
        "velocity",
        "constant viscous damping",
        "η = η_n",
        (NORMAL_DAMPING,),
        lambda v, ctx: (v["normal_damping"],),
        damping_velocity,
        reference,
        lammps="damping velocity",
        extra={"damp": "normal_damping"},
    )
)
