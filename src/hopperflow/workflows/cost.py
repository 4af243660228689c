"""The cost of a run up front (docs/analysis.md): Δt, particle-steps and the wall time this machine
needs, from a speed measured on this machine for this engine.

particle-steps = N_est × (fill_time + ∫ N(t)/N_est dt over the discharge) / Δt, with N_est and Δt
as :func:`hopperflow.workflows.study.estimate_cost` (N_est = min(N, what fits in the hopper at packing 0.6);
Δt from :func:`hopperflow.model.timestep.choose_timestep`). The discharge empties the hopper in
T_e = M / Q_Beverloo (:func:`emptying_time`; C = 0.58, k = 1.5, ρ_b = 0.6 ρ), the count falling
linearly, and the run stops there when ``protocol.stop_when_empty``; with D ≤ k d (a clog is
likely) the count stays N_est up to run_time. An unsettled fill adds at most
N_est × (fill_cap − fill_time) / Δt (``protocol.max_fill_time``).

**Speed.** Every finished ``hopperflow run`` records its measured speed (particle-steps per wall
second, compile included) in a cache file per machine (host name), engine and thread count
(:func:`record_speed`; ``$HOPPERFLOW_CACHE_DIR`` or ``$XDG_CACHE_HOME/hopperflow`` or
``~/.cache/hopperflow``, file ``speeds.json``). The estimate uses the median speed of the cached
runs whose sphere count is within a factor 3 of this one (else the nearest), and says so; before
any run on this machine it uses the table :data:`hopperflow.workflows.study.THROUGHPUT_PARTICLE_STEPS_PER_S`
and says that this is not a measurement of this machine. Small runs are slower per particle-step
(fixed costs per step), which is why the cache is keyed by the count too.

Per sphere-step, large runs cost more than small ones (memory traffic, the neighbour rebuilds of
the fill and the discharge: 2–3× from 1000 to 50 000 spheres on the 2-core VM,
docs/benchmarks.md), so an estimate far past the largest measured count is optimistic: past 3×
it says EXTRAPOLATED. ``hopperflow calibrate`` (:func:`calibrate`) records this machine's speed
with short real runs at 2000 and 10 000 spheres (about 40 s); with it the quick preset's estimate
was 0.77× and a 50 000-sphere run's 1.25× of the measured wall time (docs/benchmarks.md).

Above :data:`WARN_WALL_S` (1 h) the estimate carries a warning naming the biggest cost driver:
the number of steps T/Δt (a small sphere and a stiff material: Δt ∝ d √(ρ/E)) or the sphere count.
"""

from __future__ import annotations

import json
import math
import os
import platform
import statistics
import time
from dataclasses import asdict, dataclass
from pathlib import Path

WARN_WALL_S = 3600.0
CACHE_FILE = "speeds.json"
MAX_RECORDS = 20  # per machine, engine and thread count


def cache_path() -> Path:
    """The speed cache file (see the module docstring)."""
    d = os.environ.get("HOPPERFLOW_CACHE_DIR")
    if d:
        return Path(d) / CACHE_FILE
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "hopperflow" / CACHE_FILE


def speed_key(engine: str, threads: int | None) -> str:
    return f"{platform.node() or 'host'}/{engine}/threads={threads or 'all'}"


def _read_cache() -> dict:
    try:
        data = json.loads(cache_path().read_text())
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def record_speed(
    engine: str, threads: int | None, particles: int, particle_steps_per_s: float, source: str = "run"
) -> None:
    """Add a finished run's measured speed to the cache (never fails a run: errors are ignored);
    ``source`` "run" (a finished run, compile included) or "calibrate" (:func:`calibrate`)."""
    if not (particles and particle_steps_per_s and math.isfinite(particle_steps_per_s) and particle_steps_per_s > 0):
        return
    data = _read_cache()
    key = speed_key(engine, threads)
    recs = [r for r in data.get(key, []) if isinstance(r, dict)]
    recs.append(
        {"particles": int(particles), "speed": float(particle_steps_per_s), "when": time.time(), "source": source}
    )
    data[key] = recs[-MAX_RECORDS:]
    path = cache_path()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(data, indent=1))
        os.replace(tmp, path)
    except OSError:
        pass


def measured_speed(engine: str, threads: int | None, particles: int) -> tuple[float, str] | None:
    """(particle-steps/s, where it comes from) from the cache, or None before any run here."""
    recs = [r for r in _read_cache().get(speed_key(engine, threads), []) if r.get("speed") and r.get("particles")]
    if not recs:
        return None
    near = [r for r in recs if 1 / 3 <= r["particles"] / max(particles, 1) <= 3]
    where = f"{threads or 'all'} thread(s), compile included ({cache_path()})"
    if not near:
        fit = _per_step_fit(recs)
        if fit is not None:  # wall per step = t0 + N c over the cached counts (fixed cost per step)
            t0, c = fit
            counts = sorted({int(r["particles"]) for r in recs})
            beyond = (
                f"; EXTRAPOLATED to {particles} spheres, {particles / counts[-1]:.0f}× the largest measured run "
                f"(the cost per sphere-step grows with the count, so this may be optimistic: docs/benchmarks.md); "
                f"`hopperflow calibrate --counts {particles}` measures it"
                if particles > 3 * counts[-1]
                else ""
            )
            return particles / (t0 + particles * c), (
                f"measured on this machine ({platform.node() or 'host'}): wall per step = t0 + N c fitted to "
                f"{len(recs)} finished {engine} run(s) of {counts[0]}–{counts[-1]} spheres (t0 = {t0:.3g} s, "
                f"c = {c:.3g} s per sphere-step), {where}{beyond}"
            )
        near = [min(recs, key=lambda r: abs(math.log(r["particles"] / max(particles, 1))))]
    speed = float(statistics.median(r["speed"] for r in near))
    counts = sorted({int(r["particles"]) for r in near})
    shown = ", ".join(str(c) for c in counts[:4]) + (" …" if len(counts) > 4 else "")
    ncal = sum(1 for r in near if r.get("source") == "calibrate")
    kinds = (
        f"{len(near) - ncal} finished run(s), {ncal} calibration(s)"
        if ncal
        else f"{len(near)} finished {engine} run(s)"
    )
    return speed, (
        f"measured on this machine ({platform.node() or 'host'}): median of {kinds} of {shown} spheres, {where}"
    )


CALIBRATION_COUNTS = (2000, 10000)
CALIBRATION_TIMES = ("protocol.fill_time=1.5", "protocol.run_time=1.0")


def calibrate(
    threads: int | None = None,
    counts: tuple[int, ...] = CALIBRATION_COUNTS,
    law: str | None = None,
    progress=None,
) -> list[dict]:
    """Measure this machine's native-engine speed (particle-steps per wall second, compile
    included) at the sphere ``counts`` and record it in the speed cache (:func:`record_speed`,
    source "calibrate"), so that estimates of larger runs come from runs of a size where the cost
    per sphere-step has grown as it does (memory traffic), not from small ones. Each count is a
    short run of the quick preset (fill 1.5 s, discharge 1.0 s simulated, no output files) with
    N spheres of d = 0.1 m × (3000/N)^(1/3) (the preset's fill fraction), the contact law ``law``
    (default the preset's): fill, settle and discharge, as the runs it stands for. About a minute
    for the default counts on one core (docs/benchmarks.md). Returns one dict per count:
    particles, diameter_m, particle_steps, wall_s, particle_steps_per_s."""
    import tempfile

    from ..model.scenario import load_scenario
    from .api import run_scenario

    bad = [n for n in counts if not (isinstance(n, int) and 100 <= n <= 200_000)]
    if bad or not counts:
        raise ValueError(f"calibrate: counts = {list(counts)}: each must be an integer from 100 to 200000")
    out = []
    for n in counts:
        d = 0.1 * (3000.0 / n) ** (1.0 / 3.0)
        sets = [f"particles.count={n}", f"particles.diameter={d!r}", *CALIBRATION_TIMES]
        sets += ["output.vtk=false", "output.lammps_dump=false"]
        if law is not None:
            sets.append(f"contact.law={law}")
        if threads:
            sets.append(f"engine.threads={threads}")
        s = load_scenario("quick", sets)
        with tempfile.TemporaryDirectory(prefix="hopperflow-calibrate-") as tmp:
            t0 = time.perf_counter()
            sm = run_scenario(s, tmp).summary
            wall = time.perf_counter() - t0
        speed = float(sm["particle_steps"]) / wall
        record_speed("native", threads, int(sm["particles_inserted"]), speed, source="calibrate")
        row = dict(
            particles=int(sm["particles_inserted"]),
            diameter_m=d,
            particle_steps=float(sm["particle_steps"]),
            wall_s=wall,
            particle_steps_per_s=speed,
        )
        out.append(row)
        if progress is not None:
            progress(row)
    return out


def _per_step_fit(recs: list[dict]) -> tuple[float, float] | None:
    """(t0 s, c s) of wall per step = t0 + N c (least squares over the records, t0 ≥ 0, c > 0);
    None with fewer than two distinct counts."""
    import numpy as np

    n = np.array([float(r["particles"]) for r in recs])
    w = n / np.array([float(r["speed"]) for r in recs])  # wall s per step
    if len(set(n.tolist())) < 2:
        return None
    c, t0 = np.polyfit(n, w, 1)
    if c <= 0:
        return None
    if t0 < 0:
        t0, c = 0.0, float(np.sum(w * n) / np.sum(n * n))
    return float(t0), float(c)


def speed_for(engine: str, threads: int | None, particles: int) -> tuple[float, str, bool]:
    """(particle-steps/s, source, measured here?) for an estimate: the cache, else the table."""
    from .study import THROUGHPUT_PARTICLE_STEPS_PER_S, THROUGHPUT_SOURCE

    got = measured_speed(engine, threads, particles)
    if got is not None:
        return got[0], got[1], True
    v = THROUGHPUT_PARTICLE_STEPS_PER_S.get(engine, THROUGHPUT_PARTICLE_STEPS_PER_S["native"])
    return (
        v,
        (
            f"NOT measured on this machine: the table value ({THROUGHPUT_SOURCE.get(engine, '')}); a finished "
            "run records this machine's speed for the next estimate"
            + ("; so does `hopperflow calibrate` (about a minute)" if engine == "native" else "")
        ),
        False,
    )


def emptying_time(s, n_spheres: int) -> float | None:
    """Beverloo estimate of the time (s) to discharge ``n_spheres``: their mass over
    Q = C ρ_b √g (D − k d)^{5/2} (C = 0.58, k = 1.5, ρ_b = 0.6 ρ, d the number-mean diameter;
    :func:`hopperflow.analysis.beverloo.beverloo_flow_rate`); None where D ≤ k d (no Beverloo flow:
    a clog is likely and the run may go on to run_time)."""
    from ..analysis.beverloo import beverloo_flow_rate
    from ..model.psd import mean_particle_volume, number_mean_diameter

    d = number_mean_diameter(s.particles)
    D = s.hopper.outlet_diameter
    if D <= 1.5 * d:
        return None
    rho = s.particles.density
    q = float(beverloo_flow_rate(D, d, 0.6 * rho, 0.58, 1.5))
    mass = n_spheres * rho * mean_particle_volume(s.particles)
    t = mass / q if q > 0 else math.nan
    return t if math.isfinite(t) and t > 0 else None


@dataclass
class RunCost:
    """The cost of one run (SI units; wall times in s)."""

    engine: str
    timestep_s: float
    timestep_fixed: bool
    smallest_diameter_m: float
    youngs_modulus_pa: float
    particles_requested: int
    particles_estimate: int
    simulated_time_s: float  # fill_time + run_time (or the Beverloo emptying time when shorter)
    steps: int
    particle_steps: float
    fill_extension_particle_steps: float
    speed_particle_steps_per_s: float
    speed_source: str
    speed_measured_here: bool
    wall_time_s: float
    wall_time_max_s: float  # with the longest fill
    warning: str = ""

    def to_dict(self) -> dict:
        return asdict(self)


def run_cost(s, bed=None) -> RunCost:
    """:class:`RunCost` of scenario ``s`` (a :class:`~hopperflow.model.scenario.Scenario`), optionally
    starting from ``bed`` (its own sphere count and smallest sphere; no fill then)."""
    from ..model.geometry import total_volume
    from ..model.psd import mean_particle_volume
    from ..model.timestep import choose_timestep, particle_extremes
    from .study import INSERT_PACKING

    ts = choose_timestep(s, bed=bed)
    dt = ts.dt
    if bed is not None and len(bed):
        n_est, fill_t = len(bed), 0.0
    else:
        fits = int(INSERT_PACKING * total_volume(s.hopper) / mean_particle_volume(s.particles))
        n_est, fill_t = min(s.particles.count, fits), s.protocol.fill_time
    t_run, t_empty = s.protocol.run_time, emptying_time(s, n_est)
    if s.protocol.stop_when_empty and t_empty is not None:
        t_run = min(t_run, t_empty)
    t_sim = fill_t + t_run
    steps = int(math.ceil(t_sim / dt))
    # the spheres present: N_est through the fill, then falling linearly to 0 at t_empty (Beverloo)
    inside = t_run if t_empty is None else t_run - t_run * t_run / (2.0 * t_empty)
    ps = float(n_est) * (fill_t + max(inside, 0.0)) / dt
    ext = 0.0 if bed is not None else float(n_est) * max(0, math.ceil((s.protocol.fill_cap - fill_t) / dt))
    threads = getattr(s.engine, "threads", None)
    speed, source, here = speed_for(s.engine.name, threads, n_est)
    ranks = s.engine.ranks if s.engine.name == "lammps" and not here else 1
    wall, wall_max = ps / (speed * ranks), (ps + ext) / (speed * ranks)
    c = RunCost(
        s.engine.name,
        dt,
        ts.fixed,
        particle_extremes(s, bed)[0],
        s.material.youngs_modulus,
        s.particles.count if bed is None else len(bed),
        n_est,
        t_sim,
        steps,
        ps,
        ext,
        speed * ranks,
        source,
        here,
        wall,
        wall_max,
    )
    if wall > WARN_WALL_S:
        c.warning = _driver(c)
    return c


def _driver(c: RunCost) -> str:
    """The warning of a run above 1 h: which factor of N × T/Δt dominates."""
    from .study import format_duration

    head = f"WARNING: this run needs about {format_duration(c.wall_time_s)} of wall time. "
    if c.steps >= c.particles_estimate:
        why = (
            "a fixed protocol.timestep"
            if c.timestep_fixed
            else (
                f"the smallest sphere d = {c.smallest_diameter_m:.3g} m and the stiffness E = "
                f"{c.youngs_modulus_pa:.3g} Pa (Δt ∝ d √(ρ/E): a larger d or a softer E raises it)"
            )
        )
        return head + (
            f"The biggest cost driver is the time step: Δt = {c.timestep_s:.3g} s gives "
            f"{c.steps:.3g} steps for {c.simulated_time_s:.3g} s, more than the {c.particles_estimate} "
            f"spheres; Δt is set by {why}."
        )
    return head + (
        f"The biggest cost driver is the sphere count: {c.particles_estimate} spheres, more than the "
        f"{c.steps:.3g} steps of Δt = {c.timestep_s:.3g} s (fewer spheres, or a larger d at the same D/d "
        "in a smaller hopper, cost less)."
    )


def cost_text(c: RunCost) -> str:
    """The lines ``hopperflow run`` prints before the fill (and ``run --dry-run`` alone)."""
    from .study import format_duration

    lines = [
        f"cost: Δt = {c.timestep_s:.3g} s{' (fixed)' if c.timestep_fixed else ' (auto)'}; "
        f"{c.particles_estimate} spheres × {c.simulated_time_s:.3g} s / Δt = {c.particle_steps:.3g} particle-steps "
        f"({c.steps:.3g} steps)",
        f"  at {c.speed_particle_steps_per_s:.3g} particle-steps/s: about {format_duration(c.wall_time_s)} "
        f"(at most {format_duration(c.wall_time_max_s)} if the fill runs to protocol.max_fill_time)",
        f"  speed: {c.speed_source}",
    ]
    if c.warning:
        lines.append(c.warning)
    return "\n".join(lines)
