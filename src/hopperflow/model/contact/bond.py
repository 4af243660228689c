"""The granular Bond number of a cohesive scenario (docs/physics.md, contact sub-models): Bo = F_pull-off / (m g), the
largest cohesive force two equal spheres can exert over the weight of one (Nase et al. 2001;
Castellanos 2005). Bo ≳ 1: cohesion matters; Bo ≫ 1: the powder arches and clogs.

F_pull-off for two equal spheres of diameter d (R* = d/4):
  jkr   3πγR*          dmt   4πγR*
  sjkr  k_coh π 2R* δ_w, the SJKR force at δ_w, the overlap of an elastic contact loaded by
        the sphere's weight ((4/3)E*√R* δ^{3/2} = m g; hooke: k_n δ = m g; hertz: k_n √R* δ^{3/2})
(LAMMPS's γ convention: JKR pull-off 3πγR*, docs/physics.md "Fine powders").
"""

from __future__ import annotations

import math

import numpy as np

from .. import materials as mat
from .model import choice_of


def pull_off_force(s, d: float) -> float | None:
    """F_pull-off (N) between two spheres of diameter ``d`` (m) of scenario ``s``; None without
    cohesion."""
    choice = choice_of(s.contact, s.material)
    if choice is None:
        return None
    r_eff = 0.25 * d
    v = choice.resolved()
    if choice.normal == "jkr":
        return 3.0 * math.pi * v["surface_energy"] * r_eff
    if choice.normal == "dmt":
        return 4.0 * math.pi * v["surface_energy"] * r_eff
    if choice.cohesion == "sjkr":
        m = mat.sphere_mass(d, s.particles.density)
        w = m * mat.GRAVITY
        if choice.normal == "hooke":
            delta = w / v["normal_stiffness"]
        else:
            k = (
                v["normal_stiffness"]
                if choice.normal == "hertz"
                else 4.0 / 3.0 * mat.effective_modulus(s.material.youngs_modulus, s.material.poisson_ratio)
            )
            delta = (w / (k * math.sqrt(r_eff))) ** (2.0 / 3.0)
        return v["cohesion_energy_density"] * math.pi * 2.0 * r_eff * delta
    return None


def median_diameter(s) -> float:
    """The number-median diameter (m) of the simulated spheres ``particles.*`` produce
    (monodisperse: d, × particles.coarse_grain)."""
    from ..psd import number_mean_diameter, sample_diameters

    if s.particles.psd is None:
        return number_mean_diameter(s.particles)

    return float(np.median(sample_diameters(s.particles, 20000, np.random.default_rng(0))))


def bond_numbers(s, min_diameter: float | None = None) -> dict:
    """{"bond_number_smallest", "bond_number_median", "pull_off_force_median_N"} of a cohesive
    scenario, {} otherwise (the summary's, init's and the study table's entries);
    ``min_diameter``: the smallest diameter (m) when already resolved, else from ``particles.*``."""
    from ..psd import diameter_bounds

    dmin = min_diameter if min_diameter is not None else diameter_bounds(s.particles)[0]
    dmed = median_diameter(s)
    fmin, fmed = pull_off_force(s, dmin), pull_off_force(s, dmed)
    if fmin is None or fmed is None:
        return {}
    g = mat.GRAVITY
    return {
        "bond_number_smallest": fmin / (mat.sphere_mass(dmin, s.particles.density) * g),
        "bond_number_median": fmed / (mat.sphere_mass(dmed, s.particles.density) * g),
        "pull_off_force_median_N": fmed,
    }
