"""damping = "mass_velocity": η = η_n m* (LAMMPS ``damping mass_velocity``); η_n =
contact.normal_damping in 1/s."""

from __future__ import annotations

import numpy as np

from . import Parameter, SubModel, register_submodel


def damping_mass_velocity(c, m_eff, a, knf):
    """η = c m* (kg/s), c in 1/s."""
    return c * m_eff


def reference(c, m_eff, a, knf):
    return c * np.broadcast_to(np.asarray(m_eff, float), np.shape(a))


SUBMODEL = register_submodel(
    SubModel(
        "damping",
        "mass_velocity",
        "viscous damping proportional to the effective mass",
        "η = η_n m*",
        (Parameter("normal_damping", "1/s", "η_n of damping mass_velocity", default=0.0),),
        lambda v, ctx: (v["normal_damping"],),
        damping_mass_velocity,
        reference,
        lammps="damping mass_velocity",
        extra={"damp": "normal_damping"},
    )
)
