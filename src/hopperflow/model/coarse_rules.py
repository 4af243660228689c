"""The coarse-graining factor α and the scaling of the cohesion parameters (docs/physics.md,
"Coarse-graining"; the checks and the summary are in :mod:`hopperflow.model.coarse`). No imports:
:mod:`hopperflow.model.psd` and :mod:`hopperflow.model.contact.model` both use it."""

from __future__ import annotations

from typing import Any


def coarse_grain(particles: Any) -> float:
    """α of a ``particles`` section (1.0 when absent)."""
    a = getattr(particles, "coarse_grain", None)
    return 1.0 if a is None else float(a)


def surface_energy_factor(alpha: float) -> float:
    """γ_sim / γ_real = α² (Bo ∝ γ/R² kept; docs/physics.md, Coarse-graining)."""
    return alpha * alpha


def cohesion_energy_density_factor(alpha: float) -> float:
    """k_coh,sim / k_coh,real = α^(1/3) (SJKR with a weight-loaded Hertz overlap; derived in hopperflow.model.coarse)."""
    return alpha ** (1.0 / 3.0)


def scale_values(values: dict, alpha: float) -> dict:
    """A sub-model parameter dict with γ and k_coh scaled to the simulated spheres (others as given)."""
    if alpha == 1.0 or not values:
        return values
    out = dict(values)
    if out.get("surface_energy") is not None:
        out["surface_energy"] = out["surface_energy"] * surface_energy_factor(alpha)
    if out.get("cohesion_energy_density") is not None:
        out["cohesion_energy_density"] = out["cohesion_energy_density"] * cohesion_energy_density_factor(alpha)
    return out
