"""Derived contact parameters and time scales (SPEC §3, §4). SI units throughout.

Notation: E* effective Young's modulus (Pa), G* effective shear modulus (Pa), R* effective radius
(m), m* effective mass (kg), e normal restitution, β = ln e / sqrt(ln²e + π²) (≤ 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GRAVITY = 9.81  # m/s², along −z (SPEC)

# the kernel ids of the built-in laws are defined once, with the laws (contact/laws.py)
from .contact.laws import LAW_HERTZ_HISTORY, LAW_HERTZ_MINDLIN  # noqa: E402

LAW_IDS = {"hertz_history": LAW_HERTZ_HISTORY, "hertz_mindlin": LAW_HERTZ_MINDLIN}


@dataclass(frozen=True)
class MaterialPair:
    """The two bodies of one kind of interaction: body 1 (E, ν) against body 2 (E2, ν2), with the
    interaction's restitution and friction. Built by :class:`hopperflow.scenario.Material`
    (``particle_pair()``, ``wall_pair()``), where "wall value, else particle value" is resolved.
    E in Pa; E2 = inf is a rigid body."""

    E: float
    nu: float
    restitution: float
    friction: float
    E2: float
    nu2: float


def effective_modulus(E1: float, nu1: float, E2: float = math.inf, nu2: float = 0.0) -> float:
    """E* from 1/E* = (1 − ν1²)/E1 + (1 − ν2²)/E2 (Pa). E2 = inf is a rigid body."""
    inv = (1.0 - nu1 * nu1) / E1 + (0.0 if math.isinf(E2) else (1.0 - nu2 * nu2) / E2)
    return 1.0 / inv


def effective_shear_modulus(E1: float, nu1: float, E2: float = math.inf, nu2: float = 0.0) -> float:
    """G* from 1/G* = 2(2 − ν1)(1 + ν1)/E1 + 2(2 − ν2)(1 + ν2)/E2 (Pa) (Mindlin 1949)."""
    inv = 2.0 * (2.0 - nu1) * (1.0 + nu1) / E1
    if not math.isinf(E2):
        inv += 2.0 * (2.0 - nu2) * (1.0 + nu2) / E2
    return 1.0 / inv


def damping_beta(e: float) -> float:
    """β = ln e / sqrt(ln² e + π²); 0 for e = 1 (no damping)."""
    if e >= 1.0:
        return 0.0
    le = math.log(e)
    return le / math.sqrt(le * le + math.pi * math.pi)


def shear_modulus(E: float, nu: float) -> float:
    """G = E / (2 (1 + ν)) (Pa)."""
    return E / (2.0 * (1.0 + nu))


def hertz_history_stiffness(E: float, nu: float) -> tuple[float, float]:
    """The paper's k_n = 4G/(3(1 − ν)), k_t = 4G/(2 − ν) (Pa), G = E/(2(1 + ν))."""
    G = shear_modulus(E, nu)
    return 4.0 * G / (3.0 * (1.0 - nu)), 4.0 * G / (2.0 - nu)


def hertz_history_gamma_n(kn: float, e: float, reference_mass: float) -> float:
    """γ_n from a restitution coefficient as LAMMPS's ``in.granregion.funnel`` does (1/(m·s)).

    It is the exact relation of a *linear* spring–dashpot of stiffness k_n (taken numerically,
    though k_n is in Pa here) between two spheres of mass ``reference_mass`` (m_eff = m/2):
    a = (2 ln e / π)², γ_n = sqrt(2 a k_n / (m (1 + a/4))). For the Hertzian law it only
    approximates e; ``hopperflow collide`` measures the actual restitution.
    """
    if e >= 1.0:
        return 0.0
    a = (2.0 * math.log(e) / math.pi) ** 2
    return math.sqrt(2.0 * a * kn / (reference_mass * (1.0 + 0.25 * a)))


def paper_gamma_n(kn: float, e: float, m_eff: float) -> float:
    """The paper's printed formula γ_n = 10 sqrt(4 m_eff k_n / (1 + (π/ln e)²)).

    Kept for reference only: it has units of kg^½·Pa^½, not the 1/(m·s) that
    ``gran/hertz/history`` multiplies by m_eff, so it is not used by any preset (SPEC §3).
    """
    if e >= 1.0:
        return 0.0
    return 10.0 * math.sqrt(4.0 * m_eff * kn / (1.0 + (math.pi / math.log(e)) ** 2))


@dataclass(frozen=True)
class LawParameters:
    """Contact-law constants for one interaction (particle–particle or particle–wall).

    hertz_history (LAMMPS gran/hertz/history): kn, kt in Pa; gamma_n, gamma_t in 1/(m·s); mu.
    hertz_mindlin: E* and G* in Pa, β (≤ 0), mu.
    Packed as a float vector for the kernels: [law, p1..p6, mu]; for hertz_mindlin p5 = sqrt(2E*),
    p6 = sqrt(8G*) (precomputed for the kernels).
    """

    law: int
    kn: float = 0.0
    kt: float = 0.0
    gamma_n: float = 0.0
    gamma_t: float = 0.0
    e_star: float = 0.0
    g_star: float = 0.0
    beta: float = 0.0
    mu: float = 0.0

    def pack(self) -> np.ndarray:
        if self.law == LAW_HERTZ_HISTORY:
            v = [self.law, self.kn, self.kt, self.gamma_n, self.gamma_t, 0.0, 0.0, self.mu]
        else:
            v = [self.law, self.e_star, self.g_star, self.beta, 0.0,
                 math.sqrt(2.0 * self.e_star), math.sqrt(8.0 * self.g_star), self.mu]
        return np.asarray(v, dtype=np.float64)


def law_parameters(
    law: str,
    E: float,
    nu: float,
    e: float,
    mu: float,
    *,
    E2: float | None = None,
    nu2: float | None = None,
    reference_mass: float = 1.0,
    kn: float | None = None,
    kt: float | None = None,
    gamma_n: float | None = None,
    gamma_t: float | None = None,
    tangential_damping: bool = True,
) -> LawParameters:
    """Constants of ``law`` for a body of (E, ν) against one of (E2, ν2) (E2 = inf: rigid; None:
    the same material). ``reference_mass`` (kg) is the sphere mass the hertz_history damping is
    derived for. Explicit hertz_history constants override the derived ones."""
    E2 = E if E2 is None else E2
    nu2 = nu if nu2 is None else nu2
    if law == "hertz_history":
        kn_d, kt_d = hertz_history_stiffness(E, nu)
        kn_v = kn if kn is not None else kn_d
        kt_v = kt if kt is not None else kt_d
        gn = gamma_n if gamma_n is not None else hertz_history_gamma_n(kn_v, e, reference_mass)
        gt = gamma_t if gamma_t is not None else 0.5 * gn
        if not tangential_damping:
            gt = 0.0
        return LawParameters(LAW_HERTZ_HISTORY, kn=kn_v, kt=kt_v, gamma_n=gn, gamma_t=gt, mu=mu)
    if law == "hertz_mindlin":
        return LawParameters(
            LAW_HERTZ_MINDLIN,
            e_star=effective_modulus(E, nu, E2, nu2),
            g_star=effective_shear_modulus(E, nu, E2, nu2),
            beta=damping_beta(e),
            mu=mu,
        )
    raise ValueError(f"contact.law = {law!r}: expected 'hertz_mindlin' or 'hertz_history'")


# --------------------------------------------------------------------------- time scales


def rayleigh_time(radius: float, density: float, E: float, nu: float) -> float:
    """Rayleigh time T_R = π r sqrt(ρ/G) / (0.1631 ν + 0.8766) (s) (Li et al. 2005)."""
    G = shear_modulus(E, nu)
    return math.pi * radius * math.sqrt(density / G) / (0.1631 * nu + 0.8766)


def hertz_max_overlap(m_eff: float, r_eff: float, e_star: float, speed: float) -> float:
    """Peak overlap of an elastic Hertz impact, δ_max = (15 m* v² / (16 E* √R*))^(2/5) (m)."""
    return (15.0 * m_eff * speed * speed / (16.0 * e_star * math.sqrt(r_eff))) ** 0.4


def hertz_contact_time(m_eff: float, r_eff: float, e_star: float, speed: float) -> float:
    """Elastic Hertz contact duration t_c = 2.94328 δ_max / v (s) (Johnson 1985, §11.1)."""
    return 2.9432773 * hertz_max_overlap(m_eff, r_eff, e_star, speed) / speed


def hertz_max_force(m_eff: float, r_eff: float, e_star: float, speed: float) -> float:
    """Peak force of an elastic Hertz impact, (4/3) E* √R* δ_max^(3/2) (N)."""
    d = hertz_max_overlap(m_eff, r_eff, e_star, speed)
    return 4.0 / 3.0 * e_star * math.sqrt(r_eff) * d**1.5


def sphere_mass(diameter: float, density: float) -> float:
    return density * math.pi / 6.0 * diameter**3
