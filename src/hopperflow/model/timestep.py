"""Time-step selection (docs/spec.md §4): Rayleigh time, Hertz contact time, ``auto`` and refusal.

auto:   Δt = min(0.2 T_R, t_c / protocol.steps_per_contact), 20 steps per contact by default:
        at Δt = t_c/20 a binary impact keeps its restitution within 0.5 % and its sampled peak
        force within 4 % (measured with hopperflow.engines.collide; docs/physics.md)
limit:  Δt_max = min(0.4 T_R, t_c / 10); a fixed Δt above it is refused unless
        ``protocol.force_timestep`` is set.
T_R is the Rayleigh time of the smallest sphere; t_c is the elastic Hertz contact duration of the
stiffest, shortest contact (smallest pair, or smallest sphere on a wall) at the largest speed the
scenario can produce, v_ref = sqrt(2 g H) with H the drop from the top of the hopper to the pipe
exit (at least 1 m/s).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from . import materials as mat
from .psd import diameter_bounds
from .scenario import Scenario, ScenarioError


@dataclass(frozen=True)
class TimestepInfo:
    dt: float  # the time step used (s)
    auto_dt: float  # the automatic choice (s)
    limit_dt: float  # the largest accepted fixed step (s)
    rayleigh_time: float  # s
    contact_time: float  # s
    reference_speed: float  # m/s
    fixed: bool

    def to_dict(self) -> dict:
        return asdict(self)


def particle_extremes(s: Scenario, bed=None) -> tuple[float, float, float]:
    """(smallest diameter m, largest diameter m, lowest density kg/m^3) of the spheres a run
    holds: those of the starting ``bed`` when one is given, else those ``particles.*`` produce."""
    if bed is not None and len(bed):
        return float(bed.diameters.min()), float(bed.diameters.max()), float(bed.densities.min())
    dmin, dmax = diameter_bounds(s.particles)
    return dmin, dmax, s.particles.density


def effective_normal_modulus(s: Scenario, wall: bool) -> float:
    """E* (Pa) such that the elastic normal force is (4/3) E* √R* δ^{3/2}, for the scenario's law
    (the law's own ``effective_modulus`` in :mod:`hopperflow.model.contact.registry`)."""
    from .contact.registry import get_law

    m = s.material
    return get_law(s.contact.law).effective_modulus(m.wall_pair() if wall else m.particle_pair(), s.contact)


def reference_speed(s: Scenario) -> float:
    """v_ref = max(1 m/s, sqrt(2 g H)), H the drop from the top of the hopper to the pipe exit (m/s):
    the largest impact speed the scenario can produce. The auto time step resolves a contact at
    this speed, and the hertz_history damping is calibrated at it (model/contact/calibration.py)."""
    h = s.hopper
    drop = h.cylinder_height - h.z_exit
    return max(1.0, math.sqrt(2.0 * mat.GRAVITY * drop))


def choose_timestep(s: Scenario, bed=None) -> TimestepInfo:
    """The step for ``s``; with a starting ``bed`` (``--from``) its own smallest diameter and
    lowest density set T_R and t_c, not ``particles.*``."""
    dmin, rho = particle_extremes(s, bed)[::2]
    rmin = 0.5 * dmin
    m = mat.sphere_mass(dmin, rho)
    v = reference_speed(s)
    tr = mat.rayleigh_time(rmin, rho, s.material.youngs_modulus, s.material.poisson_ratio)
    tc_pp = mat.hertz_contact_time(0.5 * m, 0.5 * rmin, effective_normal_modulus(s, False), v)
    tc_pw = mat.hertz_contact_time(m, rmin, effective_normal_modulus(s, True), v)
    tc = min(tc_pp, tc_pw)
    auto = min(0.2 * tr, tc / s.protocol.steps_per_contact)
    limit = min(0.4 * tr, tc / 10.0)
    if s.protocol.timestep == "auto":
        return TimestepInfo(auto, auto, limit, tr, tc, v, False)
    dt = float(s.protocol.timestep)
    if dt > limit and not s.protocol.force_timestep:
        raise ScenarioError(
            f"protocol.timestep = {dt:g} s is above the stable limit {limit:.3g} s for this scenario "
            f"(Rayleigh time {tr:.3g} s, Hertz contact time {tc:.3g} s at {v:.3g} m/s); "
            f"use a value <= {limit:.3g} s, or 'auto' (= {auto:.3g} s), "
            f"or set protocol.force_timestep = true"
        )
    return TimestepInfo(dt, auto, limit, tr, tc, v, True)
