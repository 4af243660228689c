"""Binary collisions for calibration (docs/spec.md §7 ``collide``): one sphere on a flat wall, or two
equal spheres, integrated with the engine's own contact law and velocity-Verlet scheme.

Sign conventions (also in ``hopperflow collide --help``):
- The contact normal is +z: the wall is the plane z = 0 and the sphere comes from above; for two
  spheres, sphere A is below sphere B and the reported values are A's, in a frame whose +z
  points from A towards B, with A's normal velocity reported as positive when moving away.
- The incidence angle is measured from the normal: 0° is head-on; the tangential velocity of the
  centre is along +x before the impact (for A; B moves along −x).
- Spin W (rad/s) is about +y, the axis normal to the plane of incidence (x–z). W > 0 is the sense
  of rolling forward along +x on the wall (topspin); for two spheres both have ω = (0, W, 0),
  which makes the collision point-symmetric.
- Rebound values: normal velocity of the centre away from the contact (> 0 when it bounces),
  tangential velocity of the centre along x, angular velocity about y, and the rebound angle
  atan(|v_t| / v_n) from the normal in degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
from numba import njit

from ..model import jitcache  # noqa: F401  (before any cache=True kernel: the cache notices inlined sources)
from ..model import materials as mat
from ..model.contact.laws import contact_force
from ..model.contact.model import KINDS, PARAMETER_FIELDS
from ..model.contact.pair import njit_for as pair_njit_for
from ..model.contact.pair import pair_contact
from ..model.contact.registry import LAWS, get_law
from ..model.jitspec import specialise


@dataclass
class CollisionSpec:
    target: str = "wall"  # "wall" | "sphere"
    law: str = "hertz_mindlin"
    radius: float = 0.05  # m
    density: float = 3000.0  # kg/m³
    youngs_modulus: float = 7.1e7  # Pa
    poisson_ratio: float = 0.33
    restitution: float = 0.5
    friction: float = 0.5
    speed: float = 1.0  # m/s, of each body
    angle_deg: float = 0.0
    spin: float = 0.0  # rad/s
    wall_youngs_modulus: float | None = None  # Pa; None = the particle's material
    wall_poisson_ratio: float | None = None
    rigid_wall: bool = False
    timestep: float | None = None  # s; None = Hertz contact time / 400
    kn: float | None = None
    kt: float | None = None
    gamma_n: float | None = None
    gamma_t: float | None = None
    gravity: float = 0.0  # m/s² along −z (normally off for a calibration impact)
    # docs/physics.md, contact sub-models: a model composed of sub-models (any of these set; None = not composed) and
    # the sub-models' parameters (collide_model.py, contact/submodels/)
    normal: str | None = None
    damping: str | None = None
    tangential: str | None = None
    rolling: str | None = None
    twisting: str | None = None
    cohesion: str | None = None
    surface_energy: float | None = None  # J/m²
    cohesion_energy_density: float | None = None  # J/m³
    rolling_friction: float | None = None
    rolling_stiffness: float | None = None  # N/m
    rolling_damping: float | None = None
    twisting_stiffness: float | None = None
    twisting_damping: float | None = None
    twisting_friction: float | None = None  # m
    normal_stiffness: float | None = None
    normal_damping: float | None = None
    tangential_stiffness: float | None = None
    tangential_damping_ratio: float | None = None
    roll: bool = False  # roll on the wall from v = V, ω = V/R under gravity
    incline_deg: float = 0.0  # rest on the wall with gravity tilted by this angle
    twist: bool = False  # rest on the wall spinning about the normal at `spin`
    duration: float | None = None  # s, of a roll / incline / twist run
    parameters: dict | None = None  # a plugin sub-model's own parameters, by name

    def composed(self) -> bool:
        """Whether a sub-model (or a sub-model parameter) is given: the composed path."""
        return any(getattr(self, k) is not None for k in SUBMODEL_FIELDS + SUBMODEL_PARAMETERS) or (
            self.roll or self.twist or self.incline_deg > 0 or self.law == "composed" or bool(self.parameters)
        )

    def model_choice(self):
        """The :class:`hopperflow.model.contact.model.ModelChoice` of the sub-model fields (validated;
        unset kinds: hertz/material, coeff_restitution, mindlin, none, none, none)."""
        from ..model.contact.model import ModelChoice

        kinds = {k: getattr(self, k) for k in SUBMODEL_FIELDS if getattr(self, k) is not None}
        values = {k: getattr(self, k) for k in SUBMODEL_PARAMETERS if getattr(self, k) is not None}
        values.update(self.parameters or {})
        return ModelChoice(**kinds, values=values).validate(where="--")

    def validate(self) -> None:
        checks = [
            ("target", self.target in ("wall", "sphere"), "wall or sphere"),
            ("law", self.law in LAWS, " or ".join(LAWS)),
            ("radius", self.radius > 0, "> 0 m"),
            ("density", self.density > 0, "> 0 kg/m^3"),
            ("youngs-modulus", self.youngs_modulus > 0, "> 0 Pa"),
            ("poisson-ratio", -1.0 < self.poisson_ratio < 0.5, "in (-1, 0.5)"),
            ("restitution", 0.0 < self.restitution <= 1.0, "in (0, 1]"),
            ("friction", self.friction >= 0, ">= 0"),
            ("speed", self.speed > 0, "> 0 m/s"),
            ("angle", 0.0 <= self.angle_deg < 90.0, "in [0, 90) degrees"),
        ]
        if self.wall_youngs_modulus is not None:
            checks.append(("wall-youngs-modulus", self.wall_youngs_modulus > 0, "> 0 Pa"))
        if self.wall_poisson_ratio is not None:
            checks.append(("wall-poisson-ratio", -1.0 < self.wall_poisson_ratio < 0.5, "in (-1, 0.5)"))
        if self.timestep is not None:
            checks.append(("timestep", self.timestep > 0, "> 0 s"))
        if self.kn is not None:
            checks.append(("kn", self.kn > 0, "> 0 Pa"))
        if self.kt is not None:
            checks.append(("kt", self.kt > 0, "> 0 Pa (kt = 0 is refused: the Coulomb rescale divides by kt)"))
        for name in ("gamma_n", "gamma_t"):
            if getattr(self, name) is not None:
                checks.append((name.replace("_", "-"), getattr(self, name) >= 0, ">= 0 1/(m s)"))
        for name in (
            "radius",
            "density",
            "youngs-modulus",
            "poisson-ratio",
            "restitution",
            "friction",
            "speed",
            "spin",
            "wall-youngs-modulus",
            "wall-poisson-ratio",
            "timestep",
            "kn",
            "kt",
            "gamma-n",
            "gamma-t",
        ):
            v = getattr(self, name.replace("-", "_"))
            if v is not None and not math.isfinite(v):
                raise ValueError(f"--{name} = {v!r} is not a finite number")
        if self.composed():
            for name, ok, allowed in (
                ("incline", math.isfinite(self.incline_deg) and 0.0 <= self.incline_deg < 90.0, "in [0, 90) degrees"),
                ("duration", self.duration is None or (math.isfinite(self.duration) and self.duration > 0), "> 0 s"),
            ):
                if not ok:
                    value = self.incline_deg if name == "incline" else self.duration
                    raise ValueError(f"--{name} = {value!r} is out of range: allowed {allowed}")
            if self.target == "sphere" and (self.roll or self.twist or self.incline_deg > 0):
                raise ValueError("--roll, --incline and --twist need --target wall")
            self.model_choice()  # sub-model names, combinations and parameters
        if not math.isfinite(self.angle_deg):
            raise ValueError(f"--angle = {self.angle_deg!r} is not a finite number")
        for name, ok, allowed in checks:
            if not ok:
                value = {"angle": self.angle_deg}.get(name, getattr(self, name.replace("-", "_"), None))
                raise ValueError(f"--{name} = {value!r} is out of range: allowed {allowed}")
        # physical ranges (the scenario's, hopperflow.workflows.checks.PHYSICAL_RANGES; docs/ranges.md): beyond
        # them the contact time, the step or the rebound overflow a double
        for name, lo, hi, unit in COLLIDE_RANGES:
            v = getattr(self, name.replace("-", "_"))
            if v is not None and not (lo <= abs(v) <= hi) and not (v == 0 and lo == 0):
                raise ValueError(
                    f"--{name} = {v!r} is outside the physical range {lo:g} to {hi:g} {unit} (docs/ranges.md)"
                )


# (option, lowest, highest |value|, unit): the physical range of each collide option
COLLIDE_RANGES = (
    ("radius", 5e-7, 5.0, "m"),
    ("density", 1.0, 1e5, "kg/m^3"),
    ("youngs-modulus", 1e3, 1e13, "Pa"),
    ("wall-youngs-modulus", 1e3, 1e13, "Pa"),
    ("friction", 0.0, 100.0, ""),
    ("speed", 1e-6, 1e4, "m/s"),
    ("spin", 0.0, 1e7, "rad/s"),
    ("kn", 1.0, 1e16, "Pa"),
    ("kt", 1.0, 1e16, "Pa"),
    ("gamma-n", 0.0, 1e16, "1/(m s)"),
    ("gamma-t", 0.0, 1e16, "1/(m s)"),
)


# the sub-model kinds and their parameters: CollisionSpec's fields of the same names
SUBMODEL_FIELDS = KINDS
SUBMODEL_PARAMETERS = PARAMETER_FIELDS


@njit(cache=True)
def _integrate(two, dt, nmax, g, x, v, w, rad, mass, inertia, law, pp, rec):
    """Velocity-Verlet for a sphere on the wall z = 0 (two = False) or spheres 0 and 1 (two = True);
    pp the packed law constants (pp[1…7], as the engine's). rec[k] = (t, overlap, normal force,
    tangential force magnitude). Returns the recorded steps."""
    nb = 2 if two else 1
    f = np.zeros((nb, 3))
    tq = np.zeros((nb, 3))
    s = np.zeros(3)
    touched = False
    k = 0
    for step in range(nmax):
        for b in range(nb):
            for d in range(3):
                v[b, d] += 0.5 * dt * f[b, d] / mass[b]
                x[b, d] += dt * v[b, d]
                w[b, d] += 0.5 * dt * tq[b, d] / inertia[b]
        for b in range(nb):
            for d in range(3):
                f[b, d] = 0.0
                tq[b, d] = 0.0
            f[b, 2] -= mass[b] * g
        # contact: the force on body ib (the other body, or the wall, gets −F)
        if two:
            # the engine's pair kinematics (model/contact/pair.py) with a = 1, b = 0: n from 0 to 1
            dx = x[1, 0] - x[0, 0]
            dy = x[1, 1] - x[0, 1]
            dz = x[1, 2] - x[0, 2]
            d2 = dx * dx + dy * dy + dz * dz
            rs = rad[1] + rad[0]
            touching = d2 < rs * rs
            if touching:
                fx, fy, fz, cx, cy, cz, s[0], s[1], s[2], fn, delta = pair_contact(
                    law, pp, dx, dy, dz, d2, rad[1], rad[0], mass[1], mass[0], v, w, 1, 0, s[0], s[1], s[2], dt
                )
                ft = math.sqrt(cx * cx + cy * cy + cz * cz)  # |n × F_t| = |F_t|
        else:
            delta = rad[0] - x[0, 2]
            touching = delta > 0.0
            if touching:
                nx, ny, nz = 0.0, 0.0, 1.0
                wx = rad[0] * w[0, 0]
                wy = rad[0] * w[0, 1]
                wz = rad[0] * w[0, 2]
                vx = v[0, 0] + (ny * wz - nz * wy)
                vy = v[0, 1] + (nz * wx - nx * wz)
                vz = v[0, 2] + (nx * wy - ny * wx)
                fx, fy, fz, ftx, fty, ftz, s[0], s[1], s[2], fn = contact_force(
                    law,
                    pp[1],
                    pp[2],
                    pp[3],
                    pp[4],
                    pp[5],
                    pp[6],
                    pp[7],
                    nx,
                    ny,
                    nz,
                    delta,
                    rad[0],
                    mass[0],
                    vx,
                    vy,
                    vz,
                    s[0],
                    s[1],
                    s[2],
                    dt,
                )
                cx = ny * ftz - nz * fty
                cy = nz * ftx - nx * ftz
                cz = nx * fty - ny * ftx
                ft = math.sqrt(ftx * ftx + fty * fty + ftz * ftz)
        if touching:
            touched = True
            ib = 1 if two else 0
            f[ib, 0] += fx
            f[ib, 1] += fy
            f[ib, 2] += fz
            tq[ib, 0] -= rad[ib] * cx
            tq[ib, 1] -= rad[ib] * cy
            tq[ib, 2] -= rad[ib] * cz
            if two:
                f[0, 0] -= fx
                f[0, 1] -= fy
                f[0, 2] -= fz
                tq[0, 0] -= rad[0] * cx
                tq[0, 1] -= rad[0] * cy
                tq[0, 2] -= rad[0] * cz
            if k < rec.shape[0]:
                rec[k, 0] = (step + 1) * dt
                rec[k, 1] = delta
                rec[k, 2] = fn
                rec[k, 3] = ft
                k += 1
        else:
            s[0] = 0.0
            s[1] = 0.0
            s[2] = 0.0
            if touched:
                for b in range(nb):
                    for d in range(3):
                        v[b, d] += 0.5 * dt * f[b, d] / mass[b]
                        w[b, d] += 0.5 * dt * tq[b, d] / inertia[b]
                return k, step + 1
        for b in range(nb):
            for d in range(3):
                v[b, d] += 0.5 * dt * f[b, d] / mass[b]
                w[b, d] += 0.5 * dt * tq[b, d] / inertia[b]
    return k, nmax


def simulate_collision(spec: CollisionSpec) -> dict:
    """Run one impact; returns the rebound values and the force–time history (SI units)."""
    spec.validate()
    if spec.composed():
        from .collide_model import simulate_model_collision

        return simulate_model_collision(spec)
    R, rho = spec.radius, spec.density
    m = mat.sphere_mass(2 * R, rho)
    inertia = 0.4 * m * R * R
    two = spec.target == "sphere"
    if two:
        E2, nu2 = spec.youngs_modulus, spec.poisson_ratio
    elif spec.rigid_wall:
        E2, nu2 = math.inf, 0.0
    else:
        E2 = spec.wall_youngs_modulus if spec.wall_youngs_modulus is not None else spec.youngs_modulus
        nu2 = spec.wall_poisson_ratio if spec.wall_poisson_ratio is not None else spec.poisson_ratio
    m_eff = 0.5 * m if two else m
    r_eff = 0.5 * R if two else R
    v_rel_n = spec.speed * math.cos(math.radians(spec.angle_deg)) * (2.0 if two else 1.0)
    # the registry entry: parameters, packing, E*, kernel. hertz_history: γ_n calibrated at this
    # impact (m*, R*, relative normal speed), so the rebound restitution of a head-on impact is the
    # input e (materials.hertz_history_gamma_n)
    law = get_law(spec.law)
    pair = mat.MaterialPair(spec.youngs_modulus, spec.poisson_ratio, spec.restitution, spec.friction, E2, nu2)
    contact = SimpleNamespace(
        kn=spec.kn, kt=spec.kt, gamma_n=spec.gamma_n, gamma_t=spec.gamma_t, tangential_damping=True
    )
    lp = law.parameters(pair, dict(m_eff=m_eff, r_eff=r_eff, impact_speed=v_rel_n), contact)
    packed = law.pack(lp)
    e_star = law.effective_modulus(pair, contact)
    tc = mat.hertz_contact_time(m_eff, r_eff, e_star, v_rel_n)
    dt = spec.timestep if spec.timestep is not None else tc / 400.0
    # the scenario's rule (timestep.py): stable up to t_c / 10; below t_c / 1e5 the run would
    # take more than ~5e6 steps (and the history as much memory) for nothing
    if spec.timestep is not None and not (tc / 1e5 <= dt <= tc / 10.0):
        raise ValueError(
            f"--timestep = {dt:g} s is out of range for this impact (Hertz contact time {tc:.3g} s): "
            f"allowed {tc / 1e5:.3g} to {tc / 10:.3g} s (the stable limit t_c/10); the default is "
            f"t_c/400 = {tc / 400:.3g} s"
        )
    th = math.radians(spec.angle_deg)
    vt, vn = spec.speed * math.sin(th), spec.speed * math.cos(th)
    if two:
        # body 1 is "A" seen from the contact? keep A = body 0 below, B = body 1 above
        x = np.array([[0.0, 0.0, -R], [0.0, 0.0, R]])
        v = np.array([[vt, 0.0, vn], [-vt, 0.0, -vn]])
        w = np.array([[0.0, spec.spin, 0.0], [0.0, spec.spin, 0.0]])
        rad = np.array([R, R])
        mass = np.array([m, m])
        inert = np.array([inertia, inertia])
    else:
        x = np.array([[0.0, 0.0, R]])
        v = np.array([[vt, 0.0, -vn]])
        w = np.array([[0.0, spec.spin, 0.0]])
        rad, mass, inert = np.array([R]), np.array([m]), np.array([inertia])
    nmax = int(50 * tc / dt) + 1000
    rec = np.zeros((nmax, 4))
    integrate = (
        _integrate
        if law.scalar is None
        else specialise(
            globals(), ("_integrate",), contact_force=law.scalar, pair_contact=pair_njit_for(law.scalar)
        )._integrate
    )  # a law's own scalar
    k, steps = integrate(
        two,
        dt,
        nmax,
        spec.gravity,
        x,
        v,
        w,
        rad,
        mass,
        inert,
        int(packed[0]),
        np.ascontiguousarray(packed, dtype=np.float64),
        rec,
    )
    rec = rec[:k]
    # report body A: on the wall it is the sphere; for two spheres body 0, its +z towards B
    if two:
        vn_after = -v[0, 2]  # moving away from B is −z
        vt_after = v[0, 0]
        w_after = w[0, 1]
        e_n = (v[1, 2] - v[0, 2]) / (2 * vn)
    else:
        vn_after = v[0, 2]
        vt_after = v[0, 0]
        w_after = w[0, 1]
        e_n = vn_after / vn
    duration = float(rec[-1, 0] - rec[0, 0] + dt) if k else 0.0
    res = {
        "target": spec.target,
        "law": spec.law,
        "timestep_s": dt,
        "contact_duration_s": duration,
        "hertz_contact_time_s": tc,
        "max_normal_force_N": float(rec[:, 2].max()) if k else 0.0,
        "min_normal_force_N": float(rec[:, 2].min()) if k else 0.0,
        "max_overlap_m": float(rec[:, 1].max()) if k else 0.0,
        "max_tangential_force_N": float(rec[:, 3].max()) if k else 0.0,
        "restitution_normal": float(e_n),
        "rebound_normal_velocity_m_s": float(vn_after),
        "rebound_tangential_velocity_m_s": float(vt_after),
        "rebound_angular_velocity_rad_s": float(w_after),
        "rebound_angle_deg": float(math.degrees(math.atan2(abs(vt_after), vn_after))),
        "incident_normal_velocity_m_s": vn,
        "incident_tangential_velocity_m_s": vt,
        "separated": bool(steps < nmax),
        "stuck": bool(k > 0 and steps >= nmax),
        "gamma_n": lp.gamma_n if spec.law == "hertz_history" else None,
        "history": {
            "time_s": rec[:, 0],
            "overlap_m": rec[:, 1],
            "normal_force_N": rec[:, 2],
            "tangential_force_N": rec[:, 3],
        },
    }
    bad = [key for key, val in res.items() if isinstance(val, float) and not math.isfinite(val)]
    if bad or not np.isfinite(rec).all():
        raise ValueError(
            f"this impact gave non-finite values ({', '.join(bad) or 'the force history'}): the input is beyond "
            "what the contact law resolves at this step; use a lower --speed or a stiffer material"
        )
    return res
