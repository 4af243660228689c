"""The contact-law registry: one entry per law name (as LAMMPS GRANULAR's sub-model register).

A :class:`ContactLaw` holds everything the rest of hopperflow needs to know about a law:

- ``parameters(pair, reference, contact)``: its constants for one interaction, from the
  material pair (:class:`hopperflow.model.materials.MaterialPair`; "wall value, else particle value"
  is already resolved there), the reference impact of that contact kind (m_eff, r_eff,
  impact_speed: what hertz_history calibrates its damping at) and the scenario's ``contact``
  section;
- ``pack(params)``: the float vector the kernels read, ``[kernel id, p1, …, p6, μ]``;
- ``reference(params, …)``: its NumPy twin (vectorised, for the tests);
- ``effective_modulus(pair, contact)``: E* (Pa) with the elastic normal force (4/3) E* √R* δ^{3/2}
  (or its equivalent), for the time step (:mod:`hopperflow.model.timestep`) and ``collide``;
- ``scalar``: the law's portable scalar force function with the signature of
  :func:`hopperflow.model.contact.laws._contact_force`, or None for the built-in laws (which share the
  compiled dispatcher ``contact_force`` and its cached kernels). A law with its own ``scalar``
  gets kernels compiled for it (:func:`hopperflow.engines.native.kernels.specialise`).

The scenario's allowed ``contact.law`` names, the CLI's ``--law`` choices and ``collide`` come
from :data:`LAWS`. A new law is one class (or instance) and one :func:`register_law` call.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import materials as mat
from . import laws as _laws
from .reference import Contacts, reference_contact_force


@dataclass(frozen=True)
class ContactLaw:
    """A contact law: see the module docstring for each field."""

    name: str
    kernel_id: int
    description: str
    parameters: Callable[..., Any]
    pack: Callable[[Any], np.ndarray]
    reference: Callable[..., tuple]
    effective_modulus: Callable[..., float]  # (pair, contact=None) -> E* (Pa)
    scalar: Callable | None = None  # portable scalar force function (None: built-in dispatcher)


LAWS: dict[str, ContactLaw] = {}


def register_law(law: ContactLaw) -> ContactLaw:
    """Add (or replace) a law under its name; returns it."""
    LAWS[law.name] = law
    return law


def unregister_law(name: str) -> None:
    LAWS.pop(name, None)


def law_names() -> tuple[str, ...]:
    """The registered laws' names, the plugins' included (:mod:`hopperflow.plugins`)."""
    from ..plugins import load_plugins

    load_plugins()
    return tuple(LAWS)


def get_law(name: str) -> ContactLaw:
    """The registered law ``name``; ValueError naming the allowed ones otherwise."""
    from ..plugins import load_plugins

    load_plugins()
    try:
        return LAWS[name]
    except KeyError:
        raise ValueError(f"contact.law = {name!r}: expected one of {', '.join(repr(n) for n in LAWS)}") from None


# --------------------------------------------------------------------------- built-in laws


def _builtin_parameters(name: str):
    def parameters(pair: mat.MaterialPair, reference=None, contact=None) -> mat.LawParameters:
        """``reference``: the reference impact of this contact kind, {"m_eff" kg, "r_eff" m,
        "impact_speed" m/s} (hertz_history calibrates γ_n at it; see model/contact/calibration.py)."""
        constants = mat.HertzHistoryConstants()
        if contact is not None:
            constants = mat.HertzHistoryConstants(
                kn=contact.kn,
                kt=contact.kt,
                gamma_n=contact.gamma_n,
                gamma_t=contact.gamma_t,
                tangential_damping=contact.tangential_damping,
            )
        impact = None
        if name == "hertz_history" and reference is not None:
            impact = mat.ReferenceImpact(reference["m_eff"], reference["r_eff"], reference["impact_speed"])
        return mat.law_parameters(name, pair, reference=impact, constants=constants)

    return parameters


def _builtin_reference(name: str):
    def reference(params: mat.LawParameters, n, delta, r_eff, m_eff, vrel, hist, dt):
        d = dict(
            kn=params.kn,
            kt=params.kt,
            gamma_n=params.gamma_n,
            gamma_t=params.gamma_t,
            e_star=params.e_star,
            g_star=params.g_star,
            beta=params.beta,
            mu=params.mu,
        )
        return reference_contact_force(name, d, Contacts(n, delta, r_eff, m_eff, vrel, hist), dt)

    return reference


def _hertz_history_modulus(pair: mat.MaterialPair, contact=None) -> float:
    """0.75 k_n: gran/hertz/history uses the same k_n at walls (explicit or from E, ν)."""
    kn = (
        contact.kn
        if contact is not None and contact.kn is not None
        else mat.hertz_history_stiffness(pair.E, pair.nu)[0]
    )
    return 0.75 * kn


register_law(
    ContactLaw(
        "hertz_mindlin",
        _laws.LAW_HERTZ_MINDLIN,
        "Hertz normal force, Mindlin no-slip tangential stiffness, damping from the restitution",
        _builtin_parameters("hertz_mindlin"),
        mat.LawParameters.pack,
        _builtin_reference("hertz_mindlin"),
        lambda pair, contact=None: mat.effective_modulus(pair.E, pair.nu, pair.E2, pair.nu2),
    )
)
register_law(
    ContactLaw(
        "hertz_history",
        _laws.LAW_HERTZ_HISTORY,
        "LAMMPS gran/hertz/history: a = sqrt(δR*), F_n = a(k_n δ − m*γ_n v_n), F_t = −a(k_t s + m*γ_t v_t)",
        _builtin_parameters("hertz_history"),
        mat.LawParameters.pack,
        _builtin_reference("hertz_history"),
        _hertz_history_modulus,
    )
)


# --------------------------------------------------------------------------- composed (docs/physics.md, contact sub-models)

LAW_COMPOSED = 100  # not a kernel id of contact_force: composed models have their own kernels


def _composed_modulus(pair: mat.MaterialPair, contact=None) -> float:
    """E* (Pa) of the Hertzian normal models for the time step: the material's, or 0.75 k_n for
    ``hertz`` (F = k_n √R* δ^{3/2}); ``hooke`` (no E*) is given the material's too, the time
    step's Rayleigh-time bound applying as for every model."""
    if contact is not None and getattr(contact, "normal", None) == "hertz" and contact.normal_stiffness:
        return 0.75 * float(contact.normal_stiffness)
    return mat.effective_modulus(pair.E, pair.nu, pair.E2, pair.nu2)


def _composed_parameters(pair, reference=None, contact=None):
    raise ValueError(
        "contact.law = 'composed': its constants come from contact.model.scenario_coefficients(s) "
        "(the wall's sub-model values need the whole material section)"
    )


def _composed_reference(params, n, delta, r_eff, m_eff, vrel, hist, dt):
    raise ValueError("contact.law = 'composed': use contact.model.reference_model(choice, ...)")


register_law(
    ContactLaw(
        "composed",
        LAW_COMPOSED,
        "a model composed of sub-models: contact.normal, damping, tangential, rolling, twisting, cohesion",
        _composed_parameters,
        lambda cm: np.asarray(cm, dtype=np.float64),
        _composed_reference,
        _composed_modulus,
    )
)
