"""The contact constants of a scenario, shared by every engine, and the restitution they give.

:func:`scenario_law_parameters` is the one place where a scenario's material becomes the
(particle–particle, particle–wall) law constants: the native kernels
(engines/native/simulation.py), the LAMMPS deck (engines/lammps/laws.py) and the summary use it.

hertz_history damping: γ_n is calibrated so that ``material.restitution`` (and
``material.wall_restitution`` at walls) is the rebound restitution of a head-on impact at the
reference speed of the auto time step (:func:`hopperflow.model.timestep.reference_speed`), for the
reference sphere — of the number-mean diameter (``particles.diameter`` for a monodisperse bed) —
against an equal sphere (m* = m/2, R* = r/2) and against a flat wall (m* = m, R* = r). Because
gran/hertz/history's dashpot scales like the spring (both ∝ √(R*δ)) and γ_n is one constant, the
restitution still depends on the impact: e falls with c ∝ γ_n R*^(1/5) m*^(3/5) v^(1/5)
(materials.py), so slower impacts rebound a little more elastically, and at a fixed γ_n larger
spheres far less (c ∝ d²): in a polydisperse bed the smallest spheres are more elastic and the
largest more damped than the input (``effective_restitution`` reports the range). An explicit
``contact.gamma_n`` overrides the calibration (for both contact kinds). SI units.
"""

from __future__ import annotations

from typing import Any

from .. import materials as mat
from ..psd import diameter_bounds, number_mean_diameter
from ..scenario import Scenario


def wall_material(s: Scenario) -> tuple[float, float, float, float]:
    """(E_wall, ν_wall, e_wall, μ_wall) with the particle's values where the scenario leaves None
    (:meth:`hopperflow.model.scenario.Material.wall_values`)."""
    return s.material.wall_values()


def reference_impacts(s: Scenario, bed=None) -> dict:
    """The reference impacts the hertz_history damping is calibrated for: speed (m/s), sphere
    diameter (m), and (m*, R*) of the particle–particle and particle–wall contacts (kg, m).
    With a starting ``bed`` (``--from``) the reference sphere has the bed's number-mean diameter
    and mean density instead of what ``particles.*`` would produce."""
    from ..timestep import reference_speed

    if bed is not None and len(bed):
        d, rho = float(bed.diameters.mean()), float(bed.densities.mean())
    else:
        d, rho = number_mean_diameter(s.particles), s.particles.density
    m = mat.sphere_mass(d, rho)
    r = 0.5 * d
    return {
        "speed_m_s": reference_speed(s),
        "diameter_m": d,
        "particle_particle": (0.5 * m, 0.5 * r),
        "particle_wall": (m, r),
    }


def scenario_law_parameters(s: Scenario, bed=None) -> tuple[Any, Any]:
    """(particle–particle, particle–wall) constants of the scenario: the law's registry entry
    at the reference impacts (two :class:`~hopperflow.model.materials.LawParameters`; a composed
    model's coefficient vectors, :func:`hopperflow.model.contact.model.scenario_coefficients`);
    ``bed``: the starting bed of a ``--from`` run (:func:`reference_impacts`)."""
    if s.contact.law == "composed":  # a model of sub-models: its coefficients (contact/model.py)
        from .model import scenario_coefficients

        return scenario_coefficients(s)
    from .registry import get_law

    law = get_law(s.contact.law)
    ref = reference_impacts(s, bed)
    kinds = {
        k: dict(m_eff=ref[k][0], r_eff=ref[k][1], impact_speed=ref["speed_m_s"])
        for k in ("particle_particle", "particle_wall")
    }
    material = s.material
    particle_particle = law.parameters(material.particle_pair(), kinds["particle_particle"], s.contact)
    particle_wall = law.parameters(material.wall_pair(), kinds["particle_wall"], s.contact)
    return particle_particle, particle_wall


def law_constants(s: Scenario, bed=None):
    """Packed (particle–particle, particle–wall) constants for the kernels (numpy arrays)."""
    from .registry import get_law

    law = get_law(s.contact.law)
    particle_particle, particle_wall = scenario_law_parameters(s, bed)
    return law.pack(particle_particle), law.pack(particle_wall)


def effective_restitution(s: Scenario, resolved=None) -> dict:
    """The normal restitution of both contact kinds at the reference impact, as the run uses them
    (written into summary.json). hertz_mindlin: the input (its damping makes e independent of the
    impact speed, measured to ±0.005 in tests/test_contact.py); hertz_history: computed from the
    γ_n in use (calibrated, or the explicit contact.gamma_n). ``resolved``: the scenario's
    :class:`hopperflow.model.setup.Setup` resolved without a bed, whose reference impacts, constants
    and size bounds are taken instead of deriving them again (the same values)."""
    material = s.material
    _, _, wall_restitution, _ = wall_material(s)
    if resolved is not None and resolved.from_bed:
        resolved = None  # the summary's reference is that of particles.*, not of a starting bed
    if resolved is not None:
        c = resolved.contact
        ref = {
            "speed_m_s": c.reference_speed,
            "diameter_m": c.reference_diameter,
            **{k: (getattr(c, k).m_eff, getattr(c, k).r_eff) for k in ("particle_particle", "particle_wall")},
        }
    else:
        ref = reference_impacts(s)
    out = {
        "law": s.contact.law,
        "reference_speed_m_s": ref["speed_m_s"],
        "reference_diameter_m": ref["diameter_m"],
        "input_particle_particle": material.restitution,
        "input_particle_wall": wall_restitution,
    }
    if s.contact.law != "hertz_history":
        out.update(particle_particle=material.restitution, particle_wall=wall_restitution, gamma_n_source=None)
        return out
    if resolved is not None:
        particle_particle = resolved.contact.particle_particle.parameters
        particle_wall = resolved.contact.particle_wall.parameters
        dmin, dmax = resolved.particles.min_diameter, resolved.particles.max_diameter
    else:
        particle_particle, particle_wall = scenario_law_parameters(s)
        dmin, dmax = diameter_bounds(s.particles)
    speed = ref["speed_m_s"]
    for key, params in (("particle_particle", particle_particle), ("particle_wall", particle_wall)):
        m_eff, r_eff = ref[key]
        out[key] = mat.hertz_history_effective_restitution(params.kn, params.gamma_n, m_eff, r_eff, speed)
        out[f"gamma_n_{key}"] = params.gamma_n
        if dmax > dmin:  # [largest sphere, smallest sphere] (equal pairs, or on a wall)
            mass_share = 0.5 if key == "particle_particle" else 1.0  # m* = m/2, R* = r/2 for equal spheres
            out[f"{key}_range"] = [
                mat.hertz_history_effective_restitution(
                    params.kn,
                    params.gamma_n,
                    mass_share * mat.sphere_mass(d, s.particles.density),
                    mass_share * 0.5 * d,
                    speed,
                )
                for d in (dmax, dmin)
            ]
    out["gamma_n_source"] = "contact.gamma_n" if s.contact.gamma_n is not None else "calibrated"
    return out
