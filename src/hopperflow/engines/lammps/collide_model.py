"""``collide`` through LAMMPS for a composed contact model (docs/physics.md, contact sub-models): the cross-check of
:mod:`hopperflow.engines.collide_model` against ``pair_style granular`` / ``fix wall/gran granular``
(the model's words from :mod:`.submodels`)."""

from __future__ import annotations

import numpy as np

from ...model.setup import Setup, from_data, preset_data


def scenario_for_collision(spec) -> Setup:
    """The (resolved) scenario whose material and [contact] section are those of a ``collide``
    :class:`~hopperflow.engines.collide.CollisionSpec` with sub-models (for the LAMMPS cross-check)."""
    from ...model.contact.model import KINDS as SUBMODEL_FIELDS
    from ...model.contact.model import PARAMETER_FIELDS as SUBMODEL_PARAMETERS

    d = preset_data("quick")
    contact = {k: getattr(spec, k) for k in SUBMODEL_FIELDS + SUBMODEL_PARAMETERS if getattr(spec, k) is not None}
    contact["law"] = "composed"
    if spec.parameters:
        contact["parameters"] = dict(spec.parameters)
    d["contact"] = contact
    mat_d = d.setdefault("material", {})
    mat_d.update(
        youngs_modulus=spec.youngs_modulus,
        poisson_ratio=spec.poisson_ratio,
        restitution=spec.restitution,
        friction=spec.friction,
    )
    for k in ("wall_youngs_modulus", "wall_poisson_ratio"):
        if getattr(spec, k) is not None:
            mat_d[k] = getattr(spec, k)
    d.setdefault("particles", {}).update(diameter=2 * spec.radius, density=spec.density)
    d["hopper"] = dict(
        d.get("hopper", {}), outlet_diameter=max(20 * spec.radius, 0.01), cylinder_radius=max(100 * spec.radius, 0.1)
    )
    return from_data(d, "collide")


def lammps_model_collision(spec, native: dict | None = None) -> dict:
    """``collide`` through LAMMPS (``pair_style granular`` / ``fix wall/gran granular``) with
    the native run's time step and step count (``native``: its result; run here when None):
    restitution, most compressive and most tensile normal force (N)."""
    from .collide import lammps_collision

    if spec.roll or spec.twist or spec.incline_deg > 0:
        raise ValueError("--engine lammps: only impacts (not --roll / --incline / --twist)")
    if spec.rigid_wall:
        raise ValueError("--engine lammps: --rigid-wall cannot be written for LAMMPS's wall mixing")
    if native is None:
        from ..collide_model import simulate_model_collision

        native = simulate_model_collision(spec)
    two = spec.target == "sphere"
    if two and spec.spin != 0.0:
        raise ValueError(
            "--engine lammps --target sphere: --spin must be 0 (the LAMMPS collision spins sphere 1 only, "
            "ours both; their relative rotation would differ)"
        )
    s = scenario_for_collision(spec)
    dt = native["timestep_s"]
    steps = int(native["steps"]) + 20
    res = lammps_collision(
        s,
        diameter=2 * spec.radius,
        # LAMMPS's sphere 2 is at rest: the same relative velocity is twice ours per sphere
        speed=2.0 * spec.speed if two else spec.speed,
        angle_deg=spec.angle_deg,
        spin=spec.spin,
        wall=spec.target == "wall",
        dt=dt,
        steps=steps,
    )
    fn = np.asarray(res["normal_force"])
    return {
        "engine": "lammps",
        "timestep_s": dt,
        "steps": steps,
        "restitution_normal": float(res["restitution"]),
        "max_normal_force_N": float(fn.max()),
        "min_normal_force_N": float(min(fn.min(), 0.0)),
    }
