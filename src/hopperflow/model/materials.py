"""Derived contact parameters and time scales (docs/spec.md §3, §4). SI units throughout.

Notation: E* effective Young's modulus (Pa), G* effective shear modulus (Pa), R* effective radius
(m), m* effective mass (kg), e normal restitution, β = ln e / sqrt(ln²e + π²) (≤ 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

GRAVITY = 9.81  # m/s², along −z (docs/spec.md)

# the kernel ids of the built-in laws are defined once, with the laws (model/contact/laws.py)
from .contact.laws import LAW_HERTZ_HISTORY, LAW_HERTZ_MINDLIN  # noqa: E402


@dataclass(frozen=True)
class MaterialPair:
    """The two bodies of one kind of interaction: body 1 (E, ν) against body 2 (E2, ν2), with the
    interaction's restitution and friction. Built by :class:`hopperflow.model.scenario.Material`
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


def funnel_gamma_n(kn: float, e: float, reference_mass: float) -> float:
    """γ_n from a restitution coefficient as LAMMPS's ``in.granregion.funnel`` does (1/(m·s)).

    It is the exact relation of a *linear* spring–dashpot of stiffness k_n (taken numerically,
    though k_n is in Pa here) between two spheres of mass ``reference_mass`` (m_eff = m/2):
    a = (2 ln e / π)², γ_n = sqrt(2 a k_n / (m (1 + a/4))). For the Hertzian law it is far off
    (e = 0.5 in, 0.956 out for d = 0.1 m at 1 m/s): kept for reference only, not used; see
    :func:`hertz_history_gamma_n`.
    """
    if e >= 1.0:
        return 0.0
    a = (2.0 * math.log(e) / math.pi) ** 2
    return math.sqrt(2.0 * a * kn / (reference_mass * (1.0 + 0.25 * a)))


# ----------------------------------------------------------------- hertz_history restitution
#
# gran/hertz/history's normal force F_n = sqrt(R* δ) (k_n δ + m* γ_n dδ/dt) makes the head-on
# collision m* δ'' = −F_n, δ(0) = 0, δ'(0) = v. With δ = δ0 x, t = (δ0/v) τ and
# δ0 = (m* v² / (√R* k_n))^(2/5) it becomes the one-parameter problem
#     x'' = −x^(3/2) − c x^(1/2) x',  x(0) = 0, x'(0) = 1,  c = √R* γ_n δ0^(3/2) / v,
# whose rebound speed −x'(τ_end) at the return to x = 0 is the restitution e(c) (Hertz with a
# dashpot ∝ √δ has no closed form; e falls from 1 at c = 0). So e depends on the impact only
# through c ∝ γ_n R*^(1/5) m*^(3/5) v^(1/5) / k_n^(3/5): γ_n is calibrated per contact kind
# (m*, R*) at a reference speed, by a root find of e(c) = e_input (cached per e).


@lru_cache(maxsize=256)
def hertz_history_restitution_of(c: float) -> float:
    """e(c) of the dimensionless damped Hertz impact above (solved to rtol 1e-10; 0 when the
    sphere does not come back to x = 0 within τ = 200, i.e. it sticks)."""
    from scipy.integrate import solve_ivp

    if c <= 0.0:
        return 1.0

    def rhs(_tau, y):
        x = max(y[0], 0.0)
        sx = math.sqrt(x)
        return (y[1], -x * sx - c * sx * y[1])

    def back(_tau, y):
        return y[0]

    back.terminal = True  # type: ignore[attr-defined]
    back.direction = -1.0  # type: ignore[attr-defined]
    sol = solve_ivp(
        rhs, (0.0, 200.0), (0.0, 1.0), method="DOP853", rtol=1e-10, atol=1e-13, events=back, first_step=1e-6
    )
    if not len(sol.t_events[0]):
        return 0.0
    return float(-sol.y_events[0][0][1])


@lru_cache(maxsize=256)
def hertz_history_damping_number(e: float) -> float:
    """The c with e(c) = e (Brent root find on :func:`hertz_history_restitution_of`)."""
    from scipy.optimize import brentq

    if not 0.0 < e <= 1.0:
        raise ValueError(f"restitution = {e!r}: allowed range (0, 1]")
    if e >= 1.0:
        return 0.0
    hi = 1.0
    while hertz_history_restitution_of(hi) > e:
        hi *= 2.0
        if hi > 1e6:
            raise ValueError(f"restitution = {e!r} is too small to calibrate for hertz_history")
    return float(brentq(lambda c: hertz_history_restitution_of(c) - e, 0.0, hi, xtol=1e-13, rtol=1e-12))


def _hertz_history_scale(kn: float, m_eff: float, r_eff: float, speed: float) -> float:
    """√R* δ0^(3/2) / v (m·s), so that c = γ_n × it (γ_n in 1/(m·s))."""
    if not (kn > 0 and m_eff > 0 and r_eff > 0 and speed > 0):
        raise ValueError(
            f"hertz_history calibration needs kn, m_eff, r_eff, speed > 0; got {kn!r}, {m_eff!r}, {r_eff!r}, {speed!r}"
        )
    d0 = (m_eff * speed * speed / (math.sqrt(r_eff) * kn)) ** 0.4
    return math.sqrt(r_eff) * d0**1.5 / speed


def hertz_history_gamma_n(kn: float, e: float, m_eff: float, r_eff: float, speed: float) -> float:
    """γ_n (1/(m·s)) for which a gran/hertz/history head-on impact of effective mass m_eff (kg)
    and radius r_eff (m) at relative normal speed ``speed`` (m/s) rebounds with restitution e."""
    return hertz_history_damping_number(float(e)) / _hertz_history_scale(kn, m_eff, r_eff, speed)


def hertz_history_effective_restitution(kn: float, gamma_n: float, m_eff: float, r_eff: float, speed: float) -> float:
    """Restitution of a gran/hertz/history head-on impact with these constants (inverse of
    :func:`hertz_history_gamma_n`)."""
    return hertz_history_restitution_of(float(gamma_n * _hertz_history_scale(kn, m_eff, r_eff, speed)))


def paper_gamma_n(kn: float, e: float, m_eff: float) -> float:
    """The paper's printed formula γ_n = 10 sqrt(4 m_eff k_n / (1 + (π/ln e)²)).

    Kept for reference only: it has units of kg^½·Pa^½, not the 1/(m·s) that
    ``gran/hertz/history`` multiplies by m_eff, so it is not used by any preset (docs/spec.md §3).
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
            v = [
                self.law,
                self.e_star,
                self.g_star,
                self.beta,
                0.0,
                math.sqrt(2.0 * self.e_star),
                math.sqrt(8.0 * self.g_star),
                self.mu,
            ]
        return np.asarray(v, dtype=np.float64)


@dataclass(frozen=True)
class ReferenceImpact:
    """The head-on impact at which hertz_history's γ_n is calibrated: effective mass ``m_eff``
    (kg), effective radius ``r_eff`` (m) and relative normal speed ``impact_speed`` (m/s)."""

    m_eff: float
    r_eff: float
    impact_speed: float


@dataclass(frozen=True)
class HertzHistoryConstants:
    """Explicit hertz_history constants, each overriding the derived one when given: ``kn``,
    ``kt`` (Pa), ``gamma_n``, ``gamma_t`` (1/(m·s); γ_t defaults to γ_n/2), and
    ``tangential_damping`` (False: γ_t = 0)."""

    kn: float | None = None
    kt: float | None = None
    gamma_n: float | None = None
    gamma_t: float | None = None
    tangential_damping: bool = True


def law_parameters(
    law: str,
    pair: MaterialPair,
    *,
    reference: ReferenceImpact | None = None,
    constants: HertzHistoryConstants = HertzHistoryConstants(),
) -> LawParameters:
    """Constants of ``law`` for the interaction ``pair``: body (E, ν) against body (E2, ν2)
    (E2 = inf: rigid), with its restitution e and friction μ. For hertz_history, γ_n is
    calibrated so that the ``reference`` head-on impact rebounds with restitution e
    (:func:`hertz_history_gamma_n`); explicit hertz_history ``constants`` override the derived
    ones (γ_t defaults to γ_n/2)."""
    E, nu, e, mu = pair.E, pair.nu, pair.restitution, pair.friction
    if law == "hertz_history":
        kn_d, kt_d = hertz_history_stiffness(E, nu)
        kn_v = constants.kn if constants.kn is not None else kn_d
        kt_v = constants.kt if constants.kt is not None else kt_d
        if not kt_v > 0:
            raise ValueError(f"contact.kt = {kt_v!r}: allowed range kt > 0 Pa (the Coulomb rescale divides by kt)")
        if constants.gamma_n is not None:
            gn = constants.gamma_n
        elif reference is None:
            raise ValueError("hertz_history: give gamma_n, or m_eff, r_eff and impact_speed to calibrate it")
        else:
            gn = hertz_history_gamma_n(kn_v, e, reference.m_eff, reference.r_eff, reference.impact_speed)
        gt = constants.gamma_t if constants.gamma_t is not None else 0.5 * gn
        if not constants.tangential_damping:
            gt = 0.0
        return LawParameters(LAW_HERTZ_HISTORY, kn=kn_v, kt=kt_v, gamma_n=gn, gamma_t=gt, mu=mu)
    if law == "hertz_mindlin":
        return LawParameters(
            LAW_HERTZ_MINDLIN,
            e_star=effective_modulus(E, nu, pair.E2, pair.nu2),
            g_star=effective_shear_modulus(E, nu, pair.E2, pair.nu2),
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
