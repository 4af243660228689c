"""Our two contact laws as LAMMPS commands, with the same constants as the native engine.

hertz_history → ``pair_style gran/hertz/history kn kt γn γt μ dampflag`` and
``fix wall/gran/region hertz/history …`` (constants from
:func:`hopperflow.model.contact.calibration.scenario_law_parameters`, the native engine's: γ_n of the
pair and of the wall each calibrated to the input restitution at the reference impact).
LAMMPS computes, per contact, with a = sqrt(δ R*):
    F_n = a (k_n δ − m* γ_n v_n),   F_t = −a (k_t s + m* γ_t v_t),  |F_t| ≤ μ|F_n| —
exactly :func:`hopperflow.model.contact.laws.contact_force` (law 0).

hertz_mindlin → ``pair_style granular`` with
``hertz/material E e ν damping coeff_restitution tangential mindlin k x_t μ``. LAMMPS's pieces
(GRANULAR package, gran_sub_mod_*.cpp):
    normal     F_ne = (4/3) E* a δ, E* = 1/((1−ν²)/E + (1−ν²)/E) for pairs, E/(2(1−ν²)) at walls
               (the wall is taken to be of the same E, ν as the coefficients given to the fix)
    damping    coeff_restitution with a Hertzian normal model: η = −sqrt(3/2)·2sqrt(5/6)·ln e /
               sqrt(π² + ln²e) and prefactor η·sqrt(m* F_ne/δ) = 2sqrt(5/6)|β| sqrt(S_n m*), with
               S_n = 2E*a — identical to our normal damping.
    tangential mindlin: S_t = k·a with k = 8G* (k = NULL: G* = E/(4(2−ν)(1+ν)) from the material),
               history s += v_t dt (rotated onto the tangent plane keeping |s|), F_t = −S_t s −
               x_t·(normal damping prefactor)·v_t, capped at μ|F_n,total|.
So LAMMPS's tangential damping is x_t·2sqrt(5/6)|β| sqrt(S_n m*), ours 2sqrt(5/6)|β| sqrt(S_t m*):
they coincide for x_t = sqrt(S_t/S_n) = sqrt(4G*/E*), which is what we pass (≈ 0.896 for ν = 0.33,
the same value for particle–particle and particle–rigid-or-same-material wall).

Walls, hertz_history: ``fix wall/gran/region hertz/history`` would be the paper's command, but in
LAMMPS 2025.7.22 (the GranularModel ``mindlin_classic`` sub-model it maps to) the Coulomb rescale
stores s = −(F_t,capped − F_damp)/k_t with the *unscaled* k_t instead of k_t·a, so after every
slip the stored displacement is ~a/1 m times too small and the wall friction force drops below
μF_n (measured: 13–18 % of the peak force in a 30° sphere–wall impact). We therefore write the
identical law with the granular sub-models ``hertz k_n γ_n damping viscoelastic tangential
mindlin k_t (γ_t/γ_n) μ`` — F_n = a(k_n δ − m γ_n v_n), F_t = −a(k_t s + m γ_t v_t) — which
reproduce our law to round-off. (pair gran/hertz/history is a separate, correct implementation.)

Walls of another material: LAMMPS mixes a wall from the fix's (E, ν) alone, so we pass
E' = 2(1−ν²)E*_wall (which reproduces our E*_wall) and the tangential k = 8G*_wall explicitly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ...model import materials as mat
from ...model.contact.calibration import wall_material  # noqa: F401  (re-exported)
from ...model.setup import SetupOrScenario
from .resolved import deck_setup


def _g(x: float) -> str:
    return f"{x:.12g}"


@dataclass(frozen=True)
class LawCommands:
    pair_style: str  # full pair_style line
    pair_coeff: str  # full pair_coeff line
    wall_args: str  # the fix wall/gran(/region) arguments before "region ID" / wallstyle
    params_pair: mat.LawParameters
    params_wall: mat.LawParameters
    xt_pair: float | None = None
    xt_wall: float | None = None


def scenario_law_parameters(s: SetupOrScenario) -> tuple[mat.LawParameters, mat.LawParameters]:
    """(particle–particle, particle–wall) constants: the native engine's, resolved once
    (:attr:`hopperflow.model.setup.Setup.contact`, from
    :func:`hopperflow.model.contact.calibration.scenario_law_parameters`; hertz_history: γ_n
    calibrated per contact kind so that a head-on impact at the reference speed rebounds with the
    input e). ``s``: a Setup or a scenario (resolved without a bed, :func:`.resolved.deck_setup`)."""
    c = deck_setup(s).contact
    return c.particle_particle.parameters, c.particle_wall.parameters


def mindlin_xt(p: mat.LawParameters) -> float:
    """LAMMPS's tangential damping ratio x_t that reproduces our sqrt(S_t m*) damping."""
    return math.sqrt(4.0 * p.g_star / p.e_star)


def law_commands(s: SetupOrScenario) -> LawCommands:
    """The pair and wall commands of ``s`` (a Setup or a scenario)."""
    s = deck_setup(s)
    if s.contact.law == "composed":  # docs/physics.md, contact sub-models: sub-models (engines/lammps/submodels.py)
        from .submodels import composed_commands

        style, coeff, wall = composed_commands(s)
        return LawCommands(style, coeff, wall, None, None)  # type: ignore[arg-type]
    pp, pw = scenario_law_parameters(s)
    if s.contact.law == "hertz_history":
        damp = 1 if s.contact.tangential_damping else 0
        args_p = f"{_g(pp.kn)} {_g(pp.kt)} {_g(pp.gamma_n)} {_g(pp.gamma_t)} {_g(pp.mu)} {damp}"
        # Walls: not "wall/gran/region hertz/history": in LAMMPS 2025.7.22 its Coulomb rescale
        # divides the stored displacement by the unscaled k_t instead of k_t·a (see module
        # docstring), so we give the same law through the granular sub-models, which are right.
        xt_w = pw.gamma_t / pw.gamma_n if pw.gamma_n > 0 else 0.0
        if pw.gamma_n == 0.0 and pw.gamma_t > 0.0:
            raise ValueError("contact.gamma_t > 0 with gamma_n = 0 cannot be expressed for LAMMPS walls")
        wall = (
            f"granular hertz {_g(pw.kn)} {_g(pw.gamma_n)} damping viscoelastic "
            f"tangential mindlin {_g(pw.kt)} {_g(xt_w)} {_g(pw.mu)}"
        )
        return LawCommands(f"pair_style gran/hertz/history {args_p}", "pair_coeff * *", wall, pp, pw, None, xt_w)
    m = s.material
    nu = m.poisson_ratio
    Ew, nuw, ew, muw = s.material.wall_values()
    xt_p, xt_w = mindlin_xt(pp), mindlin_xt(pw)
    coeff = (
        f"hertz/material {_g(m.youngs_modulus)} {_g(m.restitution)} {_g(nu)} "
        f"damping coeff_restitution tangential mindlin NULL {_g(xt_p)} {_g(m.friction)}"
    )
    # wall: E' such that LAMMPS's wall mixing E'/(2(1-ν²)) is our E*_wall; k_t = 8 G*_wall given
    e_prime = 2.0 * (1.0 - nu * nu) * pw.e_star
    wall = (
        f"granular hertz/material {_g(e_prime)} {_g(ew)} {_g(nu)} damping coeff_restitution "
        f"tangential mindlin {_g(8.0 * pw.g_star)} {_g(xt_w)} {_g(muw)}"
    )
    return LawCommands("pair_style granular", f"pair_coeff * * {coeff}", wall, pp, pw, xt_p, xt_w)
