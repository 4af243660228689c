"""Run one scenario with the engine it names and write the self-describing run directory
(SPEC §8; file list in docs/INTERFACES.md)."""

from __future__ import annotations

import json
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__
from .engine.base import TIMESERIES_COLUMNS, EngineOutput, SimulationError
from .geometry import box_bounds
from .io.files import json_safe, write_json
from .io.files import read_timeseries as _read_timeseries
from .io.files import write_timeseries as _write_timeseries
from .io.particles import ParticleSet, read_particles, save_bed, write_lammps_dump, write_vtk
from .measure import measure_bed
from .scenario import Scenario
from .timestep import choose_timestep


@dataclass
class RunResult:
    out_dir: Path
    summary: dict
    output: EngineOutput | None = None  # the engine's data (None when a finished run was found)


def _layer_above():
    """The regime classifier and the flow-rate figure of the analysis/plotting layer, used only
    when a caller passes none (the Python API and the CLI pass them explicitly)."""
    from .analysis.regime import classify_run
    from .plotting import plot_flow_rate

    return classify_run, plot_flow_rate


def _engine_module(name: str):
    """The engine registered as ``name`` (:mod:`hopperflow.engine.registry`)."""
    from .engine.registry import get_engine

    return get_engine(name)


def write_timeseries(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """timeseries.csv: the built-in columns, then any registered extra measurement's."""
    cols = list(TIMESERIES_COLUMNS) + [c for c in arrays if c not in TIMESERIES_COLUMNS]
    _write_timeseries(path, arrays, cols)


def read_timeseries(path: Path) -> dict[str, np.ndarray]:
    """timeseries.csv → {column: array} (:func:`hopperflow.io.files.read_timeseries`)."""
    return _read_timeseries(path)


def _versions(engine: str) -> dict:
    import numba
    import scipy

    return {"hopperflow": __version__, "python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__, "scipy": scipy.__version__, "engine": engine,
            "platform": platform.platform()}


_json_safe = json_safe  # the one sanitiser (hopperflow.io.files)


def summarize(s: Scenario, out: EngineOutput, classify=None) -> dict:
    """summary.json content from an engine's output (engine-independent). ``classify`` is the
    regime classifier of the layer above (``classify_run(time, discharged, in_hopper, *,
    sample_interval, clog_window)`` → an object with ``regime`` and ``to_dict()``)."""
    classify_run = classify if classify is not None else _layer_above()[0]

    ts = out.timeseries
    bed = measure_bed(out.bed, s.hopper)
    d_mean = float(np.mean(out.bed.diameters)) if len(out.bed) else s.particles.diameter
    D = s.hopper.outlet_diameter
    regime = classify_run(ts["time_s"], ts["discharged_mass_kg"], ts["particles_in_hopper"],
                          sample_interval=s.output.sample_interval, clog_window=s.protocol.clog_time)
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
        "n_layers": bed.bed_height_m / d_mean,
        "pi_h": bed.bed_height_m / D,
        "pi_p": phi * bed.bed_height_m / D if phi == phi else None,
        "engine_info": info,
    }
    return _json_safe(summary)


def write_outputs(s: Scenario, out_dir: Path, out: EngineOutput, summary: dict, figure=None) -> None:
    """The run directory's files; ``figure(timeseries, path, summary=, title=)`` draws
    flow_rate.png (the layer above's ``plot_flow_rate`` by default)."""
    box = box_bounds(s.hopper)
    write_timeseries(out_dir / "timeseries.csv", out.timeseries)
    if out.fill_timeseries and len(out.fill_timeseries.get("time_s", [])):
        write_timeseries(out_dir / "fill_timeseries.csv", out.fill_timeseries)
    save_bed(out_dir / "bed.npz", out.bed)
    write_lammps_dump(out_dir / "bed.dump", out.bed, box, time=0.0)
    fin_t = float(out.info.get("simulated_time_s", 0.0))
    if s.output.lammps_dump:
        write_lammps_dump(out_dir / "particles_final.dump", out.final, box, time=fin_t,
                          timestep=int(out.info.get("steps", 0)))
    if s.output.vtk:
        write_vtk(out_dir / "bed.vtk", out.bed)
        write_vtk(out_dir / "particles_final.vtk", out.final)
    try:
        plot_flow_rate = figure if figure is not None else _layer_above()[1]
        plot_flow_rate(out.timeseries, out_dir / "flow_rate.png", summary=summary, title=s.name)
    except Exception as err:  # a figure must never lose a finished run
        (out_dir / "flow_rate.png.error.txt").write_text(f"could not draw flow_rate.png: {err}\n")
    write_json(out_dir / "summary.json", summary)


def run_scenario(s: Scenario, out_dir: str | Path, *, from_bed: str | Path | ParticleSet | None = None,
                 progress=None, resume: bool = True, classify=None, figure=None) -> RunResult:
    """Run ``s`` into ``out_dir``; resumes from its checkpoint; a finished run returns at once.
    ``classify`` and ``figure``: the regime classifier and flow-rate figure (see
    :func:`summarize`, :func:`write_outputs`)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    summary_path = out_dir / "summary.json"
    if resume and summary_path.exists():
        return RunResult(out_dir, json.loads(summary_path.read_text()))
    if not resume:
        for f in ("checkpoint.npz", "summary.json"):
            (out_dir / f).unlink(missing_ok=True)
    ts_info = choose_timestep(s)  # refuse an unstable step before anything else
    bed = None
    if from_bed is not None:
        bed = from_bed if isinstance(from_bed, ParticleSet) else read_particles(from_bed, s.particles.density)
    s.write(out_dir / "scenario.toml")
    (out_dir / "versions.json").write_text(json.dumps(_versions(s.engine.name), indent=2) + "\n")
    (out_dir / "timestep.json").write_text(json.dumps(ts_info.to_dict(), indent=2) + "\n")
    engine = _engine_module(s.engine.name)
    t0 = time.time()
    try:
        out = engine.run(s, out_dir, bed=bed, progress=progress)
    except SimulationError as err:
        partial = getattr(err, "partial", None)
        if partial is not None:
            summary = summarize(s, partial, classify)
            summary["stop_reason"] = f"error: {err}"
            write_outputs(s, out_dir, partial, summary, figure)
            (out_dir / "summary.json").rename(out_dir / "summary_failed.json")
        (out_dir / "error.txt").write_text(str(err) + "\n")
        raise
    summary = summarize(s, out, classify)
    summary["elapsed_s"] = time.time() - t0
    write_outputs(s, out_dir, out, summary, figure)
    (out_dir / "checkpoint.npz").unlink(missing_ok=True)
    return RunResult(out_dir, summary, out)
