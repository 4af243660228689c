"""A binary collision through LAMMPS, recorded every step: the cross-check of the contact law.

Sphere–sphere: two atoms with ``pair_style granular`` / ``gran/hertz/history``; sphere–wall: one
atom against a ``fix wall/gran`` plane (x = 0). Sphere 1 starts just out of contact and moves
along +x (the normal) at ``speed·cos(angle)`` with a tangential component ``speed·sin(angle)``
along z and spin ``spin`` (rad/s) about y; sphere 2 (when present) starts at rest. No gravity.
:func:`lammps_twist`: one sphere resting on the wall under gravity, spinning about the normal.
Everything SI; the same scenario constants as a hopper run (a resolved
:class:`~hopperflow.model.setup.Setup`, or a scenario).
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from ...model.setup import SetupOrScenario
from .laws import law_commands
from .runner import LammpsError, find_lammps, run_lammps


def lammps_collision(
    scenario: SetupOrScenario,
    *,
    diameter: float | None = None,
    speed: float = 1.0,
    angle_deg: float = 0.0,
    spin: float = 0.0,
    wall: bool = False,
    dt: float | None = None,
    steps: int | None = None,
    workdir: str | Path | None = None,
) -> dict[str, np.ndarray | float]:
    """Run one collision; returns per-step arrays ``time`` (s), ``overlap`` (m), ``normal_force``
    (N, on sphere 1 along the contact normal, > 0 repulsive), ``tangential_force`` (N, z
    component on sphere 1), ``x1 v1 w1`` (sphere 1 state, (n,3)), and the rebound values
    ``restitution`` (−v_n,out / v_n,in), ``v_out`` (3,), ``w_out`` (3,)."""
    from ...model.materials import effective_modulus, hertz_contact_time, sphere_mass

    d = diameter if diameter is not None else scenario.particles.diameter
    rho = scenario.particles.density
    r = 0.5 * d
    m = sphere_mass(d, rho)
    E, nu = scenario.material.youngs_modulus, scenario.material.poisson_ratio
    if dt is None or steps is None:
        m_eff, r_eff = (m, r) if wall else (0.5 * m, 0.5 * r)
        tc = hertz_contact_time(m_eff, r_eff, effective_modulus(E, nu, E, nu), speed)
        dt = dt if dt is not None else tc / 200.0
        steps = steps if steps is not None else int(1.6 * tc / dt) + 20
    vn = speed * math.cos(math.radians(angle_deg))
    vt = speed * math.sin(math.radians(angle_deg))
    gap = 1.5 * vn * dt  # contact begins between steps 1 and 2 (never exactly at a step)
    law = law_commands(scenario)
    L = 4.0 * d + gap
    lines = [
        "units si",
        "atom_style sphere",
        "atom_modify map array",
        "boundary f f f",
        "newton off",
        "comm_modify vel yes",
        f"region box block {-L:.12g} {L:.12g} {-L:.12g} {L:.12g} {-L:.12g} {L:.12g}",
        "create_box 1 box",
    ]
    if wall:
        # wall plane at x = 0 facing +x; the sphere starts at x = r + gap moving toward −x
        lines += [f"create_atoms 1 single {r + gap:.15g} 0 0"]
    else:
        lines += ["create_atoms 1 single 0 0 0", f"create_atoms 1 single {d + gap:.15g} 0 0"]
    lines += [
        f"set group all diameter {d:.15g}",
        f"set group all density {rho:.15g}",
        law.pair_style,
        law.pair_coeff,
        f"neighbor {0.5 * d:.12g} bin",
        "neigh_modify delay 0 every 1 check yes",
        f"timestep {dt:.15g}",
    ]
    if wall:
        lines += [
            f"velocity all set {-vn:.15g} 0 {vt:.15g}",
            f"set atom 1 omega 0 {spin:.15g} 0",
            f"fix w all wall/gran {law.wall_args} xplane 0 NULL",
        ]
        sx = "-1"  # normal from the wall to the sphere is +x; sphere 1 moves in −x
    else:
        lines += [
            "velocity all set 0 0 0",
            f"set atom 1 vx {vn:.15g} vz {vt:.15g}",
            f"set atom 1 omega 0 {spin:.15g} 0",
        ]
        sx = "1"
    frames = _integrate_and_read(lines, "collision", 1, steps, workdir)
    step = np.array([fr[0] for fr in frames], dtype=float)
    a1 = np.array([fr[1][0] for fr in frames])
    x1, v1, w1, f1 = a1[:, 1:4], a1[:, 4:7], a1[:, 7:10], a1[:, 10:13]
    a = a1
    if wall:
        # contact normal on the sphere: +x (away from the wall); distance = x1
        dist = x1[:, 0]
        n = np.tile([1.0, 0.0, 0.0], (len(a), 1))
        overlap = r - dist
    else:
        x2 = np.array([fr[1][1][1:4] for fr in frames])
        rel = x1 - x2
        dist = np.linalg.norm(rel, axis=1)
        n = rel / dist[:, None]
        overlap = d - dist
    fn = np.einsum("ij,ij->i", f1, n)
    ft = f1 - fn[:, None] * n
    v_out = v1[-1]
    if wall:
        e = np.dot(v_out, n[-1]) / vn
    else:
        # two equal spheres: sphere 2's velocity from momentum conservation (v2 = v1_0 − v1)
        v2_out = np.array([vn, 0.0, vt]) - v_out
        e = np.dot(v_out - v2_out, n[-1]) / vn
    return {
        "time": step * dt,
        "overlap": np.maximum(overlap, 0.0) * (overlap > 0),
        "normal_force": fn,
        "tangential_force": ft[:, 2],
        "x1": x1,
        "v1": v1,
        "w1": w1,
        "restitution": float(e),
        "v_out": v_out,
        "w_out": w1[-1],
        "dt": dt,
        "steps": steps,
        "sign": float(sx),
    }


def _integrate_and_read(lines: list[str], name: str, every: int, steps: int, workdir) -> list[tuple[int, np.ndarray]]:
    """``lines`` (the set-up) + nve/sphere and a dump of every atom's id, x, v, ω, f every ``every``
    steps for ``steps`` steps, run by LAMMPS on one rank in a temporary folder under ``workdir``;
    returns the dump's frames (:func:`_read_frames`)."""
    lines = lines + [
        "fix nve all nve/sphere",
        f"dump rec all custom {every} {name}.dump id x y z vx vy vz omegax omegay omegaz fx fy fz",
        "dump_modify rec sort id format float %.17g",
        "thermo 0",
        f"run {steps}",
    ]
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        wd = Path(tmp)
        (wd / f"in.{name}").write_text("\n".join(lines) + "\n")
        run_lammps(find_lammps(1), wd / f"in.{name}", wd)
        return _read_frames(wd / f"{name}.dump")


def _read_frames(path: Path) -> list[tuple[int, np.ndarray]]:
    """(timestep, atoms array sorted by id) per frame of a ``dump custom`` text file."""
    frames = []
    try:
        lines = path.read_text().splitlines()
    except OSError as err:
        raise LammpsError(f"LAMMPS collision output unreadable: {err}") from None
    k = 0
    while k < len(lines):
        if lines[k].startswith("ITEM: TIMESTEP"):
            step = int(lines[k + 1])
            n = int(lines[k + 3])
            k += 9  # TIMESTEP, value, NUMBER, value, BOX + 3 lines, ATOMS header
            rows = np.array([[float(v) for v in lines[k + i].split()] for i in range(n)])
            frames.append((step, rows))
            k += n
        else:
            k += 1
    return frames[1:]  # frame 0 is the state before the first step


def lammps_twist(
    scenario: SetupOrScenario,
    *,
    diameter: float,
    overlap: float,
    spin: float,
    gravity: float,
    dt: float,
    steps: int,
    every: int = 1,
    workdir: str | Path | None = None,
) -> dict[str, np.ndarray]:
    """A sphere resting on the wall plane x = 0 (``fix wall/gran``) under gravity ``gravity``
    (m/s², along −x, the wall normal) from the overlap ``overlap`` (m), at rest but spinning
    about the normal at ``spin`` (rad/s): the twisting-resistance counterpart of
    ``collide --twist`` (:mod:`hopperflow.engines.collide_model`). Returns ``time`` (s) and
    ``spin`` (ω_x, rad/s) every ``every`` steps, and ``x`` (m) of the centre."""
    d = diameter
    r = 0.5 * d
    rho = scenario.particles.density
    law = law_commands(scenario)
    L = 4.0 * d
    lines = [
        "units si",
        "atom_style sphere",
        "atom_modify map array",
        "boundary f f f",
        "newton off",
        "comm_modify vel yes",
        f"region box block {-L:.12g} {L:.12g} {-L:.12g} {L:.12g} {-L:.12g} {L:.12g}",
        "create_box 1 box",
        f"create_atoms 1 single {r - overlap:.15g} 0 0",
        f"set group all diameter {d:.15g}",
        f"set group all density {rho:.15g}",
        law.pair_style,
        law.pair_coeff,
        f"neighbor {0.5 * d:.12g} bin",
        "neigh_modify delay 0 every 1 check yes",
        f"timestep {dt:.15g}",
        "velocity all set 0 0 0",
        f"set atom 1 omega {spin:.15g} 0 0",
        f"fix w all wall/gran {law.wall_args} xplane 0 NULL",
        f"fix g all gravity {gravity:.15g} vector -1 0 0",
    ]
    frames = _integrate_and_read(lines, "twist", every, steps, workdir)
    step = np.array([fr[0] for fr in frames], dtype=float)
    a = np.array([fr[1][0] for fr in frames])
    return {"time": step * dt, "spin": a[:, 7], "x": a[:, 1]}
