"""damping = "viscoelastic": η = η_n m* a (LAMMPS ``damping viscoelastic``, its default);
η_n = contact.normal_damping in 1/(m·s)."""

from __future__ import annotations

import numpy as np

from . import Parameter, SubModel, register_submodel


def damping_viscoelastic(c, m_eff, a, knf):
    """η = c m* a (kg/s), c in 1/(m s)."""
    return c * m_eff * a


def reference(c, m_eff, a, knf):
    return c * np.asarray(m_eff, float) * np.asarray(a, float)


SUBMODEL = register_submodel(
    SubModel(
        "damping",
        "viscoelastic",
        "viscous damping proportional to m* and the contact radius",
        "η = η_n m* a",
        (Parameter("normal_damping", "1/(m s)", "η_n of damping viscoelastic", default=0.0),),
        lambda v, ctx: (v["normal_damping"],),
        damping_viscoelastic,
        reference,
        lammps="damping viscoelastic",
        extra={"damp": "normal_damping"},
    )
)
