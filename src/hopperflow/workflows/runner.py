"""Run one scenario with the engine it names and write the self-describing run directory
(docs/spec.md §8; file list in docs/INTERFACES.md)."""

from __future__ import annotations

import json
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._version import __version__
from ..engines.base import TIMESERIES_COLUMNS, EngineOutput, SimulationError
from ..io.files import json_safe, write_json
from ..io.files import read_timeseries as _read_timeseries
from ..io.files import write_timeseries as _write_timeseries
from ..io.particles import ParticleSet, read_particles, save_bed, write_lammps_dump
from ..measure.bed import fill_state, measure_bed
from ..model.particles_summary import particles_summary
from ..model.scenario import Scenario, ScenarioError
from ..model.setup import Setup, resolve, thaw, unwrap
from ..model.timestep import choose_timestep  # noqa: F401  (re-exported)


@dataclass
class RunResult:
    out_dir: Path
    summary: dict
    output: EngineOutput | None = None  # the engine's data (None when a finished run was found)


def _engine_module(name: str):
    """The engine registered as ``name`` (:mod:`hopperflow.engines.registry`)."""
    from ..engines.registry import get_engine

    return get_engine(name)


def write_timeseries(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """timeseries.csv: the built-in columns, then any registered extra measurement's."""
    cols = list(TIMESERIES_COLUMNS) + [c for c in arrays if c not in TIMESERIES_COLUMNS]
    _write_timeseries(path, arrays, cols)


def read_timeseries(path: Path) -> dict[str, np.ndarray]:
    """timeseries.csv → {column: array} (:func:`hopperflow.io.files.read_timeseries`)."""
    return _read_timeseries(path)


def _versions(engine: str, module=None) -> dict:
    """versions.json: the library versions, plus what the engine says of itself (an engine
    module's optional ``versions()``: the GPU's device name and CUDA versions, LAMMPS's
    version)."""
    import numba
    import scipy

    v = {
        "hopperflow": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "scipy": scipy.__version__,
        "engine": engine,
        "platform": platform.platform(),
    }
    own = getattr(module, "versions", None)
    if callable(own):
        try:
            v.update({f"{engine}_{k}" if k in v else k: val for k, val in own().items()})
        except Exception as err:  # noqa: BLE001  (a version string must never stop a run)
            v["engine_versions_error"] = f"{type(err).__name__}: {err}"
    return v


def _resolved(s) -> Setup:
    """``s`` when it is the run's resolved :class:`~hopperflow.model.setup.Setup`, else the scenario
    resolved (a direct call of :func:`summarize` or :func:`write_outputs` with a scenario)."""
    return s if isinstance(s, Setup) else resolve(s)


def summarize(s: Setup | Scenario, out: EngineOutput, classify) -> dict:
    """summary.json content from an engine's output (engine-independent). ``s``: the run's resolved
    :class:`~hopperflow.model.setup.Setup` (or a scenario, resolved here), whose resolved values
    (size bounds, contact constants) the summary reports. ``classify`` is the
    regime classifier of the layer above (``classify_discharge(timeseries, *, sample_interval,
    clog_time)`` → an object with ``regime`` and ``to_dict()``; :func:`hopperflow.workflows.api.run`
    passes :func:`hopperflow.analysis.regime.classify_discharge`): the core never imports it."""
    setup = _resolved(s)
    s = setup
    classify_discharge = classify

    ts = out.timeseries
    bed = measure_bed(out.bed, unwrap(s.hopper))
    d_mean = float(np.mean(out.bed.diameters)) if len(out.bed) else s.particles.diameter
    D = s.hopper.outlet_diameter
    # the same call, with the same parameters, as ``hopperflow analyze`` (analysis/runs.py)
    regime = classify_discharge(ts, sample_interval=s.output.sample_interval, clog_time=s.protocol.clog_time)
    info = out.info
    el = info.get("wall_time_s", 0.0)
    phi = bed.packing_fraction
    summary = {
        "engine": info.get("engine"),
        "law": s.contact.law,
        "timestep_s": info.get("timestep_s"),
        "particles_requested": info.get("particles_requested"),
        "particles_inserted": info.get("particles_inserted"),
        "particles_in_bed": len(out.bed),
        # requested vs in the bed, settled or not; fill_problem != "" keeps the case out of fits
        **fill_state(
            out.bed,
            info.get("particles_requested"),
            s.protocol.settle_kinetic_energy,
            hopper_full=bool(info.get("hopper_full", False)),
        ),
        "fill_time_s": info.get("fill_time_s"),
        **bed.to_dict(),
        "regime": regime.regime,
        **{k: v for k, v in regime.to_dict().items() if k != "regime"},
        "discharged_mass_kg": float(ts["discharged_mass_kg"][-1]) if len(ts["time_s"]) else 0.0,
        "bed_mass_kg": float(out.bed.masses.sum()),
        "simulated_time_s": info.get("simulated_time_s"),
        "wall_time_s": el,
        "particle_steps": info.get("particle_steps"),
        "particle_steps_per_s": info.get("particle_steps", 0) / el if el else None,
        "stop_reason": info.get("stop_reason"),
        "hopperflow_version": __version__,
        "seed": s.protocol.seed,
        "outlet_diameter_m": D,
        "particle_diameter_m": d_mean,
        "density_kg_m3": s.particles.density,
        # the paper's numbers from h above the cone–cylinder junction; None (not applicable) when the
        # bed ends in the cone, never negative (analysis/criterion.py)
        "n_layers": bed.bed_height_m / d_mean if bed.bed_height_m >= 0 else None,
        "pi_h": bed.bed_height_m / D if bed.bed_height_m >= 0 else None,
        "pi_p": phi * bed.bed_height_m / D if phi == phi and bed.bed_height_m >= 0 else None,
        # the normal restitution both contact kinds have at the reference impact speed (hertz_history:
        # from the calibrated or explicit γ_n; model/contact/calibration.py)
        "effective_restitution": thaw(setup.effective_restitution),
        # the granular Bond number F_pull-off / (m g) when cohesion is on (model/contact/bond.py)
        **thaw(setup.bond_numbers),
        # α, the real spheres the run stands for, real and simulated sizes; the inserted PSD against
        # the target (model/particles_summary.py)
        **particles_summary(setup.scenario, out.bed),
        "engine_info": info,
    }
    for key in (
        "static_force_balance",
        "janssen",
        "flow_pattern",
    ):  # with output.fields (hopperflow.measure.fields_run)
        if key in info:
            summary[key] = info[key]
    from ..analysis.funnel import summary_funnel_fields  # hall / carney: the flow time in s per 50 g

    summary.update(summary_funnel_fields(s, summary))
    return json_safe(summary)


def write_outputs(s: Setup | Scenario, out_dir: Path, out: EngineOutput, summary: dict, figure=None) -> None:
    """The run directory's files; ``s``: the run's resolved Setup (or a scenario, resolved here);
    ``figure(timeseries, path, summary=, title=)`` draws
    flow_rate.png (the layer above passes :func:`hopperflow.present.plots.plot_flow_rate`; None: no
    figure)."""
    s = _resolved(s)
    box = s.box
    write_timeseries(out_dir / "timeseries.csv", out.timeseries)
    if out.fill_timeseries and len(out.fill_timeseries.get("time_s", [])):
        write_timeseries(out_dir / "fill_timeseries.csv", out.fill_timeseries)
    save_bed(out_dir / "bed.npz", out.bed)
    write_lammps_dump(out_dir / "bed.dump", out.bed, box, time=0.0)
    fin_t = float(out.info.get("simulated_time_s", 0.0))
    if s.output.lammps_dump:
        write_lammps_dump(
            out_dir / "particles_final.dump", out.final, box, time=fin_t, timestep=int(out.info.get("steps", 0))
        )
    if s.output.vtk:
        from ..io.vtk import write_particles_vtu

        write_particles_vtu(out_dir / "bed.vtu", out.bed)
        write_particles_vtu(out_dir / "particles_final.vtu", out.final)
    if s.output.movie:
        _movie(out_dir)
    try:
        if figure is not None:
            figure(out.timeseries, out_dir / "flow_rate.png", summary=summary, title=s.name)
    except Exception as err:  # a figure must never lose a finished run
        (out_dir / "flow_rate.png.error.txt").write_text(f"could not draw flow_rate.png: {err}\n")
    _walls(s, out_dir)
    write_json(out_dir / "summary.json", summary)


def _walls(s: Setup | Scenario, out_dir: Path) -> None:
    """walls.stl: the hopper's wall surface, for ParaView / OVITO (hopperflow.io.vtk)."""
    from ..io.vtk import write_walls

    try:
        write_walls(out_dir / "walls.stl", unwrap(s.hopper))
    except Exception as err:  # a viewer aid must never lose a run
        (out_dir / "walls.stl.error.txt").write_text(f"could not write walls.stl: {err}\n")


def _movie(out_dir: Path) -> None:
    """output.movie: movie.gif of the discharge from the snapshots (hopperflow.present.movie)."""
    from ..present.movie import MovieError, make_movie

    try:
        make_movie(out_dir)
    except (MovieError, Exception) as err:  # a figure must never lose a finished run
        (out_dir / "movie.gif.error.txt").write_text(f"could not make movie.gif: {err}\n")


from .checks import check_inside as check_bed  # noqa: E402,F401  (re-exported)


def load_start_bed(s: Scenario, from_bed: str | Path | ParticleSet) -> ParticleSet:
    """The starting bed of ``--from``, read and checked by :func:`hopperflow.workflows.checks.check_bed`
    (inside the hopper, narrower than the outlet, no deep overlaps)."""
    from .checks import check_bed as check_start_bed

    if isinstance(from_bed, ParticleSet):
        bed, src = from_bed, "the bed"
    else:
        bed, src = read_particles(from_bed, s.particles.density), str(from_bed)
    check_start_bed(bed, s, src)
    return bed


from .checks import check_fills  # noqa: E402,F401  (re-exported: the study's check)

STALE = ("error.txt", "summary_failed.json", "flow_rate.png.error.txt")


def run_scenario(
    s: Scenario,
    out_dir: str | Path,
    *,
    from_bed: str | Path | ParticleSet | None = None,
    progress=None,
    resume: bool = True,
    classify,
    figure=None,
) -> RunResult:
    """Run ``s`` into ``out_dir``; resumes from its checkpoint; a finished run returns at once.
    ``classify`` and ``figure``: the regime classifier and flow-rate figure of the layer above
    (see :func:`summarize`, :func:`write_outputs`); :func:`hopperflow.workflows.api.run_scenario` passes
    both (what the CLI and the studies call).

    The directory is locked for this process (:class:`hopperflow.io.rundir.DirLock`); a directory
    holding another scenario's run is refused (RunDirError) unless ``resume=False`` (``--fresh``),
    which first removes every file of the old run. Every refusal happens before anything is
    written. A run that inserts or simulates nothing raises SimulationError."""
    from ..io import rundir
    from .checks import check_start

    out_dir = Path(out_dir)
    start = check_start(s, from_bed)  # every check of the scenario, the bed and the step, first
    bed, ts_info = start.bed, start.timestep
    setup = start.setup  # the scenario resolved once: what the engine takes (hopperflow.model.setup)
    engine = _engine_module(s.engine.name)
    _engine_ready(s, engine)
    fp = rundir.fingerprint(s.to_dict(), rundir.bed_digest(bed))
    out_dir.mkdir(parents=True, exist_ok=True)
    with rundir.DirLock(out_dir):
        rundir.claim_dir(out_dir, "run")  # a study directory is refused
        if resume:
            rundir.check_fingerprint(out_dir, fp)
            if (out_dir / "summary.json").exists():
                if rundir.finished(out_dir):
                    _repair_scenario_file(s, out_dir)
                    return RunResult(out_dir, json.loads((out_dir / "summary.json").read_text()))
                (out_dir / "summary.json").unlink()  # damaged: the run is redone
        else:
            rundir.clear_run_dir(out_dir)
        before = rundir.entries(out_dir)
        rundir.note_files(out_dir, rundir.RUN_WRITES)  # listed before written (a kill -9 leaves them listed)
        try:
            return _run_locked(s, setup, out_dir, bed, ts_info, fp, engine, progress, classify, figure)
        finally:
            rundir.note_files(out_dir, rundir.entries(out_dir) - before, prune=True)


def _engine_ready(s: Scenario, engine) -> None:
    """An engine module's optional ``unavailable(scenario)`` (a reason string, or None): refused
    (ScenarioError) before the run directory is written, e.g. no LAMMPS executable."""
    check = getattr(engine, "unavailable", None)
    why = check(s) if callable(check) else None
    if why:
        raise ScenarioError(f"engine.name = {s.engine.name!r}: {why}")


def _repair_scenario_file(s: Scenario, out_dir: Path) -> None:
    """A finished run whose scenario.toml no longer reads back (its fingerprint matched, so ``s``
    is its scenario): rewrite it, so that the directory reproduces itself again."""
    import sys
    import tomllib

    from ..io import rundir

    path = out_dir / "scenario.toml"
    try:
        tomllib.loads(path.read_text())
        return
    except FileNotFoundError:
        pass
    except (tomllib.TOMLDecodeError, UnicodeDecodeError):
        pass
    rundir.atomic_write_text(path, s.to_toml())
    print(f"warning: {path} was unreadable; rewritten from this run's scenario", file=sys.stderr)


def _run_locked(s, setup, out_dir, bed, ts_info, fp, engine, progress, classify, figure) -> RunResult:
    """The body of :func:`run_scenario` once the directory is locked and checked; the engine takes
    the resolved ``setup`` (:class:`hopperflow.model.setup.Setup`)."""
    from ..io import rundir

    ckpt = out_dir / "checkpoint.npz"
    if not ckpt.exists():
        s.write(out_dir / "scenario.toml")
        rundir.atomic_write_text(out_dir / rundir.FINGERPRINT_FILE, json.dumps(fp, indent=2) + "\n")
        (out_dir / "versions.json").write_text(json.dumps(_versions(s.engine.name, engine), indent=2) + "\n")
        (out_dir / "timestep.json").write_text(json.dumps(ts_info.to_dict(), indent=2) + "\n")
    _walls(setup, out_dir)
    t0 = time.time()
    from ..present.progress import track_run  # progress.json for `hopperflow status`

    try:
        with track_run(progress, out_dir, s) as prog:
            out = engine.run(setup, out_dir, bed=bed, progress=prog)
            _check_happened(out)
    except SimulationError as err:
        partial = getattr(err, "partial", None)
        if partial is not None and (
            len(partial.timeseries.get("time_s", [])) or len(partial.fill_timeseries.get("time_s", []))
        ):
            summary = summarize(setup, partial, classify)
            summary["stop_reason"] = f"error: {err}"
            write_outputs(setup, out_dir, partial, summary, figure)
            (out_dir / "summary.json").replace(out_dir / "summary_failed.json")
        (out_dir / "error.txt").write_text(str(err) + "\n")
        raise
    summary = summarize(setup, out, classify)
    summary["elapsed_s"] = time.time() - t0
    if setup.output.fields:  # the orifice profiles over the steady plateau (hopperflow.measure.fields_run)
        from ..measure.fields_run import orifice_report

        summary["orifice"] = orifice_report(
            out_dir, setup, out.timeseries, summary.get("plateau_start_s"), summary.get("plateau_end_s")
        )
    for f in STALE:
        (out_dir / f).unlink(missing_ok=True)
    write_outputs(setup, out_dir, out, summary, figure)
    ckpt.unlink(missing_ok=True)
    return RunResult(out_dir, summary, out)


def _check_happened(out: EngineOutput) -> None:
    """A run that put nothing in the hopper or took no step is not a result."""
    info = out.info
    if not info.get("particles_inserted"):
        err = SimulationError(
            f"nothing was inserted ({info.get('particles_requested')} spheres requested): the spheres do not fit "
            "in the insertion region or the fill ended before the first wave; check particles.* and "
            "protocol.fill_time"
        )
        err.partial = out
        raise err
    if not info.get("steps") and not info.get("particle_steps") or not len(out.timeseries.get("time_s", [])):
        err = SimulationError("nothing was simulated (0 steps): check protocol.run_time and protocol.timestep")
        err.partial = out
        raise err
