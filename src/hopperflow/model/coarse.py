"""Coarse-graining: ``particles.coarse_grain = α ≥ 1`` (docs/physics.md, "Coarse-graining").

Each simulated sphere stands for α³ real spheres of α-times-smaller diameter (the "parcel" or
coarse-grain model; docs/physics.md compares the rules here with Thakur, Ooi & Ahmadian 2016,
Powder Technology, "Scaling of discrete element model parameters for cohesionless and cohesive
solid"). The scenario describes the *real* powder: ``particles.diameter`` / ``particles.psd`` give the real
sizes, ``contact.surface_energy`` / ``contact.cohesion_energy_density`` the real cohesion;
``particles.count`` is the number of *simulated* spheres (the cost of the run). The model layer
turns these into the simulated system, once, for every engine:

=====================================  =====================================================
quantity                               simulated value (α = d_sim / d_real)
=====================================  =====================================================
diameter d (every drawn one)           α d_real (:mod:`hopperflow.model.psd`)
density ρ, restitution e, friction μ,  unchanged (dimensionless or intensive: the same bulk
rolling friction μ_r                   density, energy loss per impact and Coulomb limits)
Young's modulus E, Poisson ratio ν     unchanged: the Hertz stiffness (4/3) E* √R* follows
(Hertz, Mindlin, hertz_history kn/kt)  from E and the simulated R* (the Hertzian analogue of
                                       Thakur et al.'s linear stiffness ∝ α)
surface energy γ (jkr, dmt)            α² γ_real, keeping Bo = F_pull-off / (m g):
                                       F ∝ γ R, m ∝ R³ ⇒ Bo ∝ γ / R²
cohesion energy density k_coh (sjkr)   α^(1/3) k_real (derivation below)
mass of the bed, mass flow rate        unchanged (α³ spheres of (d/α)³ each)
=====================================  =====================================================

SJKR (``cohesion = "sjkr"``): F_coh = k_coh A with the contact area A = π 2R* δ ∝ R δ. The Bond
number of :mod:`hopperflow.model.contact.bond` takes δ = δ_w, the overlap of a Hertz contact
loaded by one sphere's weight: (4/3) E* √R* δ_w^(3/2) = m g ∝ R³ ⇒ δ_w ∝ (R^(5/2)/E*)^(2/3) =
R^(5/3) (E* unchanged). Hence F_coh ∝ k_coh R^(8/3) and Bo ∝ k_coh R^(8/3)/R³ = k_coh R^(−1/3):
Bo is kept when k_sim = α^(1/3) k_real. (Were the overlap geometrically similar, δ ∝ R, the
rule would be k_sim = α k_real; it is not, because E is kept and gravity grows as α³ while a
Hertz force at the same strain grows as α² — the known limit of the coarse-grain model, that
δ/d under load grows as α^(2/3).)

Parameters that carry their own length or mass dimension (hooke's k_n N/m, velocity damping
kg/s, linear_history k_t N/m, the sds rolling and twisting springs and dampers, epsd's γ_r)
have no scaling rule here: with α ≠ 1 they are refused, naming the field.

Limits: the orifice must stay many simulated diameters wide. :func:`check_orifice` refuses
D / (α d̄) < :data:`MIN_ORIFICE_DIAMETERS` (d̄ the real number-mean diameter); Beverloo's law
(D − k α d)^(5/2) has an α-dependent correction that is small only when D/(α d) ≫ k ≈ 1.5
(docs/physics.md gives the measured limit).
"""

from __future__ import annotations

from typing import Any

from .coarse_rules import (  # noqa: F401  (re-exported)
    coarse_grain,
    cohesion_energy_density_factor,
    scale_values,
    surface_energy_factor,
)

MIN_ORIFICE_DIAMETERS = 5.0  # D / (α d_mean) below this is refused (issue 20)

# the orifice field of a vessel's hopper section, in the order looked for (a vessel of
# hopperflow.model.vessels may name its orifice differently from the conical hopper's outlet)
ORIFICE_FIELDS = ("orifice_diameter", "D_outlet", "outlet_diameter")

# sub-model parameters whose simulated value is the given one (dimensionless, or Pa like E)
KEPT = frozenset({"rolling_friction", "tangential_damping_ratio"})
SCALED = frozenset({"surface_energy", "cohesion_energy_density"})
# given in Pa for these sub-models (E-like: kept); N/m (no rule: refused) otherwise
PA_STIFFNESS = {"normal_stiffness": ("hertz",), "tangential_stiffness": ("mindlin", "mindlin_rescale")}


def unscalable(contact: Any, material: Any) -> list[str]:
    """The set contact / wall parameters that have no coarse-graining rule (module docstring)."""
    from .contact.model import PARAMETER_FIELDS, WALL_FIELDS

    bad = []
    if getattr(contact, "normal", None) == "hooke":
        bad.append("contact.normal = 'hooke' (k_n in N/m)")
    for name in PARAMETER_FIELDS:
        for field, sect, allowed in (
            (f"contact.{name}", contact, PARAMETER_FIELDS),
            (f"material.wall_{name}", material, WALL_FIELDS),
        ):
            if name not in allowed:
                continue
            attr = name if sect is contact else f"wall_{name}"
            v = getattr(sect, attr, None)
            if v is None or name in KEPT or name in SCALED:
                continue
            kind = "normal" if name.startswith("normal") else "tangential"
            if name in PA_STIFFNESS and getattr(contact, kind, None) in PA_STIFFNESS[name]:
                continue
            bad.append(f"{field} = {v!r}")
    for k in getattr(contact, "parameters", None) or {}:
        bad.append(f"contact.parameters.{k}")
    return bad


def orifice_diameter(hopper: Any) -> tuple[str, float]:
    """(field, value m) of the hopper section's orifice: the first of :data:`ORIFICE_FIELDS` it has."""
    for name in ORIFICE_FIELDS:
        v = getattr(hopper, name, None)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            return f"hopper.{name}", float(v)
    raise ValueError("hopper: no orifice diameter field (" + ", ".join(ORIFICE_FIELDS) + ")")


def check_coarse_grain(s: Any) -> None:
    """The scenario's coarse-graining rules (called by its validation, so ``init`` and ``run``
    both refuse): no unscalable parameter, and D / (α d̄) ≥ :data:`MIN_ORIFICE_DIAMETERS`.
    ValueError naming the field, the value and the allowed range."""
    alpha = coarse_grain(s.particles)
    if alpha == 1.0:
        return
    bad = unscalable(s.contact, s.material)
    if bad:
        raise ValueError(
            f"particles.coarse_grain = {alpha:g} with {', '.join(bad)}: these sub-model parameters carry "
            "their own length or mass dimension and have no coarse-graining rule (docs/physics.md, "
            "Coarse-graining); use coarse_grain = 1, or sub-models whose parameters are E-like or "
            "dimensionless (hertz/material, mindlin, coeff_restitution, jkr/dmt/sjkr, epsd without damping)"
        )
    from .psd import number_mean_diameter

    field, D = orifice_diameter(s.hopper)
    d_real = number_mean_diameter(s.particles, real=True)
    ratio = D / (alpha * d_real)
    if ratio < MIN_ORIFICE_DIAMETERS:
        alpha_max = D / (MIN_ORIFICE_DIAMETERS * d_real)
        raise ValueError(
            f"particles.coarse_grain = {alpha:g} leaves {ratio:.3g} simulated diameters across the orifice "
            f"({field} = {D:g} m, simulated number-mean diameter {alpha * d_real:.3g} m = α × {d_real:.3g} m): "
            f"at least {MIN_ORIFICE_DIAMETERS:g} are needed; allowed range 1 <= coarse_grain <= {alpha_max:.3g}"
        )


def coarse_grain_summary(s: Any, bed: Any) -> dict:
    """summary.json's coarse-graining entries: ``coarse_grain`` α, ``particles_real`` (α³ × the
    spheres in the bed: the real spheres the run stands for), and the real and simulated
    number-mean diameters (m) of the bed (simulated / α is the real one)."""
    alpha = coarse_grain(s.particles)
    n = len(bed)
    from .psd import number_mean_diameter

    d_sim = float(bed.diameters.mean()) if n else number_mean_diameter(s.particles)

    return {
        "coarse_grain": alpha,
        "particles_simulated": n,
        "particles_real": n * alpha**3,
        "particle_diameter_simulated_m": d_sim,
        "particle_diameter_real_m": d_sim / alpha,
    }


def real_count(simulated: int, alpha: float) -> float:
    """The real spheres ``simulated`` spheres stand for: α³ N (m_real α³ (d/α)³ = m_sim)."""
    return simulated * alpha**3


__all__ = [
    "MIN_ORIFICE_DIAMETERS",
    "check_coarse_grain",
    "coarse_grain",
    "coarse_grain_summary",
    "cohesion_energy_density_factor",
    "orifice_diameter",
    "real_count",
    "scale_values",
    "surface_energy_factor",
]
