"""``collide`` through LAMMPS for a composed contact model (docs/physics.md, contact sub-models): the cross-check of
:mod:`hopperflow.engines.collide_model` against ``pair_style granular`` / ``fix wall/gran granular``
(the model's words from :mod:`.submodels`): impacts (:func:`lammps_model_collision`) and the
``--twist`` run (:func:`lammps_model_twist`), and the comparison both the sweep
(benchmarks/lammps_submodel_sweep.py) and tests/test_submodels_lammps.py use
(:func:`compare_model_collision`, :func:`compare_model_twist`)."""

from __future__ import annotations

import numpy as np

from ...model.setup import Setup, from_data, preset_data


def scenario_for_collision(spec) -> Setup:
    """The (resolved) scenario whose material and [contact] section are those of a ``collide``
    :class:`~hopperflow.engines.collide.CollisionSpec` with sub-models (for the LAMMPS cross-check)."""
    from ...model.contact.model import KINDS as SUBMODEL_FIELDS
    from ...model.contact.model import PARAMETER_FIELDS as SUBMODEL_PARAMETERS

    d = preset_data("quick")
    contact = {k: getattr(spec, k) for k in SUBMODEL_FIELDS + SUBMODEL_PARAMETERS if getattr(spec, k) is not None}
    contact["law"] = "composed"
    if spec.parameters:
        contact["parameters"] = dict(spec.parameters)
    d["contact"] = contact
    mat_d = d.setdefault("material", {})
    mat_d.update(
        youngs_modulus=spec.youngs_modulus,
        poisson_ratio=spec.poisson_ratio,
        restitution=spec.restitution,
        friction=spec.friction,
    )
    for k in ("wall_youngs_modulus", "wall_poisson_ratio"):
        if getattr(spec, k) is not None:
            mat_d[k] = getattr(spec, k)
    d.setdefault("particles", {}).update(diameter=2 * spec.radius, density=spec.density)
    d["hopper"] = dict(
        d.get("hopper", {}), outlet_diameter=max(20 * spec.radius, 0.01), cylinder_radius=max(100 * spec.radius, 0.1)
    )
    return from_data(d, "collide")


def lammps_model_collision(spec, native: dict | None = None) -> dict:
    """``collide`` through LAMMPS (``pair_style granular`` / ``fix wall/gran granular``) with
    the native run's time step and step count (``native``: its result; run here when None):
    restitution, most compressive and most tensile normal force (N), and the rebound tangential
    velocity (m/s) and spin (rad/s) of the body the native run reports, in the native frame.

    Frames: the native wall is z = 0 with the tangent along x and the spin about y; LAMMPS's
    (:func:`.collide.lammps_collision`) is x = 0 with the tangent along z. The rotation taking
    native (x, y, z) to LAMMPS (z, −y, x) is proper, so the native spin ω_y is LAMMPS's −ω_y:
    the wall sphere is given spin −``spec.spin`` there (with +``spec.spin`` its contact point
    slid at v_t + Rω instead of v_t − Rω) and its rebound spin is read back negated. Head-on
    sphere–sphere (the only sphere–sphere case run, see the spin check below): native body 0 is
    LAMMPS's sphere 1, both tangential quantities 0."""
    from .collide import lammps_collision

    if spec.roll or spec.twist or spec.incline_deg > 0:
        raise ValueError("--engine lammps: only impacts (not --roll / --incline / --twist)")
    if spec.rigid_wall:
        raise ValueError("--engine lammps: --rigid-wall cannot be written for LAMMPS's wall mixing")
    if native is None:
        from ..collide_model import simulate_model_collision

        native = simulate_model_collision(spec)
    two = spec.target == "sphere"
    if two and spec.spin != 0.0:
        raise ValueError(
            "--engine lammps --target sphere: --spin must be 0 (the LAMMPS collision spins sphere 1 only, "
            "ours both; their relative rotation would differ)"
        )
    s = scenario_for_collision(spec)
    dt = native["timestep_s"]
    steps = int(native["steps"]) + 20
    res = lammps_collision(
        s,
        diameter=2 * spec.radius,
        # LAMMPS's sphere 2 is at rest: the same relative velocity is twice ours per sphere
        speed=2.0 * spec.speed if two else spec.speed,
        angle_deg=spec.angle_deg,
        spin=-spec.spin if not two else spec.spin,
        wall=spec.target == "wall",
        dt=dt,
        steps=steps,
    )
    fn = np.asarray(res["normal_force"])
    v_out, w_out = np.asarray(res["v_out"]), np.asarray(res["w_out"])
    if two:
        # LAMMPS's sphere 2 was at rest: sphere 1's velocity in the centre-of-mass frame (equal
        # masses) is v1 − (v1,0 + v2,0)/2 = v1 − (initial v1)/2
        th = np.radians(spec.angle_deg)
        vt_out = float(v_out[2] - spec.speed * np.sin(th))
    else:
        vt_out = float(v_out[2])
    return {
        "engine": "lammps",
        "timestep_s": dt,
        "steps": steps,
        "restitution_normal": float(res["restitution"]),
        "max_normal_force_N": float(fn.max()),
        "min_normal_force_N": float(min(fn.min(), 0.0)),
        "rebound_tangential_velocity_m_s": vt_out,
        "rebound_angular_velocity_rad_s": float(-w_out[1]),
    }


def lammps_model_twist(spec, native: dict) -> dict:
    """``collide --twist`` through LAMMPS (:func:`.collide.lammps_twist`) with the native run's
    (``native``: :func:`hopperflow.engines.collide_model.simulate_model_collision` of the same
    ``spec``) time step, step count, start overlap and gravity: the spin about the normal at the
    end (rad/s) and when it first reached 0 (s; None: it did not), as the native run reports them
    (the native normal z is LAMMPS's x: ω_z native = ω_x LAMMPS)."""
    from ...model import materials as mat
    from .collide import lammps_twist

    if not spec.twist or spec.target != "wall" or spec.roll or spec.incline_deg > 0:
        raise ValueError("lammps_model_twist: a --twist run on the wall")
    choice = spec.model_choice()
    R = spec.radius
    m = mat.sphere_mass(2 * R, spec.density)
    g = spec.gravity if spec.gravity > 0 else mat.GRAVITY
    s = scenario_for_collision(spec)
    from ...model.contact.model import scenario_coefficients

    cm = scenario_coefficients(s)[1]
    # the native start (collide_model.simulate_model_collision): the static Hertz overlap
    if choice.normal == "jkr":
        d0 = 0.0
    elif choice.normal == "hooke":
        d0 = m * g / cm[0]
    else:
        d0 = (m * g / (cm[0] * np.sqrt(R))) ** (2.0 / 3.0)
    steps = int(native["steps"])
    every = max(1, steps // 20000)
    res = lammps_twist(
        s, diameter=2 * R, overlap=d0, spin=spec.spin, gravity=g, dt=native["timestep_s"], steps=steps, every=every
    )
    t, w = np.asarray(res["time"]), np.asarray(res["spin"])
    down = np.nonzero(w <= 0.0)[0] if spec.spin > 0 else np.nonzero(w >= 0.0)[0]
    return {
        "engine": "lammps",
        "final_spin_rad_s": float(w[-1]),
        "spin_stop_time_s": float(t[down[0]]) if len(down) else None,
    }


# the comparison of docs/lammps.md, "Composed models: every combination" (tests/test_submodels_lammps.py and
# benchmarks/lammps_submodel_sweep.py): relative tolerance of each quantity
RTOL = 0.01


def compare_model_collision(spec, native: dict, lmp: dict) -> list[dict]:
    """The native ``collide`` (:func:`hopperflow.engines.collide_model.simulate_model_collision`)
    against :func:`lammps_model_collision` of the same ``spec``: one row per quantity,
    {quantity, native, lammps, diff (|Δ|), scale, rel (|Δ|/scale), ok (rel ≤ :data:`RTOL`), rule}.

    - ``restitution_normal``, ``max_normal_force_N``: |Δ| / |native| ≤ 1 %;
    - ``min_normal_force_N``: adhesive normal models (jkr, dmt; the pull-off force): |Δ| / |native|
      ≤ 1 %; the others: both clipped at 0 (LAMMPS's is reported so) and |Δ| ≤ 1 % of the native
      max force — their most tensile force is the damping force of the last sampled step, a tail
      near 0 set by where the steps fall;
    - ``rebound_tangential_velocity_m_s`` and ``rebound_angular_velocity_rad_s``: |Δ| ≤ 1 % of
      max(|native|, |LAMMPS|, floor), the floor 1e-3 of the incident scale (v_t,in, or the speed
      when head-on; v_t,in / R for the spin), so that two values at 0 (head-on) agree.
    """
    adhesive = spec.normal in ("jkr", "dmt")
    vt_in = spec.speed * float(np.sin(np.radians(spec.angle_deg)))
    v_scale = vt_in if vt_in > 0 else spec.speed
    w_scale = max(abs(spec.spin), v_scale / spec.radius)
    fmax = abs(native["max_normal_force_N"])
    rows = []

    def add(q: str, a: float, b: float, scale: float, rule: str) -> None:
        d = abs(a - b)
        rel = d / scale if scale > 0 else (0.0 if d == 0 else float("inf"))
        rows.append(dict(quantity=q, native=a, lammps=b, diff=d, scale=scale, rel=rel, ok=bool(rel <= RTOL), rule=rule))

    for q in ("restitution_normal", "max_normal_force_N"):
        add(q, native[q], lmp[q], abs(native[q]), "relative")
    if adhesive:
        q = "min_normal_force_N"
        add(q, native[q], lmp[q], abs(native[q]), "relative")
    else:
        add(
            "min_normal_force_N",
            min(native["min_normal_force_N"], 0.0),
            min(lmp["min_normal_force_N"], 0.0),
            fmax,
            "of max force",
        )
    for q, floor in (("rebound_tangential_velocity_m_s", v_scale), ("rebound_angular_velocity_rad_s", w_scale)):
        a, b = native[q], lmp[q]
        add(q, a, b, max(abs(a), abs(b), 1e-3 * floor), "relative (floor 1e-3 of the incident scale)")
    return rows


def compare_model_twist(spec, native: dict, lmp: dict) -> list[dict]:
    """A ``collide --twist`` run, native against :func:`lammps_model_twist`, in the rows of
    :func:`compare_model_collision`: ``spin_stop_time_s`` |Δ| ≤ 1 % of the native time (both
    None, never stopped: equal), ``final_spin_rad_s`` |Δ| ≤ 1 % of the initial spin (it ends near
    0, oscillating on the twisting spring, so its own size is no scale)."""
    rows = []
    a, b = native["spin_stop_time_s"], lmp["spin_stop_time_s"]
    if a is None or b is None:
        same = a is None and b is None
        rows.append(
            dict(
                quantity="spin_stop_time_s",
                native=a,
                lammps=b,
                diff=0.0 if same else float("inf"),
                scale=1.0,
                rel=0.0 if same else float("inf"),
                ok=same,
                rule="relative; both None (never stopped) agree",
            )
        )
    else:
        d = abs(a - b)
        rows.append(
            dict(
                quantity="spin_stop_time_s",
                native=a,
                lammps=b,
                diff=d,
                scale=a,
                rel=d / a,
                ok=d / a <= RTOL,
                rule="relative",
            )
        )
    a, b = native["final_spin_rad_s"], lmp["final_spin_rad_s"]
    d, scale = abs(a - b), abs(spec.spin)
    rows.append(
        dict(
            quantity="final_spin_rad_s",
            native=a,
            lammps=b,
            diff=d,
            scale=scale,
            rel=d / scale,
            ok=d / scale <= RTOL,
            rule="of the initial spin",
        )
    )
    return rows
