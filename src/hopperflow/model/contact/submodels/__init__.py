"""Contact sub-models (docs/physics.md, contact sub-models): a contact model is normal + damping + tangential + rolling +
twisting (+ an additive cohesion where the normal model is not adhesive), as LAMMPS
``pair_style granular`` composes it (its ``gran_sub_mod_*``), with LAMMPS's names.

Each sub-model is one small module of this package that builds one :class:`SubModel`: its
parameters (validated, with units), its portable scalar function (plain Python on floats, so
``numba.njit`` and ``numba.cuda.jit(device=True)`` both compile it), its NumPy twin (vectorised,
written independently for the tests), its history length (floats per contact), its LAMMPS
keyword (None where LAMMPS has no equivalent) and a ``coefficients`` function that turns the
resolved parameter values of one interaction into the floats its scalar function reads.
Adding one is one module and one :func:`register_submodel` call (a plugin may do it).

Scalar signatures, per kind (SI units; n from j to i; δ > 0 overlap; R*, m* effective radius
and mass; a the contact radius; k_nf = F_elastic/δ, the normal stiffness factor LAMMPS calls
``knfac``; F_crit the normal force the Coulomb limits scale with):

  normal      (c0, c1, δ, R*)                         -> (F_ne N, a m, k_nf N/m, F_pulloff N)
  separation  (c0, c1, R*)                            -> δ_sep ≤ 0 (m): a touching contact
              lasts while δ > δ_sep (0 except for jkr)
  damping     (c, m*, a, k_nf)                        -> η (kg/s); F_damp = −η v_n
  tangential  (k, x_γ, μ, a, m*, η, F_crit, n, v_t, h0..h3, dt)
                                                      -> (F_t (3), h0..h3, k_t,eff N/m, γ_t kg/s)
  rolling     (c0, c1, c2, R*, k_nf, F_crit, n, ω_rel (3), h0..h2, dt)
                                                      -> (τ on i (3) N·m, h0..h2)
  twisting    (c0, c1, c2, a, k_t,eff, γ_t, μ, F_crit, Ω_n, h, dt) -> (τ_n N·m, h)
  cohesion    (c, δ, R*)                              -> F_coh N (along n; < 0 attracts)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

KINDS = ("normal", "damping", "tangential", "rolling", "twisting", "cohesion")


@dataclass(frozen=True)
class Parameter:
    """One parameter of a sub-model: its scenario/``collide`` name, unit, the allowed range
    (``minimum`` inclusive unless ``strict``; ``maximum`` inclusive or None) and what it is.
    ``default`` None: required when the sub-model is chosen."""

    name: str
    unit: str
    description: str
    minimum: float = 0.0
    strict: bool = False
    maximum: float | None = None
    default: float | None = None

    def check(self, value: Any, where: str) -> float:
        """``value`` as a float, or ValueError naming ``where``, the value and the allowed range."""
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{where} = {value!r}: expected a number ({self.unit})") from None
        ok = math.isfinite(v) and (v > self.minimum if self.strict else v >= self.minimum)
        if self.maximum is not None:
            ok = ok and v <= self.maximum
        if not ok:
            lo = f"> {self.minimum:g}" if self.strict else f">= {self.minimum:g}"
            hi = f" and <= {self.maximum:g}" if self.maximum is not None else ""
            raise ValueError(f"{where} = {value!r} is out of range: allowed {lo}{hi} (finite; unit {self.unit})")
        return v


@dataclass(frozen=True)
class SubModel:
    """One sub-model (see the module docstring for the scalar signatures per ``kind``).

    ``coefficients(values, ctx)`` -> tuple of floats for the scalar function: ``values`` maps
    each of ``parameters``' names to its resolved float (defaults filled in), ``ctx`` is a
    :class:`Context` (the interaction's E*, G*, restitution, friction and the other chosen
    sub-models' names). ``lammps``: the ``pair_style granular`` words, a template formatted
    with the parameter values, E (Pa), nu, damp (the damping model's LAMMPS coefficient) and e;
    None: LAMMPS lacks it (refused by name on ``--engine lammps``)."""

    kind: str
    name: str
    description: str
    formula: str
    parameters: tuple[Parameter, ...]
    coefficients: Callable[[dict, Any], tuple]
    scalar: Callable
    reference: Callable
    history: int = 0
    # how many of its history floats (the first ones) change sign when the contact is seen from
    # the other body: the tangential slip and epsd's spring torque (3); sds's rolling
    # displacement R*(ω_i − ω_j) × n, the twist angle and mindlin_rescale's a_prev do not (the
    # swap i ↔ j also turns n), so 0 there. The engines' history transfers negate these floats
    # when a re-sort swaps the order of the pair (ModelChoice.flip_mask)
    history_flips: int = 0
    lammps: str | None = None
    separation: Callable | None = None  # normal models only (None: 0)
    adhesive: bool = False  # normal models with their own adhesion (dmt, jkr)
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Context:
    """What a sub-model's coefficients may depend on besides its own parameters: the effective
    moduli of the interaction (E*, G* Pa), its restitution e and Coulomb friction μ, and the
    names of the chosen sub-models ({kind: name})."""

    e_star: float
    g_star: float
    restitution: float
    friction: float
    chosen: dict


SUBMODELS: dict[str, dict[str, SubModel]] = {k: {} for k in KINDS}


def register_submodel(sm: SubModel) -> SubModel:
    """Add (or replace) a sub-model under (kind, name); returns it."""
    if sm.kind not in SUBMODELS:
        raise ValueError(f"sub-model kind {sm.kind!r}: expected one of {', '.join(KINDS)}")
    SUBMODELS[sm.kind][sm.name] = sm
    return sm


def unregister_submodel(kind: str, name: str) -> None:
    SUBMODELS.get(kind, {}).pop(name, None)


def submodel_names(kind: str) -> tuple[str, ...]:
    _load()
    return tuple(SUBMODELS[kind])


def get_submodel(kind: str, name: str) -> SubModel:
    """The registered sub-model; ValueError listing the allowed names of that kind otherwise."""
    _load()
    if kind not in SUBMODELS:
        raise ValueError(f"sub-model kind {kind!r}: expected one of {', '.join(KINDS)}")
    try:
        return SUBMODELS[kind][name]
    except KeyError:
        allowed = ", ".join(repr(n) for n in SUBMODELS[kind])
        raise ValueError(f"contact.{kind} = {name!r}: expected one of {allowed}") from None


_BUILTIN = (
    "normal_hooke",
    "normal_hertz",
    "normal_hertz_material",
    "normal_dmt",
    "normal_jkr",
    "damping_velocity",
    "damping_mass_velocity",
    "damping_viscoelastic",
    "damping_tsuji",
    "damping_coeff_restitution",
    "tangential_linear_nohistory",
    "tangential_linear_history",
    "tangential_mindlin",
    "tangential_mindlin_rescale",
    "rolling_none",
    "rolling_sds",
    "rolling_epsd",
    "twisting_none",
    "twisting_marshall",
    "twisting_sds",
    "cohesion_none",
    "cohesion_sjkr",
)
_loaded = False


def _load() -> None:
    """Import the built-in sub-model modules (each registers itself) and the plugins."""
    global _loaded
    if not _loaded:
        import importlib

        _loaded = True
        for mod in _BUILTIN:
            importlib.import_module(f"{__name__}.{mod}")
        from ...plugins import load_plugins

        load_plugins()
