"""A contact model composed of sub-models (docs/physics.md, contact sub-models; :mod:`.submodels`): the choice, its
validation, the per-interaction coefficients, one portable scalar function compiled from the
chosen sub-models only (no branch for the others), and its NumPy twin.

Coefficient vector ``cm`` (float64, :data:`N_COEF`): [0:2] normal, [2] damping, [3:6]
tangential (k_t, x_γ, μ), [6:9] rolling, [9:12] twisting, [12] cohesion.
History row ``h`` (float64, :data:`N_HIST` per contact): [0:4] tangential (mindlin_rescale uses
the 4th for a_prev), [4:7] rolling, [7] twisting, [8] the touch flag (jkr's beyond-contact).

The composed force, for a contact of body i with body j (a wall: j fixed), n from j to i:

  F_ne, a, k_nf, F_po = normal(δ, R*)          η = damping(m*, a, k_nf)
  F_coh = cohesion(δ, R*)                      F_n = F_ne − η v_n − F_coh
  F_crit = |F_ne + 2 F_po| (adhesive normal, LAMMPS) else |F_n + 2 F_coh|
  F_t = tangential(…, F_crit, v_t, h)          τ_r = rolling(R*, k_nf, F_crit, ω_i − ω_j, h)
  τ_tw = twisting(a, k_t, γ_t, μ, F_crit, (ω_i − ω_j)·n, h)
  force on i: F_n n + F_t; torque on i: −r_i n × F_t + τ_r + τ_tw n; on j: −F,
  −r_j n × F_t − τ_r − τ_tw n.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .submodels import KINDS, Context, get_submodel

N_COEF = 16
N_HIST = 9
H_TANGENTIAL, H_ROLLING, H_TWISTING, H_TOUCH = 0, 4, 7, 8
_SLOTS = {
    "normal": (0, 2),
    "damping": (2, 1),
    "tangential": (3, 3),
    "rolling": (6, 3),
    "twisting": (9, 3),
    "cohesion": (12, 1),
}

# the parameters a [contact] section / collide may give, with the sub-model kinds that use them
DEFAULTS = {"rolling": "none", "twisting": "none", "cohesion": "none"}


@dataclass(frozen=True)
class ModelChoice:
    """The chosen sub-model per kind (LAMMPS names) and the sub-model parameters' values
    (particle–particle; ``wall`` the wall's where they differ: "wall value, else particle
    value")."""

    normal: str = "hertz/material"
    damping: str = "coeff_restitution"
    tangential: str = "mindlin"
    rolling: str = "none"
    twisting: str = "none"
    cohesion: str = "none"
    values: dict = field(default_factory=dict)
    wall: dict = field(default_factory=dict)

    @property
    def chosen(self) -> dict:
        return {k: getattr(self, k) for k in KINDS}

    def key(self) -> tuple:
        return tuple(getattr(self, k) for k in KINDS)

    def submodels(self):
        return {k: get_submodel(k, getattr(self, k)) for k in KINDS}

    def history_length(self) -> int:
        """Floats of history per contact the chosen sub-models need (tangential 3 or 4,
        rolling 3, twisting 1)."""
        return sum(sm.history for sm in self.submodels().values())

    def flip_mask(self) -> int:
        """Bit c set: float c of the history row (the layout of the module docstring) changes
        sign when the contact is seen from the other body (each sub-model's
        ``history_flips``): what the engines' history transfers negate when the order of a
        pair flips (engines/native/kernels.FLIP_MASK)."""
        mask = 0
        sm = self.submodels()
        for kind, start in (("tangential", H_TANGENTIAL), ("rolling", H_ROLLING), ("twisting", H_TWISTING)):
            for c in range(sm[kind].history_flips):
                mask |= 1 << (start + c)
        return mask

    def validate(self, where: str = "contact") -> ModelChoice:
        """Unknown names (listing the allowed), incompatible combinations, parameters without
        their sub-model, missing or out-of-range values: ValueError naming the field
        (``where`` = "contact": ``contact.surface_energy``; "--": ``--surface-energy``)."""

        def fld(name: str, wall: bool = False) -> str:
            if where == "--":
                return f"--{'wall-' if wall else ''}{name.replace('_', '-')}"
            return f"material.wall_{name}" if wall else f"{where}.{name}"

        for kind in KINDS:
            try:
                get_submodel(kind, getattr(self, kind))
            except ValueError as err:
                raise ValueError(str(err).replace(f"contact.{kind}", fld(kind), 1)) from None
        sms = self.submodels()
        if sms["normal"].adhesive and self.cohesion != "none":
            raise ValueError(
                f"{fld('cohesion')} = {self.cohesion!r} with {fld('normal')} = {self.normal!r}: the normal model "
                "is adhesive already (its pull-off force includes the cohesion); use cohesion = 'none', or "
                "an elastic normal model (hooke, hertz, hertz/material) with sjkr"
            )
        if sms["normal"].adhesive and self.damping == "tsuji":
            raise ValueError(
                f"{fld('damping')} = 'tsuji' with {fld('normal')} = {self.normal!r}: tsuji damping assumes a "
                "non-adhesive contact (LAMMPS refuses it too); use coeff_restitution, velocity, mass_velocity "
                "or viscoelastic"
            )
        used = {p.name for sm in sms.values() for p in sm.parameters}
        for wall, vals in ((False, self.values), (True, self.wall)):
            for name, v in vals.items():
                if v is None:
                    continue
                if name not in used:
                    users = _users_of(name)
                    raise ValueError(
                        f"{fld(name, wall)} = {v!r} is set but no chosen sub-model uses it"
                        + (f" (it belongs to {', '.join(users)})" if users else "")
                    )
        for sm in sms.values():
            for p in sm.parameters:
                for wall, vals in ((False, self.values), (True, self.wall)):
                    v = vals.get(p.name)
                    if v is not None:
                        p.check(v, fld(p.name, wall))
                if self.values.get(p.name) is None and p.default is None:
                    raise ValueError(
                        f"{fld(p.name)} is required by {fld(sm.kind)} = {sm.name!r} ({p.description}, {p.unit})"
                    )
        return self

    def resolved(self, wall: bool = False) -> dict:
        """{parameter: value} of the chosen sub-models, defaults filled in; ``wall``: the wall's
        value where given, else the particle's."""
        out = {}
        for sm in self.submodels().values():
            for p in sm.parameters:
                v = self.values.get(p.name)
                if wall and self.wall.get(p.name) is not None:
                    v = self.wall[p.name]
                out[p.name] = float(p.default if v is None else v)
        return out

    def coefficients(self, e_star: float, g_star: float, restitution: float, friction: float, wall: bool = False):
        """The coefficient vector ``cm`` (see the module docstring) of one interaction."""
        ctx = Context(e_star, g_star, restitution, friction, self.chosen)
        vals = self.resolved(wall)
        cm = np.zeros(N_COEF)
        for kind, sm in self.submodels().items():
            c = tuple(float(x) for x in sm.coefficients(vals, ctx))
            start, size = _SLOTS[kind]
            if len(c) != size:
                raise ValueError(f"{kind} = {sm.name!r}: coefficients() gave {len(c)} floats, expected {size}")
            cm[start : start + size] = c
        return cm

    def separation(self, cm: np.ndarray, r_eff: float) -> float:
        """δ_sep (m, ≤ 0): a touching contact lasts while δ > δ_sep."""
        sep = self.submodels()["normal"].separation
        return 0.0 if sep is None else float(sep(cm[0], cm[1], r_eff))


def _users_of(name: str) -> list[str]:
    from .submodels import SUBMODELS, _load

    _load()
    return [
        f"{k} = {n!r}"
        for k, d in SUBMODELS.items()
        for n, sm in d.items()
        if any(p.name == name for p in sm.parameters)
    ]


# --------------------------------------------------------------------------- from a scenario

# the [contact] fields of the sub-model parameters, and those with a material.wall_* value
PARAMETER_FIELDS = (
    "surface_energy",
    "cohesion_energy_density",
    "rolling_friction",
    "rolling_stiffness",
    "rolling_damping",
    "twisting_stiffness",
    "twisting_damping",
    "twisting_friction",
    "normal_stiffness",
    "normal_damping",
    "tangential_stiffness",
    "tangential_damping_ratio",
)
WALL_FIELDS = PARAMETER_FIELDS[:8]
_PRESET_ONLY = ("kn", "kt", "gamma_n", "gamma_t")


def choice_of(contact, material=None) -> ModelChoice | None:
    """The :class:`ModelChoice` of a scenario's ``contact`` section (and ``material``'s wall
    values), or None for a preset law."""
    if contact.law != "composed":
        return None
    kinds = {k: getattr(contact, k) for k in KINDS if getattr(contact, k) is not None}
    values = {k: getattr(contact, k) for k in PARAMETER_FIELDS if getattr(contact, k) is not None}
    for k, v in (getattr(contact, "parameters", None) or {}).items():  # a plugin sub-model's own
        if k in PARAMETER_FIELDS:
            raise ValueError(f"contact.parameters.{k}: give it as contact.{k}")
        values[k] = v
    wall = {}
    if material is not None:
        wall = {k: getattr(material, f"wall_{k}") for k in WALL_FIELDS if getattr(material, f"wall_{k}") is not None}
    particles = getattr(contact, "_particles", None)  # the scenario's (model/coarse.py)
    if particles is not None and getattr(particles, "coarse_grain", None) not in (None, 1.0):
        from ..coarse_rules import coarse_grain, scale_values

        alpha = coarse_grain(particles)
        values, wall = scale_values(values, alpha), scale_values(wall, alpha)
    return ModelChoice(**kinds, values=values, wall=wall)


def check_contact_section(contact) -> None:
    """The [contact] rules of docs/physics.md, contact sub-models (called by the scenario's validation)."""
    chosen = [k for k in KINDS if getattr(contact, k) is not None]
    given = [k for k in PARAMETER_FIELDS if getattr(contact, k) is not None] + list(
        getattr(contact, "parameters", None) or {}
    )
    if contact.law != "composed":
        if chosen or given:
            name = (chosen or given)[0]
            value = getattr(contact, name, None) if name in KINDS + PARAMETER_FIELDS else contact.parameters[name]
            raise ValueError(
                f"contact.{name} = {value!r} with contact.law = {contact.law!r}: a preset law has "
                "fixed sub-models; leave contact.law out (or set it to 'composed') to compose a model"
            )
        return
    for k in _PRESET_ONLY:
        if getattr(contact, k) is not None:
            raise ValueError(
                f"contact.{k} is a hertz_history constant; a composed model takes normal_stiffness, "
                "normal_damping, tangential_stiffness, tangential_damping_ratio"
            )
    choice = choice_of(contact)
    assert choice is not None  # law == "composed"
    choice.validate("contact")


def check_wall_values(s) -> None:
    """material.wall_<sub-model parameter> only with a composed model that uses it."""
    walls = [k for k in WALL_FIELDS if getattr(s.material, f"wall_{k}") is not None]
    if not walls:
        return
    choice = choice_of(s.contact, s.material)
    if choice is None:
        raise ValueError(
            f"material.wall_{walls[0]} is set but contact.law = {s.contact.law!r} has no such sub-model "
            "parameter; compose a model (contact.normal, contact.rolling, ...) that uses it"
        )
    choice.validate("contact")


def scenario_coefficients(s) -> tuple[np.ndarray, np.ndarray]:
    """(particle–particle, particle–wall) coefficient vectors of a composed scenario: the one
    derivation every engine uses (wall: the wall's E, ν, restitution, friction and sub-model
    values where given, else the particles')."""
    from .. import materials as mat

    choice = choice_of(s.contact, s.material)
    if choice is None:
        raise ValueError(f"contact.law = {s.contact.law!r} is not a composed model")
    out = []
    for wall, pair in ((False, s.material.particle_pair()), (True, s.material.wall_pair())):
        e_star = mat.effective_modulus(pair.E, pair.nu, pair.E2, pair.nu2)
        g_star = mat.effective_shear_modulus(pair.E, pair.nu, pair.E2, pair.nu2)
        out.append(choice.coefficients(e_star, g_star, pair.restitution, pair.friction, wall=wall))
    return out[0], out[1]


# --------------------------------------------------------------------------- compiled

# the chosen sub-models' compiled scalar functions, bound by compile_model (retarget)
normal_fn: Any = None
damping_fn: Any = None
tangential_fn: Any = None
rolling_fn: Any = None
twisting_fn: Any = None
cohesion_fn: Any = None


def _composed(cm, nx, ny, nz, delta, r_eff, m_eff, vx, vy, vz, wx, wy, wz, h, dt):
    """One contact (see the module docstring). v: contact-point velocity of i relative to j
    (m/s), w = ω_i − ω_j (rad/s), h: the contact's history row (updated in place).
    Returns (F on i (3) N, F_t (3) N, τ_r + τ_tw n on i (3) N·m, F_n N)."""
    fne, a, knf, fpull = normal_fn(cm[0], cm[1], delta, r_eff)  # bound at compile time
    eta = damping_fn(cm[2], m_eff, a, knf)
    vn = vx * nx + vy * ny + vz * nz
    vtx = vx - vn * nx
    vty = vy - vn * ny
    vtz = vz - vn * nz
    fcoh = cohesion_fn(cm[12], delta, r_eff)
    fn = fne - eta * vn - fcoh
    if fpull > 0.0:
        fncrit = abs(fne + 2.0 * fpull)
    else:
        fncrit = abs(fn + 2.0 * fcoh)
    ftx, fty, ftz, h[0], h[1], h[2], h[3], kt, gt = tangential_fn(
        cm[3], cm[4], cm[5], a, m_eff, eta, fncrit, nx, ny, nz, vtx, vty, vtz, h[0], h[1], h[2], h[3], dt
    )
    trx, tr_y, trz, h[4], h[5], h[6] = rolling_fn(
        cm[6], cm[7], cm[8], r_eff, knf, fncrit, nx, ny, nz, wx, wy, wz, h[4], h[5], h[6], dt
    )
    wn = wx * nx + wy * ny + wz * nz
    mt, h[7] = twisting_fn(cm[9], cm[10], cm[11], a, kt, gt, cm[5], fncrit, wn, h[7], dt)
    return (
        fn * nx + ftx,
        fn * ny + fty,
        fn * nz + ftz,
        ftx,
        fty,
        ftz,
        trx + mt * nx,
        tr_y + mt * ny,
        trz + mt * nz,
        fn,
    )


_COMPILED: dict = {}


def compile_model(choice: ModelChoice, target: str = "cpu"):
    """:func:`_composed` compiled with the chosen sub-models' scalar functions only, for the
    CPU (``numba.njit``, inlined) or ``"cuda"`` (``numba.cuda.jit(device=True)``); memoised."""
    key = (choice.key(), target)
    if key not in _COMPILED:
        from ..jitspec import retarget

        if target == "cuda":
            from numba import cuda

            def deco(f):
                return cuda.jit(device=True)(f)
        else:
            import numba

            def deco(f):
                return numba.njit(inline="always", error_model="numpy", fastmath=True)(f)

        sms = choice.submodels()
        fns = {f"{k}_fn": deco(sms[k].scalar) for k in KINDS}
        _COMPILED[key] = retarget(_composed, deco, **fns)
    return _COMPILED[key]


# --------------------------------------------------------------------------- NumPy twin


def reference_model(choice: ModelChoice, cm, contacts, dt):
    """The composed model from the sub-models' NumPy twins, vectorised over M contacts
    (:class:`hopperflow.model.contact.reference.Contacts`: n, v, w (M, 3), delta (M,), r_eff,
    m_eff (M,) or scalars, hist (M, N_HIST)) over one step ``dt`` (s). Returns (F (M, 3),
    F_t (M, 3), τ (M, 3), F_n (M,), new history)."""
    sms = choice.submodels()
    n = np.asarray(contacts.n, float)
    delta = np.asarray(contacts.delta, float)
    r_eff = np.broadcast_to(np.asarray(contacts.r_eff, float), delta.shape)
    m_eff = np.broadcast_to(np.asarray(contacts.m_eff, float), delta.shape)
    v = np.asarray(contacts.v, float)
    w = np.asarray(contacts.w, float)
    h = np.array(contacts.hist, float)
    fne, a, knf, fpull = sms["normal"].reference(cm[0], cm[1], delta, r_eff)
    eta = sms["damping"].reference(cm[2], m_eff, a, knf)
    vn = np.sum(v * n, axis=1)
    vt = v - vn[:, None] * n
    fcoh = sms["cohesion"].reference(cm[12], delta, r_eff)
    fn = fne - eta * vn - fcoh
    fncrit = np.where(fpull > 0, np.abs(fne + 2 * fpull), np.abs(fn + 2 * fcoh))
    ft, ht = sms["tangential"].reference(cm[3], cm[4], cm[5], a, m_eff, eta, fncrit, n, vt, h[:, 0:4], dt)
    h[:, 0:4] = ht
    tr, hr = sms["rolling"].reference(cm[6], cm[7], cm[8], r_eff, knf, fncrit, n, w, h[:, 4:7], dt)
    h[:, 4:7] = hr
    kt, gt = _tangential_constants(choice.tangential, cm, a, eta)
    mt, htw = sms["twisting"].reference(
        cm[9], cm[10], cm[11], a, kt, gt, cm[5], fncrit, np.sum(w * n, axis=1), h[:, 7], dt
    )
    h[:, 7] = htw
    return fn[:, None] * n + ft, ft, tr + mt[:, None] * n, fn, h


def _tangential_constants(name, cm, a, eta):
    """k_t,eff (N/m) and γ_t (kg/s) of the built-in tangential models (for marshall's twin)."""
    gt = cm[4] * np.asarray(eta, float)
    if name in ("mindlin", "mindlin_rescale"):
        return cm[3] * np.asarray(a, float), gt
    if name == "linear_nohistory":
        return np.zeros_like(gt), gt
    return np.full_like(gt, cm[3]), gt


def pulloff_force(choice: ModelChoice, cm: np.ndarray, r_eff: float) -> float:
    """The closed-form pull-off force (N) of an adhesive normal model: jkr 3πγR*, dmt 4πγR*;
    sjkr has none in closed form (0 returned)."""
    if choice.normal == "jkr":
        return 3.0 * math.pi * cm[1] * r_eff
    if choice.normal == "dmt":
        return 4.0 * math.pi * cm[1] * r_eff
    return 0.0
