"""A composed contact model (docs/physics.md, contact sub-models, :mod:`hopperflow.model.contact.model`) as LAMMPS commands:
``pair_style granular`` with ``pair_coeff * * <normal> … damping … tangential … rolling …
twisting …`` and the same model for ``fix wall/gran`` / ``fix wall/gran/region granular``.

Each sub-model's words come from its ``lammps`` template (contact/submodels/*.py), formatted
with its parameter values, E and ν of the material, the damping model's coefficient (the
restitution for tsuji and coeff_restitution, contact.normal_damping otherwise) and μ.
Walls: LAMMPS mixes a wall from the fix's (E, ν) alone (E/(2(1−ν²))), so the wall gets
E' = 2(1−ν²)E*_wall, which reproduces our E*_wall, and mindlin's k_t = 8G*_wall explicitly.

Refused by name (ValueError) for ``--engine lammps``: a sub-model LAMMPS lacks (``lammps`` None:
rolling epsd, cohesion sjkr) and twisting marshall with a mindlin tangential model (LAMMPS's
marshall takes the tangential k as given, Pa for mindlin, where ours takes k_t a, N/m).
"""

from __future__ import annotations

import math

from ...model import materials as mat
from ...model.contact.model import choice_of


def _g(x: float) -> str:
    return f"{x:.12g}"


def unsupported(choice) -> list[str]:
    """The reasons this composed model cannot be written for LAMMPS (empty: it can)."""
    out = []
    sms = choice.submodels()
    for kind, sm in sms.items():
        if sm.lammps is None:
            out.append(f"contact.{kind} = {sm.name!r}: LAMMPS has no such sub-model")
    if choice.damping in ("tsuji", "coeff_restitution") and sms["normal"].adhesive:
        out.append(
            f"contact.damping = {choice.damping!r} with the adhesive contact.normal = {choice.normal!r}: LAMMPS "
            "refuses it (use damping velocity, mass_velocity or viscoelastic)"
        )
    if choice.damping == "tsuji":
        out.append(
            "contact.damping = 'tsuji': LAMMPS 2025.7.22 (the version hopperflow runs) lacks the sqrt(2) "
            "effective-mass factor of its later sources and ours, so its restitution differs by ~10 %; use "
            "coeff_restitution"
        )
    if choice.twisting == "marshall" and choice.tangential in ("mindlin", "mindlin_rescale"):
        out.append(
            "contact.twisting = 'marshall' with a mindlin tangential model: LAMMPS's marshall uses the "
            "tangential k (Pa) where ours uses k_t a (N/m); use tangential linear_history or twisting sds"
        )
    return out


def model_words(choice, values: dict, E: float, nu: float, restitution: float, friction: float, kt_wall=None) -> str:
    """The sub-model words after ``pair_coeff * *`` (or ``granular`` in a wall fix)."""
    bad = unsupported(choice)
    if bad:
        raise ValueError("--engine lammps: " + "; ".join(bad))
    sms = choice.submodels()
    damp_field = sms["damping"].extra.get("damp", "restitution")
    damp = restitution if damp_field == "restitution" else values.get(damp_field, 0.0)
    fmt = dict(values, E=E, nu=nu, damp=damp, e=restitution, friction=friction)
    k = values.get("tangential_stiffness", -1.0)
    fmt["tangential_stiffness_lammps"] = _g(kt_wall) if kt_wall is not None else ("NULL" if k < 0 else _g(k))
    words = [sms["normal"].lammps.format(**fmt), sms["damping"].lammps, sms["tangential"].lammps.format(**fmt)]
    for kind in ("rolling", "twisting"):
        if sms[kind].lammps:
            words.append(sms[kind].lammps.format(**fmt))
    return " ".join(words)


def composed_commands(s) -> tuple[str, str, str]:
    """(pair_style line, pair_coeff line, wall fix arguments) of a composed scenario ``s`` (a
    resolved :class:`hopperflow.model.setup.Setup`, whose ``contact.model`` is the choice, or a
    scenario) (:func:`hopperflow.engines.lammps.laws.law_commands` wraps them in its ``LawCommands``)."""
    choice = getattr(s.contact, "model", None) or choice_of(s.contact, s.material)
    if choice is None:
        raise ValueError(f"contact.law = {s.contact.law!r} is not a composed model")
    m = s.material
    pp = choice.resolved(wall=False)
    pw = choice.resolved(wall=True)
    Ew, nuw, ew, muw = m.wall_values()
    nu = m.poisson_ratio
    kt_pair = None
    if choice.tangential in ("mindlin", "mindlin_rescale") and choice.normal in ("hooke", "hertz"):
        # LAMMPS's mindlin k_t = NULL needs a material normal model: give 8 G* explicitly
        g_pair = mat.effective_shear_modulus(m.youngs_modulus, nu, m.youngs_modulus, nu)
        kt_pair = 8.0 * g_pair if pp.get("tangential_stiffness", -1.0) < 0 else pp["tangential_stiffness"]
    coeff = model_words(choice, pp, m.youngs_modulus, nu, m.restitution, m.friction, kt_pair)
    e_star_w = mat.effective_modulus(m.youngs_modulus, nu, Ew, nuw)
    g_star_w = mat.effective_shear_modulus(m.youngs_modulus, nu, Ew, nuw)
    kt_wall = None
    if choice.tangential in ("mindlin", "mindlin_rescale"):
        kt_wall = 8.0 * g_star_w if pw.get("tangential_stiffness", -1.0) < 0 else pw["tangential_stiffness"]
    wall = "granular " + model_words(choice, pw, 2.0 * (1.0 - nu * nu) * e_star_w, nu, ew, muw, kt_wall)
    if not math.isfinite(e_star_w):
        raise ValueError("--engine lammps: a rigid wall cannot be written for LAMMPS's wall mixing")
    return "pair_style granular", f"pair_coeff * * {coeff}", wall
