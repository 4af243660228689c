"""Run one scenario with the engine it names and write the self-describing run directory
(SPEC §8; file list in docs/INTERFACES.md)."""

from __future__ import annotations

import csv
import json
import math
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import __version__
from .engine.base import TIMESERIES_COLUMNS, EngineOutput, SimulationError
from .geometry import box_bounds
from .io.particles import ParticleSet, read_particles, save_bed, write_lammps_dump, write_vtk
from .measure import fill_state, measure_bed
from .scenario import Scenario
from .timestep import choose_timestep


@dataclass
class RunResult:
    out_dir: Path
    summary: dict


def _engine_module(name: str):
    if name == "native":
        from .engine import native

        return native
    if name == "lammps":
        from .engine import lammps

        return lammps
    if name == "gpu":
        from .engine import gpu

        if not hasattr(gpu, "run"):
            raise SimulationError("engine 'gpu' is not available in this version; use 'native' or 'lammps'")
        return gpu
    raise SimulationError(f"engine.name = {name!r}: expected native, gpu or lammps")


def write_timeseries(path: Path, arrays: dict[str, np.ndarray]) -> None:
    n = len(arrays.get("time_s", []))
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(TIMESERIES_COLUMNS)
        for i in range(n):
            w.writerow([f"{arrays[c][i]:.10g}" for c in TIMESERIES_COLUMNS])


def read_timeseries(path: Path) -> dict[str, np.ndarray]:
    a = np.genfromtxt(path, delimiter=",", names=True, ndmin=1)
    return {c: np.atleast_1d(a[c]).astype(float) for c in TIMESERIES_COLUMNS}


def _versions(engine: str) -> dict:
    import numba
    import scipy

    return {"hopperflow": __version__, "python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__, "scipy": scipy.__version__, "engine": engine,
            "platform": platform.platform()}


def _json_safe(x):
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    return x


def summarize(s: Scenario, out: EngineOutput) -> dict:
    """summary.json content from an engine's output (engine-independent)."""
    from .analysis.regime import classify_run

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
        # requested vs in the bed, settled or not; fill_problem != "" keeps the case out of fits
        **fill_state(out.bed, info.get("particles_requested"), s.protocol.settle_kinetic_energy,
                     hopper_full=bool(info.get("hopper_full", False))),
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
        "n_layers": bed.bed_height_m / d_mean,
        "pi_h": bed.bed_height_m / D,
        "pi_p": phi * bed.bed_height_m / D if phi == phi else None,
        "engine_info": info,
    }
    return _json_safe(summary)


def write_outputs(s: Scenario, out_dir: Path, out: EngineOutput, summary: dict) -> None:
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
        from .plotting import plot_flow_rate

        plot_flow_rate(out.timeseries, out_dir / "flow_rate.png", summary=summary, title=s.name)
    except Exception as err:  # a figure must never lose a finished run
        (out_dir / "flow_rate.png.error.txt").write_text(f"could not draw flow_rate.png: {err}\n")
    tmp = out_dir / "summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2) + "\n")
    tmp.replace(out_dir / "summary.json")


def run_scenario(s: Scenario, out_dir: str | Path, *, from_bed: str | Path | ParticleSet | None = None,
                 progress=None, resume: bool = True) -> RunResult:
    """Run ``s`` into ``out_dir``; resumes from its checkpoint; a finished run returns at once."""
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
            summary = summarize(s, partial)
            summary["stop_reason"] = f"error: {err}"
            write_outputs(s, out_dir, partial, summary)
            (out_dir / "summary.json").rename(out_dir / "summary_failed.json")
        (out_dir / "error.txt").write_text(str(err) + "\n")
        raise
    summary = summarize(s, out)
    summary["elapsed_s"] = time.time() - t0
    write_outputs(s, out_dir, out, summary)
    (out_dir / "checkpoint.npz").unlink(missing_ok=True)
    return RunResult(out_dir, summary)
