"""``collide`` with a composed contact model (docs/physics.md, contact sub-models, :mod:`hopperflow.model.contact.model`): a
sphere on the wall z = 0 or two equal spheres, integrated by velocity Verlet (the engine's
nve/sphere scheme) with the chosen sub-models compiled in, rolling and twisting torques and
the per-contact history (tangential, rolling, twisting, touch flag) included.

Three kinds of run:
- an impact (the default): as :func:`hopperflow.engines.collide.simulate_collision`, plus
  ``min_normal_force_N`` (the most tensile normal force, N) and ``stuck`` (never separated);
- ``roll``: the sphere starts on the wall at rest normally, with v = (V, 0, 0) and
  ω = (0, V/R, 0) (rolling without slip), under gravity; reports the rolling deceleration (the
  slope of v_x while 0.8V > v_x > 0.2V, m/s²) and the stop distance (m, where v_x first
  reaches 0);
- ``incline_deg`` > 0: the sphere starts at rest on the wall with gravity tilted by θ (the
  wall is an incline); reports the distance it travelled down the slope in ``duration``;
  ``twist``: the sphere rests on the wall spinning about the normal at ``spin`` (rad/s);
  reports the final spin and when it first reached 0 (``spin_stop_time_s``).
The sign conventions are those of :mod:`hopperflow.engines.collide`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from ..model import materials as mat
from ..model.contact.model import H_TOUCH, N_HIST, ModelChoice, compile_model

contact_model: Any = None  # the composed model, bound per choice by integrator() (retarget)


def _integrate_model(two, dt, nmax, gvec, x, v, w, rad, mass, inertia, cm, sep, mode, rec, traj, every, f, tq, h):
    """Velocity Verlet for a sphere on the wall z = 0 (``two`` False) or spheres 0 and 1.
    ``contact_model`` is the composed model (bound at compile time), cm its coefficients,
    sep its separation overlap δ_sep (m, ≤ 0). mode 0: stop after the bodies separate;
    1: stop when v_x of body 0 reaches 0 (roll); 2: run nmax steps. rec[k] = (t, δ, F_n, |F_t|)
    while touching; traj[k // every] = (t, x, z, v_x, v_z, ω_y, ω_z) of body 0. f, tq (nb, 3)
    and h (N_HIST,) are zeroed work arrays (no allocation here: the same source compiles as a
    CUDA device function, :func:`gpu_integrator`).
    Returns (recorded contact steps, steps run, whether the bodies ever separated, trajectory
    rows)."""
    nb = 2 if two else 1
    touched = False
    separated = False
    k = 0
    kt = 0
    for step in range(nmax):
        for b in range(nb):
            for d in range(3):
                v[b, d] += 0.5 * dt * f[b, d] / mass[b]
                x[b, d] += dt * v[b, d]
                w[b, d] += 0.5 * dt * tq[b, d] / inertia[b]
        for b in range(nb):
            for d in range(3):
                f[b, d] = mass[b] * gvec[d]
                tq[b, d] = 0.0
        ia = 1 if two else 0
        if two:
            dx = x[1, 0] - x[0, 0]
            dy = x[1, 1] - x[0, 1]
            dz = x[1, 2] - x[0, 2]
            dist = math.sqrt(dx * dx + dy * dy + dz * dz)
            nx = dx / dist
            ny = dy / dist
            nz = dz / dist
            delta = rad[0] + rad[1] - dist
            r_eff = rad[0] * rad[1] / (rad[0] + rad[1])
            m_eff = mass[0] * mass[1] / (mass[0] + mass[1])
            ox = rad[1] * w[1, 0] + rad[0] * w[0, 0]
            oy = rad[1] * w[1, 1] + rad[0] * w[0, 1]
            oz = rad[1] * w[1, 2] + rad[0] * w[0, 2]
            vx = v[1, 0] - v[0, 0] + (ny * oz - nz * oy)
            vy = v[1, 1] - v[0, 1] + (nz * ox - nx * oz)
            vz = v[1, 2] - v[0, 2] + (nx * oy - ny * ox)
            wx = w[1, 0] - w[0, 0]
            wy = w[1, 1] - w[0, 1]
            wz = w[1, 2] - w[0, 2]
        else:
            nx, ny, nz = 0.0, 0.0, 1.0
            delta = rad[0] - x[0, 2]
            r_eff = rad[0]
            m_eff = mass[0]
            ox = rad[0] * w[0, 0]
            oy = rad[0] * w[0, 1]
            oz = rad[0] * w[0, 2]
            vx = v[0, 0] + (ny * oz - nz * oy)
            vy = v[0, 1] + (nz * ox - nx * oz)
            vz = v[0, 2] + (nx * oy - ny * ox)
            wx = w[0, 0]
            wy = w[0, 1]
            wz = w[0, 2]
        touching = delta > 0.0 or (h[H_TOUCH] > 0.0 and delta > sep)
        if touching:
            touched = True
            h[H_TOUCH] = 1.0
            fx, fy, fz, ftx, fty, ftz, rx, ry, rz, fn = contact_model(
                cm, nx, ny, nz, delta, r_eff, m_eff, vx, vy, vz, wx, wy, wz, h, dt
            )
            cx = ny * ftz - nz * fty
            cy = nz * ftx - nx * ftz
            cz = nx * fty - ny * ftx
            f[ia, 0] += fx
            f[ia, 1] += fy
            f[ia, 2] += fz
            tq[ia, 0] += -rad[ia] * cx + rx
            tq[ia, 1] += -rad[ia] * cy + ry
            tq[ia, 2] += -rad[ia] * cz + rz
            if two:
                f[0, 0] -= fx
                f[0, 1] -= fy
                f[0, 2] -= fz
                tq[0, 0] += -rad[0] * cx - rx
                tq[0, 1] += -rad[0] * cy - ry
                tq[0, 2] += -rad[0] * cz - rz
            if k < rec.shape[0]:
                rec[k, 0] = (step + 1) * dt
                rec[k, 1] = delta
                rec[k, 2] = fn
                rec[k, 3] = math.sqrt(ftx * ftx + fty * fty + ftz * ftz)
                k += 1
        else:
            for q in range(N_HIST):
                h[q] = 0.0
            if touched:
                separated = True
        for b in range(nb):
            for d in range(3):
                v[b, d] += 0.5 * dt * f[b, d] / mass[b]
                w[b, d] += 0.5 * dt * tq[b, d] / inertia[b]
        if step % every == 0 and kt < traj.shape[0]:
            traj[kt, 0] = (step + 1) * dt
            traj[kt, 1] = x[0, 0]
            traj[kt, 2] = x[0, 2]
            traj[kt, 3] = v[0, 0]
            traj[kt, 4] = v[0, 2]
            traj[kt, 5] = w[0, 1]
            traj[kt, 6] = w[0, 2]
            kt += 1
        if mode == 0 and separated:
            return k, step + 1, separated, kt
        if mode == 1 and v[0, 0] <= 0.0:
            return k, step + 1, separated, kt
    return k, nmax, separated, kt


_INTEGRATORS: dict = {}


def integrator(choice: ModelChoice):
    """:func:`_integrate_model` compiled around the chosen sub-models (memoised)."""
    key = choice.key()
    if key not in _INTEGRATORS:
        from ..model.jitspec import retarget

        _INTEGRATORS[key] = retarget(_integrate_model, njit(error_model="numpy"), contact_model=compile_model(choice))
    return _INTEGRATORS[key]


_GPU: dict = {}


def gpu_integrator(choice: ModelChoice):
    """A one-thread CUDA kernel around :func:`_integrate_model` compiled with
    ``numba.cuda.jit(device=True)``, the chosen sub-models compiled for CUDA (memoised)."""
    key = choice.key()
    if key not in _GPU:
        from numba import cuda

        from ..model.jitspec import retarget

        dev = retarget(_integrate_model, cuda.jit(device=True), contact_model=compile_model(choice, "cuda"))

        @cuda.jit
        def kernel(two, dt, nmax, gvec, x, v, w, rad, mass, inertia, cm, sep, mode, rec, traj, every, f, tq, h, out):
            # launched with one thread ([1, 1])
            k, steps, separated, kt = dev(
                two, dt, nmax, gvec, x, v, w, rad, mass, inertia, cm, sep, mode, rec, traj, every, f, tq, h
            )
            out[0] = k
            out[1] = steps
            out[2] = 1 if separated else 0
            out[3] = kt

        _GPU[key] = kernel
    return _GPU[key]


def run_on_gpu(choice: ModelChoice, args: tuple):
    """Run :func:`gpu_integrator` on ``args`` (host arrays copied to the device and back)."""
    from numba import cuda

    kernel = gpu_integrator(choice)
    host = list(args)
    dev = [cuda.to_device(a) if isinstance(a, np.ndarray) else a for a in host]
    out = cuda.to_device(np.zeros(4, np.int64))
    kernel[1, 1](*dev, out)
    for a, d in zip(host, dev):
        if isinstance(a, np.ndarray):
            a[...] = d.copy_to_host()
    o = out.copy_to_host()
    return int(o[0]), int(o[1]), bool(o[2]), int(o[3])


def contact_time(choice: ModelChoice, cm: np.ndarray, m_eff: float, r_eff: float, speed: float) -> float:
    """The elastic contact duration (s) the default time step is a fraction of: Hertz's
    2.94 δ_max / v for the Hertzian normal models (E* from their stiffness), π sqrt(m*/k_n) for
    hooke (Johnson 1985 §11.1)."""
    if choice.normal == "hooke":
        return math.pi * math.sqrt(m_eff / cm[0])
    # hertz: F = k_n √R* δ^{3/2} = (4/3) E*' √R* δ^{3/2}; jkr's c0 is E* itself
    e_equiv = cm[0] if choice.normal == "jkr" else 0.75 * cm[0]
    return mat.hertz_contact_time(m_eff, r_eff, e_equiv, max(speed, 1e-3))


def default_timestep(choice: ModelChoice, cm: np.ndarray, tc: float, r_eff: float, speed: float) -> float:
    """t_c / 400, and for an adhesive normal model small enough that the bodies cross its
    tensile range in 100 steps or more at ``speed`` (m/s): jkr's |δ_sep|; dmt's overlap at
    which the Hertz force equals the pull-off force, (F_po / ((4/3) E* √R*))^(2/3) — so the
    most tensile force is sampled within 0.1 % of −F_po."""
    dt = tc / 400.0
    if choice.normal == "jkr":
        dt = min(dt, abs(choice.separation(cm, r_eff)) / (100.0 * speed))
    elif choice.normal == "dmt":
        fpo = 4.0 * math.pi * cm[1] * r_eff
        dt = min(dt, (fpo / (cm[0] * math.sqrt(r_eff))) ** (2.0 / 3.0) / (100.0 * speed))
    return dt


def simulate_model_collision(spec, device: str = "cpu") -> dict:
    """Run :class:`hopperflow.engines.collide.CollisionSpec` ``spec`` with its sub-models (SI units);
    ``device = "cuda"``: the same integrator and sub-models compiled as CUDA device functions
    (one thread; numba's CUDA simulator where there is no GPU)."""
    choice = spec.model_choice()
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
    e_star = mat.effective_modulus(spec.youngs_modulus, spec.poisson_ratio, E2, nu2)
    g_star = mat.effective_shear_modulus(spec.youngs_modulus, spec.poisson_ratio, E2, nu2)
    cm = choice.coefficients(e_star, g_star, spec.restitution, spec.friction, wall=not two)
    m_eff = 0.5 * m if two else m
    r_eff = 0.5 * R if two else R
    sep = choice.separation(cm, r_eff)
    rolling_run = spec.roll or spec.incline_deg > 0 or spec.twist
    v_ref = spec.speed * (2.0 if two else 1.0)
    tc = contact_time(choice, cm, m_eff, r_eff, v_ref if not rolling_run else max(spec.speed, 0.1))
    dt = spec.timestep if spec.timestep is not None else default_timestep(choice, cm, tc, r_eff, v_ref)
    g = spec.gravity
    gvec = np.array([0.0, 0.0, -g])
    th = math.radians(spec.angle_deg)
    vt, vn = spec.speed * math.sin(th), spec.speed * math.cos(th)
    if rolling_run:
        if two:
            raise ValueError("--roll, --incline and --twist need --target wall")
        if not g > 0:
            g = mat.GRAVITY
        # start at the static overlap under gravity (Hertz), so the normal force is m g at once
        d0 = (m * g / (cm[0] * math.sqrt(R))) ** (2.0 / 3.0) if choice.normal != "hooke" else m * g / cm[0]
        if choice.normal == "jkr":
            d0 = 0.0
        x = np.array([[0.0, 0.0, R - d0]])
        v = np.zeros((1, 3))
        w = np.zeros((1, 3))
        gvec = np.array([0.0, 0.0, -g])
        if spec.roll:
            v[0, 0] = spec.speed
            w[0, 1] = spec.speed / R
        if spec.incline_deg > 0:
            a = math.radians(spec.incline_deg)
            gvec = np.array([g * math.sin(a), 0.0, -g * math.cos(a)])
        if spec.twist:
            w[0, 2] = spec.spin
        rad, mass, inert = np.array([R]), np.array([m]), np.array([inertia])
        mu_r = choice.resolved(wall=True).get("rolling_friction")
        if spec.duration is not None:
            duration = spec.duration
        elif spec.roll and mu_r:
            duration = 2.0 * 7.0 * spec.speed / (5.0 * mu_r * g)
        else:
            duration = 0.5
        nmax = int(duration / dt) + 1
        mode = 1 if spec.roll else 2
    else:
        if two:
            x = np.array([[0.0, 0.0, -R], [0.0, 0.0, R]])
            v = np.array([[vt, 0.0, vn], [-vt, 0.0, -vn]])
            w = np.array([[0.0, spec.spin, 0.0], [0.0, spec.spin, 0.0]])
            rad, mass, inert = np.array([R, R]), np.array([m, m]), np.array([inertia, inertia])
        else:
            x = np.array([[0.0, 0.0, R]])
            v = np.array([[vt, 0.0, -vn]])
            w = np.array([[0.0, spec.spin, 0.0]])
            rad, mass, inert = np.array([R]), np.array([m]), np.array([inertia])
        nmax = int(50 * tc / dt) + 1000
        mode = 0
    if nmax > 20_000_000:
        raise ValueError(
            f"this run needs {nmax} steps of {dt:.3g} s (more than 2e7): give a larger --timestep or a shorter --duration"
        )
    rec = np.zeros((min(nmax, 2_000_000) if mode == 0 else 1, 4))
    every = max(1, nmax // 20000)
    traj = np.zeros((nmax // every + 2, 7))
    work = (np.zeros((len(rad), 3)), np.zeros((len(rad), 3)), np.zeros(N_HIST))
    args = (two, dt, nmax, gvec, x, v, w, rad, mass, inert, cm, sep, mode, rec, traj, every) + work
    if device == "cuda":
        k, steps, separated, kt = run_on_gpu(choice, args)
    else:
        k, steps, separated, kt = integrator(choice)(*args)
    rec = rec[:k]
    traj = traj[:kt]
    out: dict = {
        "target": spec.target,
        "model": choice.chosen,
        "timestep_s": dt,
        "contact_time_s": tc,
        "steps": int(steps),
        "device": device,
    }
    if rolling_run:
        out.update(_rolling_results(spec, traj, x, v, w, R, dt))
        return out
    if two:
        vn_after = -v[0, 2]
        e_n = (v[1, 2] - v[0, 2]) / (2 * vn)
    else:
        vn_after = v[0, 2]
        e_n = vn_after / vn
    out.update(
        {
            "contact_duration_s": float(rec[-1, 0] - rec[0, 0] + dt) if k else 0.0,
            "max_normal_force_N": float(rec[:, 2].max()) if k else 0.0,
            "min_normal_force_N": float(rec[:, 2].min()) if k else 0.0,
            "max_overlap_m": float(rec[:, 1].max()) if k else 0.0,
            "max_tangential_force_N": float(rec[:, 3].max()) if k else 0.0,
            "restitution_normal": float(e_n),
            "rebound_normal_velocity_m_s": float(vn_after),
            "rebound_tangential_velocity_m_s": float(v[0, 0]),
            "rebound_angular_velocity_rad_s": float(w[0, 1]),
            "rebound_angle_deg": float(math.degrees(math.atan2(abs(v[0, 0]), vn_after))),
            "incident_normal_velocity_m_s": vn,
            "incident_tangential_velocity_m_s": vt,
            "separated": bool(separated),
            "stuck": bool(k > 0 and not separated),
            "history": {
                "time_s": rec[:, 0],
                "overlap_m": rec[:, 1],
                "normal_force_N": rec[:, 2],
                "tangential_force_N": rec[:, 3],
            },
        }
    )
    return out


def _rolling_results(spec, traj, x, v, w, R, dt) -> dict:
    t, vx = traj[:, 0], traj[:, 3]
    out: dict = {
        "final_velocity_m_s": [float(c) for c in v[0]],
        "final_angular_velocity_rad_s": [float(c) for c in w[0]],
        "distance_m": float(x[0, 0]),
        "duration_s": float(t[-1]) if len(t) else 0.0,
    }
    if spec.roll:
        V = spec.speed
        sel = (vx < 0.8 * V) & (vx > 0.2 * V)
        decel = float(-np.polyfit(t[sel], vx[sel], 1)[0]) if sel.sum() >= 3 else float("nan")
        stopped = bool(v[0, 0] <= 0.0)
        out.update(
            {
                "rolling_deceleration_m_s2": decel,
                "stop_distance_m": float(x[0, 0]) if stopped else float("nan"),
                "stopped": stopped,
            }
        )
    if spec.twist:
        wz = traj[:, 6]
        down = np.nonzero(wz <= 0.0)[0] if spec.spin > 0 else np.nonzero(wz >= 0.0)[0]
        out["final_spin_rad_s"] = float(w[0, 2])
        out["initial_spin_rad_s"] = float(spec.spin)
        # when the spin about the normal first reached 0 (s; None: it did not)
        out["spin_stop_time_s"] = float(t[down[0]]) if len(down) else None
    return out
