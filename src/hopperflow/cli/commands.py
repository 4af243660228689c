"""The command line (typer). Thin: every command calls the library.

Bad input exits with status 2 and one message naming the field, the value and what is allowed.
"""

from __future__ import annotations

import json
import sys
from enum import Enum
from pathlib import Path

import typer

from ..model.scenario import ScenarioError, load_scenario

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="DEM simulation of granular discharge from hoppers, and the Beverloo-law analysis.",
)


def _fail(msg: str, code: int = 2) -> None:
    typer.echo(f"error: {msg}", err=True)
    raise typer.Exit(code)


# the choices come from the registries: an engine that is not available here (gpu until it
# exists) is not offered, and a registered law is a --law choice
from ..engines.registry import available_engines  # noqa: E402
from ..model.contact.registry import law_names  # noqa: E402

EngineName = Enum("EngineName", {n: n for n in available_engines()}, type=str)  # type: ignore[misc]  # members from the registry


@app.command()
def run(
    scenario: str = typer.Argument(..., help="a preset (quick, paper-mini, paper, hall) or a scenario TOML file"),
    out: Path | None = typer.Option(None, "--out", "-o", help="run directory (default runs/<name>)"),
    set_: list[str] = typer.Option([], "--set", help="override a field: section.field=value (repeatable)"),
    from_bed: Path | None = typer.Option(
        None,
        "--from",
        help="start from a bed instead of filling: a run's bed.npz, a CSV "
        "(x,y,z,diameter[,vx,vy,vz]) or a LAMMPS data file (atom style sphere)",
    ),
    engine: EngineName | None = typer.Option(
        None, "--engine", help="native (default), " + ", ".join(n for n in available_engines() if n != "native")
    ),
    ranks: int | None = typer.Option(None, "--ranks", help="MPI ranks for --engine lammps"),
    lammps_command: str | None = typer.Option(None, "--lammps-command", help="site LAMMPS command, e.g. 'srun lmp'"),
    deck_only: bool = typer.Option(
        False, "--deck-only", help="lammps: write the input deck and a batch script, do not run"
    ),
    threads: int | None = typer.Option(None, "--threads", help="CPU threads (default: all cores)"),
    fresh: bool = typer.Option(
        False,
        "--fresh",
        help="start over: remove every file of a previous run in "
        "--out (its checkpoint, or a finished run of another scenario)",
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar"),
    dry_run: bool = typer.Option(
        False, "--dry-run", help="print the cost (Δt, particle-steps, wall time on this machine) and exit"
    ),
) -> None:
    """Fill the hopper, open the outlet and measure the discharge; writes a run directory. The
    cost (Δt, particle-steps, the wall time at this machine's measured speed) is printed first."""
    overrides = _run_overrides(set_, engine, ranks, lammps_command, threads)
    s, bed = _load_run_scenario(scenario, overrides, from_bed)
    cost = _print_run_cost(s, bed, dry_run)
    if dry_run:
        return
    if s.engine.name == "gpu" and not deck_only:
        from ..engines.gpu import unavailable_reason

        if why := unavailable_reason():
            _fail(why)
    out_dir = out or Path("runs") / s.name
    if deck_only:
        _write_lammps_deck(s, out_dir, bed)
        return
    res = _run_with_progress(s, out_dir, bed, cost, quiet=quiet, fresh=fresh)
    _print_run_summary(s, out_dir, res.summary)


def _run_overrides(set_: list[str], engine, ranks: int | None, lammps_command: str | None, threads: int | None):
    """The --set overrides, then the engine options as the overrides they stand for."""
    overrides = list(set_)
    if engine is not None:
        overrides.append(f"engine.name={json.dumps(engine.value)}")
    if ranks is not None:
        overrides.append(f"engine.ranks={ranks}")
    if lammps_command is not None:
        overrides.append(f"engine.lammps_command={json.dumps(lammps_command)}")
    if threads is not None:
        overrides.append(f"engine.threads={threads}")
    return overrides


def _load_run_scenario(scenario: str, overrides: list[str], from_bed: Path | None):
    """(scenario, bed or None): the scenario with its overrides and the start checks every entry
    point shares (:func:`hopperflow.workflows.checks.check_start`); bad input exits with status 2."""
    try:
        s = load_scenario(scenario, overrides)
        from ..workflows.checks import check_start

        bed = check_start(s, from_bed).bed  # the checks every entry point shares (hopperflow.workflows.checks)
    except (ScenarioError, ValueError) as err:
        _fail(str(err))
    return s, bed


def _print_run_cost(s, bed, dry_run: bool):
    """Print the run's cost (:func:`hopperflow.workflows.cost.run_cost`) and return it; None when
    it cannot be estimated (an error for --dry-run, which only prints the cost)."""
    from ..workflows.cost import cost_text, run_cost

    try:
        cost = run_cost(s, bed=bed)
    except (ArithmeticError, ValueError) as err:  # the run itself says what is wrong, with the field
        if dry_run:
            _fail(f"the cost cannot be estimated: {err}")
        cost = None
        typer.echo(f"cost: not estimated ({type(err).__name__}: {err})")
    if cost is not None:
        typer.echo(cost_text(cost))
    return cost


def _write_lammps_deck(s, out_dir: Path, bed) -> None:
    """--deck-only: the LAMMPS input deck and batch script, not run."""
    if s.engine.name != "lammps":
        _fail("--deck-only needs --engine lammps")
    from ..engines import lammps

    path = lammps.write_deck(s, out_dir, bed=bed)
    typer.echo(f"wrote {path}")


def _run_with_progress(s, out_dir: Path, bed, cost, *, quiet: bool, fresh: bool):
    """The run (:func:`hopperflow.workflows.api.run_scenario`) under the progress bar, its ETA
    started from the cost estimate; every failure exits with one line (status 1, 2, or 130 when
    interrupted)."""
    from ..engines.base import SimulationError
    from ..io.rundir import RunDirError, interrupt_guard, os_error_line
    from ..present.progress import RunProgress
    from ..workflows.api import run_scenario

    try:
        # progress.json is written by run_scenario (track_run) once the directory is locked and checked,
        # so a refused run leaves the directory as it was
        prog = RunProgress(s.name, disable=quiet, run_time=s.protocol.run_time)
        # the ETA from the start: the estimate above until the run has measured its own pace
        if cost is not None:
            prog.state["eta_s"] = prog.state["estimated_wall_s"] = cost.wall_time_s
        with interrupt_guard(), prog:
            return run_scenario(s, out_dir, from_bed=bed, progress=prog, resume=not fresh)
    except SimulationError as err:
        _fail(f"the run stopped: {err}\n(what was measured before is kept in {out_dir})", code=1)
    except RunDirError as err:
        _fail(str(err), code=err.code)
    except (ScenarioError, ValueError) as err:
        _fail(str(err))
    except OSError as err:
        if err.filename is None:  # a failed write() names no file: at least the directory
            err.filename = str(out_dir)
        _fail(os_error_line(err), code=1)
    except KeyboardInterrupt as err:  # an engine's Interrupted may say where it stopped (the LAMMPS engine's)
        _fail(
            str(err) or f"interrupted; rerun the same command to resume (from {out_dir / 'checkpoint.npz'})", code=130
        )
    raise AssertionError("unreachable: _fail exits")


def _print_run_summary(s, out_dir: Path, sm: dict) -> None:
    """Record this machine's speed, then print the run's one-line summary and its figure."""
    from ..workflows.cost import record_speed

    record_speed(
        s.engine.name, s.engine.threads, sm.get("particles_inserted") or 0, sm.get("particle_steps_per_s") or 0
    )
    q = sm.get("steady_flow_rate_kg_s")
    typer.echo(
        f"{out_dir}: {sm['particles_inserted']} of {sm['particles_requested']} particles inserted; "
        f"bed height h = {sm['bed_height_m']:.3g} m above z = 0 ("
        + (
            f"Pi_h = {sm['pi_h']:.3g}"
            if sm.get("pi_h") is not None
            else "Pi_h not applicable: the bed ends in the cone"
        )
        + "); "
        f"regime {sm['regime']}; steady Q = "
        + (f"{q:.4g} kg/s" if q else "none")
        + f"; {sm['particle_steps_per_s']:.3g} particle-steps/s"
    )
    # how the regime's samples were taken: bins merged for too few spheres, a partial last bin
    for note in (sm.get("counting") or {}).get("notes") or []:
        typer.echo(f"note: {note}")
    typer.echo(f"figure: {out_dir / 'flow_rate.png'}")
    if (out_dir / "fields").is_dir():
        typer.echo(f"fields: {out_dir / 'fields'} (npz, vtu); their figures: hopperflow analyze {out_dir}")


class Target(str, Enum):
    wall = "wall"
    sphere = "sphere"


Law = Enum("Law", {n: n for n in law_names()}, type=str)  # type: ignore[misc]  # members from the registry


@app.command()
def collide(
    target: Target = typer.Option(
        Target.wall,
        "--target",
        help="wall: one sphere on a flat wall; sphere: two equal spheres, each at --speed towards the other",
    ),
    law: Law = typer.Option(Law["hertz_mindlin"], "--law"),
    radius: float = typer.Option(0.05, "--radius", help="sphere radius R (m)"),
    density: float = typer.Option(3000.0, "--density", help="solid density (kg/m^3)"),
    youngs_modulus: float = typer.Option(7.1e7, "--youngs-modulus", help="E (Pa)"),
    poisson_ratio: float = typer.Option(0.33, "--poisson-ratio", help="nu, in (-1, 0.5)"),
    restitution: float = typer.Option(0.5, "--restitution", help="input restitution e, in (0, 1]"),
    friction: float = typer.Option(0.5, "--friction", help="Coulomb friction mu"),
    speed: float = typer.Option(1.0, "--speed", help="impact speed V of each body (m/s)"),
    angle: float = typer.Option(0.0, "--angle", help="incidence angle from the normal (degrees, [0, 90))"),
    spin: float = typer.Option(
        0.0,
        "--spin",
        help="spin about the axis normal to the plane of incidence (rad/s); > 0 = rolling forward (topspin)",
    ),
    wall_youngs_modulus: float | None = typer.Option(None, "--wall-youngs-modulus", help="Pa"),
    wall_poisson_ratio: float | None = typer.Option(None, "--wall-poisson-ratio"),
    rigid_wall: bool = typer.Option(False, "--rigid-wall", help="infinitely stiff wall"),
    timestep: float | None = typer.Option(
        None, "--timestep", help="s (default: contact time / 400; allowed t_c/1e5 to the stable t_c/10)"
    ),
    kn: float | None = typer.Option(None, "--kn", help="hertz_history normal stiffness (Pa)"),
    kt: float | None = typer.Option(None, "--kt", help="hertz_history tangential stiffness (Pa)"),
    gamma_n: float | None = typer.Option(None, "--gamma-n", help="hertz_history normal damping (1/(m s))"),
    gamma_t: float | None = typer.Option(None, "--gamma-t", help="hertz_history tangential damping"),
    history: Path | None = typer.Option(None, "--history", help="write the force-time history CSV here"),
    # docs/physics.md, contact sub-models: a model composed of sub-models (LAMMPS pair_style granular's names)
    normal: str | None = typer.Option(None, "--normal", help="hooke, hertz, hertz/material, dmt, jkr"),
    damping: str | None = typer.Option(
        None, "--damping", help="velocity, mass_velocity, viscoelastic, tsuji, coeff_restitution"
    ),
    tangential: str | None = typer.Option(
        None, "--tangential", help="linear_nohistory, linear_history, mindlin, mindlin_rescale"
    ),
    rolling: str | None = typer.Option(None, "--rolling", help="none, sds, epsd"),
    twisting: str | None = typer.Option(None, "--twisting", help="none, marshall, sds"),
    cohesion: str | None = typer.Option(None, "--cohesion", help="none, sjkr"),
    surface_energy: float | None = typer.Option(None, "--surface-energy", help="gamma (J/m^2), dmt / jkr"),
    cohesion_energy_density: float | None = typer.Option(None, "--cohesion-energy-density", help="sjkr k_coh (J/m^3)"),
    rolling_friction: float | None = typer.Option(None, "--rolling-friction", help="mu_r, sds / epsd"),
    rolling_stiffness: float | None = typer.Option(None, "--rolling-stiffness", help="sds k_r (N/m)"),
    rolling_damping: float | None = typer.Option(None, "--rolling-damping", help="sds kg/s, epsd N m s"),
    twisting_stiffness: float | None = typer.Option(None, "--twisting-stiffness", help="sds k_tw (N m/rad)"),
    twisting_damping: float | None = typer.Option(None, "--twisting-damping", help="sds (N m s/rad)"),
    twisting_friction: float | None = typer.Option(None, "--twisting-friction", help="sds mu_tw (m)"),
    normal_stiffness: float | None = typer.Option(None, "--normal-stiffness", help="hooke N/m, hertz Pa"),
    normal_damping: float | None = typer.Option(
        None, "--normal-damping", help="velocity kg/s, mass_velocity 1/s, viscoelastic 1/(m s)"
    ),
    tangential_stiffness: float | None = typer.Option(
        None, "--tangential-stiffness", help="linear_history N/m, mindlin Pa (default 8 G*)"
    ),
    tangential_damping_ratio: float | None = typer.Option(
        None, "--tangential-damping-ratio", help="x_gamma_t (default 0.5)"
    ),
    roll: bool = typer.Option(
        False, "--roll", help="roll on the wall from v = V, omega = V/R under gravity; reports the deceleration"
    ),
    incline: float = typer.Option(0.0, "--incline", help="rest on the wall tilted by this angle (degrees)"),
    twist: bool = typer.Option(False, "--twist", help="rest on the wall spinning about the normal at --spin"),
    duration: float | None = typer.Option(None, "--duration", help="s, of a --roll / --incline / --twist run"),
    gravity: float = typer.Option(0.0, "--gravity", help="m/s^2 along -z (--roll/--incline/--twist: 9.81)"),
    engine: str = typer.Option(
        "native",
        "--engine",
        help="native, or lammps: the same impact through LAMMPS pair_style granular (sub-model options; "
        "prints both engines' restitution and extreme forces)",
    ),
) -> None:
    """A binary collision with the engine's contact law, printed as JSON.

    Sign conventions: the contact normal is +z (wall: the plane z = 0, the sphere comes from
    above; two spheres: A below B, values reported for A in a frame whose +z points from A to
    B). The angle is from the normal (0 = head-on); the incident tangential velocity is +x.
    Spin is about +y; W > 0 is the sense of rolling forward along +x (topspin); both spheres get
    (0, W, 0). Rebound normal velocity > 0 means moving away from the contact; the rebound
    tangential velocity is the centre's, along x; the rebound angle is atan(|v_t|/v_n) from the
    normal. restitution_normal = rebound / incident normal (relative) speed.
    """
    from ..engines.collide import CollisionSpec

    spec = CollisionSpec(
        target=target.value,
        law=law.value,
        radius=radius,
        density=density,
        youngs_modulus=youngs_modulus,
        poisson_ratio=poisson_ratio,
        restitution=restitution,
        friction=friction,
        speed=speed,
        angle_deg=angle,
        spin=spin,
        wall_youngs_modulus=wall_youngs_modulus,
        wall_poisson_ratio=wall_poisson_ratio,
        rigid_wall=rigid_wall,
        timestep=timestep,
        kn=kn,
        kt=kt,
        gamma_n=gamma_n,
        gamma_t=gamma_t,
        gravity=gravity,
        normal=normal,
        damping=damping,
        tangential=tangential,
        rolling=rolling,
        twisting=twisting,
        cohesion=cohesion,
        surface_energy=surface_energy,
        cohesion_energy_density=cohesion_energy_density,
        rolling_friction=rolling_friction,
        rolling_stiffness=rolling_stiffness,
        rolling_damping=rolling_damping,
        twisting_stiffness=twisting_stiffness,
        twisting_damping=twisting_damping,
        twisting_friction=twisting_friction,
        normal_stiffness=normal_stiffness,
        normal_damping=normal_damping,
        tangential_stiffness=tangential_stiffness,
        tangential_damping_ratio=tangential_damping_ratio,
        roll=roll,
        incline_deg=incline,
        twist=twist,
        duration=duration,
    )
    _check_collide_options(spec, history, engine)
    res = _collide_on(engine, spec)
    _write_collision_history(res.pop("history", None), history)
    typer.echo(json.dumps(res, indent=2))


def _check_collide_options(spec, history: Path | None, engine: str) -> None:
    """The option combinations collide refuses before running anything."""
    if spec.rigid_wall and (spec.wall_youngs_modulus is not None or spec.wall_poisson_ratio is not None):
        _fail("--rigid-wall excludes --wall-youngs-modulus / --wall-poisson-ratio")
    if spec.law != "hertz_history" and any(v is not None for v in (spec.kn, spec.kt, spec.gamma_n, spec.gamma_t)):
        _fail("--kn/--kt/--gamma-n/--gamma-t apply to --law hertz_history only")
    if history is not None and not history.parent.is_dir():
        _fail(f"--history {history}: the directory {history.parent} does not exist")
    if engine not in ("native", "lammps"):
        _fail(f"--engine = {engine!r}: expected 'native' or 'lammps'")
    if engine == "lammps" and not spec.composed():
        _fail("--engine lammps: give the model as sub-models (--normal, --damping, --tangential, ...)")


def _collide_on(engine: str, spec) -> dict:
    """The collision on the native engine, or on both (``{"lammps": ..., "native": ...}``, the
    native one without its history) for --engine lammps, after refusing what LAMMPS lacks."""
    from ..engines.collide import simulate_collision

    try:
        if engine == "lammps":  # refuse what LAMMPS lacks before running anything
            from ..engines.lammps.submodels import unsupported

            spec.validate()
            bad = unsupported(spec.model_choice())
            if bad:
                _fail("--engine lammps: " + "; ".join(bad))
        res = simulate_collision(spec)
        if engine == "lammps":
            from ..engines.lammps.collide_model import lammps_model_collision
            from ..engines.lammps.runner import LammpsError

            try:
                lmp = lammps_model_collision(spec, res)
            except LammpsError as err:
                _fail(f"--engine lammps: {err}", code=1)
            res.pop("history", None)
            res = {"lammps": lmp, "native": res}
    except ValueError as err:
        _fail(str(err))
    return res


def _write_collision_history(hist: dict | None, history: Path | None) -> None:
    """--history: the force-time history as CSV, one column per quantity."""
    if history is None or hist is None:
        return
    import numpy as np

    try:
        np.savetxt(history, np.column_stack([hist[k] for k in hist]), delimiter=",", header=",".join(hist), comments="")
    except OSError as err:
        from ..io.rundir import os_error_line

        _fail(os_error_line(err), code=1)


from . import study as cli_study  # noqa: E402  (plain imports: a broken command fails loudly)
from . import tools as cli_tools

cli_tools.register(app)  # status, movie, init
cli_study.register(app)


def main() -> None:
    try:
        app()
    except ScenarioError as err:  # safety net: never a traceback for bad input
        typer.echo(f"error: {err}", err=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
