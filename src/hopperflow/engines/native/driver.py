"""The native engine's protocol: fill (insert in waves, settle with the cap closed), release,
discharge; time series at fixed intervals; checkpoints that a rerun resumes from bit for bit.

The fill lasts ``protocol.fill_time``; it ends earlier when ``protocol.settle_kinetic_energy``
is given and every sphere is in (or no more fit) with the bed below that kinetic energy per
sphere, and it goes on past ``fill_time`` (up to ``protocol.max_fill_time``, default 3 ×
fill_time) while spheres remain to insert or the bed has not settled (measure.settle_threshold).
An extended fill's time series is shifted to end at t = 0, the opening, like any other."""

from __future__ import annotations

import json
import math
import time as _time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ..._version import __version__
from ...io.files import atomic_write
from ...io.particles import ParticleSet
from ...io.rundir import CorruptFileError, Interrupted, interrupted, polling
from ...measure.bed import TimeSeries, fill_may_end, settle_threshold
from ...measure.registry import sample_native
from ...model.protocol import Discharge, Fill
from ...model.setup import Setup, SetupOrScenario, as_setup
from ..base import EngineOutput, SimulationError
from .insertion import insertion_slab, lattice_spacing, make_wave, min_slab_height
from .simulation import Simulation, steps_for

CHECKPOINT = "checkpoint.npz"
# wall seconds between two signal checks inside one sample interval (docs/analysis.md): a sample of a
# tiny Δt can be millions of steps; the step loop yields every ~CHUNK_WALL_S so that SIGINT/SIGTERM
# stop a run within 2 s, with a checkpoint at that step (resumed bit for bit)
CHUNK_WALL_S = 0.25
FIRST_CHUNK_STEPS = 20  # before a step's wall time is measured


class _NullProgress:
    def update(self, **kw):  # noqa: D401 - protocol
        pass


def _fingerprint(s: Setup, bed: ParticleSet | None) -> str:
    d = s.to_dict()
    d.pop("output", None)
    d["engine"] = {"name": d.get("engine", {}).get("name")}
    d["bed"] = None if bed is None else [len(bed), float(np.sum(bed.positions))]
    return json.dumps(d, sort_keys=True)


class _Run:
    """One discharge: holds the simulation, the recorders and the phase bookkeeping."""

    def __init__(
        self, s: SetupOrScenario, out_dir: Path | None, bed: ParticleSet | None, progress, simulation: type = Simulation
    ):
        s = as_setup(s, bed)  # the resolved scenario (hopperflow.model.setup): nothing is derived again here
        self.s: Setup = s
        self.out_dir = out_dir
        self.progress = progress or _NullProgress()
        # ``simulation``: the Simulation class (the GPU engine passes its subclass)
        self.sim = simulation(s, threads=s.engine.threads or None, bed=bed)
        # the protocol as phases and reporters (hopperflow.model.protocol): what this driver runs
        self.fill: Fill = s.protocol.fill
        self.discharge: Discharge = s.protocol.discharge
        self.every = {r.name: r.interval for r in s.protocol.reporters}  # s (simulated or wall clock)
        self.rng = np.random.default_rng(self.fill.seed)
        self.fill_ts = TimeSeries()
        self.ts = TimeSeries()
        self.phase = "fill"
        self.requested = s.particles.count
        self.stop_reason = ""
        self.bed: ParticleSet | None = None
        self.last_wave_time = -np.inf
        self.no_room = False
        self.last_discharge_time = 0.0
        self.last_discharged = 0.0
        self.wall_elapsed = 0.0
        self.fingerprint = _fingerprint(s, bed)
        self.given_bed = bed
        self.fill_duration = self.fill.duration
        self.last_snapshot = -1  # index k of the last snapshot written (times k · snapshot_interval)
        # a sample interval in progress (a checkpoint inside it): its start time (s), steps done
        self.sample_start = 0.0
        self.sample_done = 0
        self.step_wall = 0.0  # measured wall seconds per step (0: not yet)
        self.last_ckpt = 0.0
        self._report_end = 0.0  # the end (s) of the phase's clock, for progress inside a sample
        self.fields = None  # CG fields at sample times (output.fields, hopperflow.measure.fields_run)
        if s.output.fields:
            from ...measure.fields_run import FIELD_COLUMNS, FieldRecorder

            self.fields = FieldRecorder(s, out_dir)
            self.fill_ts = TimeSeries(self.fill_ts.columns + FIELD_COLUMNS)
            self.ts = TimeSeries(self.ts.columns + FIELD_COLUMNS)

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self) -> None:
        if self.out_dir is None:  # an in-memory run keeps nothing on disk
            return
        st = self.sim.state()
        meta = dict(
            fingerprint=self.fingerprint,
            phase=self.phase,
            requested=self.requested,
            last_wave_time=self.last_wave_time,
            no_room=self.no_room,
            last_discharge_time=self.last_discharge_time,
            last_discharged=self.last_discharged,
            wall_elapsed=self.wall_elapsed + (_time.perf_counter() - self._t0),
            rng=self.rng.bit_generator.state,
            cap_closed=self.sim.wallset.cap_closed,
            fill_duration=self.fill_duration,
            last_snapshot=self.last_snapshot,
            sample_start=self.sample_start,
            sample_done=self.sample_done,
            version=__version__,
        )
        if self.fields is not None:  # what the field recorder measured so far (fields_run.py)
            meta["fields"] = self.fields.checkpoint()
        arrays: dict[str, Any] = {k: np.asarray(v) for k, v in st.items()}  # Any: numpy stubs type savez **kwds
        arrays["meta"] = np.asarray(json.dumps(meta))
        arrays.update(self.fill_ts.to_checkpoint("fill_rows"))
        arrays.update(self.ts.to_checkpoint("rows"))
        if self.bed is not None:
            arrays["bed_positions"] = self.bed.positions
            arrays["bed_velocities"] = self.bed.velocities
            arrays["bed_omegas"] = self.bed.omegas
            arrays["bed_diameters"] = self.bed.diameters
            arrays["bed_densities"] = self.bed.densities
            for k, v in self.bed.extra.items():  # the bed's contact histories and forces
                arrays[f"bedextra_{k}"] = np.asarray(v)
        atomic_write(self.out_dir / CHECKPOINT, lambda tmp: np.savez(tmp, **arrays), suffix=".tmp.npz")

    def try_resume(self) -> bool:
        if self.out_dir is None:
            return False
        path = self.out_dir / CHECKPOINT
        if not path.exists():
            return False
        try:
            return self._resume(path)
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, json.JSONDecodeError) as err:
            if isinstance(err, OSError) and not isinstance(err, zipfile.BadZipFile) and err.errno is not None:
                raise
            raise CorruptFileError(
                f"{path} is damaged ({type(err).__name__}: {err}); rerun with --fresh to start the run over"
            ) from None

    def _resume(self, path: Path) -> bool:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta["fingerprint"] != self.fingerprint:
                raise SimulationError(
                    f"{path} belongs to a different scenario; remove it or use another --out directory"
                )
            self.sim.load_state(
                {
                    k: z[k]
                    for k in z.files
                    if k in Simulation.STATE_ARRAYS
                    or k in ("time", "steps", "rebuilds", "particle_steps", "inserted_mass", "inserted_count", "nchunk")
                }
            )
            self.fill_ts.load_checkpoint(z, "fill_rows")
            self.ts.load_checkpoint(z, "rows")
            if "bed_positions" in z.files:
                self.bed = ParticleSet(
                    z["bed_positions"], z["bed_diameters"], z["bed_densities"], z["bed_velocities"], z["bed_omegas"]
                )
                self.bed.extra = {k[len("bedextra_") :]: z[k] for k in z.files if k.startswith("bedextra_")}
        self.phase = meta["phase"]
        self.requested = meta["requested"]
        self.last_wave_time = meta["last_wave_time"]
        self.no_room = meta["no_room"]
        self.last_discharge_time = meta["last_discharge_time"]
        self.last_discharged = meta["last_discharged"]
        self.wall_elapsed = meta["wall_elapsed"]
        self.fill_duration = meta["fill_duration"]
        # the snapshot grid continues where it was (a checkpoint without the counter: take the
        # snapshot of the current interval as written, rather than writing one off the grid)
        every = self.every["snapshots"]
        self.last_snapshot = meta.get("last_snapshot", self._snapshot_index(every) if every else -1)
        self.rng.bit_generator.state = meta["rng"]
        self.sim.wallset.set_cap(meta["cap_closed"])
        self.sample_start = float(meta.get("sample_start", 0.0))
        self.sample_done = int(meta.get("sample_done", 0))
        if self.fields is not None and meta.get("fields"):
            self.fields.restore(meta["fields"])
        return True

    # ------------------------------------------------------------------ the step loop
    def _sample_time(self) -> float:
        """The time (s) the current sample interval started at: the clock, or, resumed inside an
        interval, the start of that interval."""
        return self.sample_start if self.sample_done else self.sim.time

    def _advance(self, nsteps: int, t_start: float) -> None:
        """Advance the sample interval of ``nsteps`` steps that starts at ``t_start`` (s), in
        chunks of about :data:`CHUNK_WALL_S` wall seconds, each followed by a signal check and the
        wall-clock checkpoint check. Interrupted inside the interval: a checkpoint at that step
        (with the interval's start and the steps done), then :class:`Interrupted`. The clock ends
        at t_start + nsteps Δt, as one ``advance(nsteps)`` leaves it."""
        sim = self.sim
        done = self.sample_done
        while done < nsteps:
            left = nsteps - done
            if self.step_wall > 0:
                q = CHUNK_WALL_S / self.step_wall
                k = left if q >= left else max(1, int(q))
            else:
                k = min(left, FIRST_CHUNK_STEPS)
            t0 = _time.perf_counter()
            sim.advance(k)
            self.step_wall = (_time.perf_counter() - t0) / k
            done += k
            if done < nsteps:
                self._report(sim.time + (self.fill_duration if self.phase == "fill" else 0.0), self._report_end)
                if interrupted() or _time.perf_counter() - self.last_ckpt > (self.every["checkpoint"] or math.inf):
                    self.sample_start, self.sample_done = t_start, done
                    self.save_checkpoint()
                    self.last_ckpt = _time.perf_counter()
                    if interrupted():
                        raise Interrupted()
        self.sample_done = 0
        sim.time = t_start + nsteps * sim.dt

    # ------------------------------------------------------------------ phases
    def _top_of_bed(self) -> float:
        a = self.sim.alive == 1
        if not a.any():
            return -np.inf
        return float(np.max(self.sim.x[a, 2] + self.sim.rad[a]))

    def _maybe_insert(self) -> None:
        s = self.s
        remaining = self.requested - self.sim.inserted_count
        if remaining <= 0 or self.no_room:
            return
        given = self.fill.insertion_interval
        # "auto": half the free-fall time over the cylinder height, s
        interval = 0.5 * np.sqrt(2.0 * s.hopper.cylinder_height / self.sim.g) if given == "auto" else float(given)
        t = self.sim.time
        if t - self.last_wave_time < interval - 1e-12:
            return
        z_lo, z_hi = insertion_slab(s, self._top_of_bed())
        sp = lattice_spacing(s.particles.max_diameter, self.fill.insertion_packing)
        if z_hi - z_lo < min_slab_height(s):
            # no room above the bed: if it has settled, what is in is all that fits
            ke = self.sim.kinetic_energy() / max(self.sim.n, 1)
            m = float(np.mean(self.sim.mass)) if self.sim.n else 1.0
            if ke < 1e-3 * m * self.sim.g * sp:
                self.no_room = True
            return
        wave = make_wave(s, remaining, z_lo, z_hi, self.rng)
        if len(wave):
            self.sim.add_particles(wave)
            self.last_wave_time = t

    def _settled(self) -> bool:
        """Kinetic energy per sphere below measure.settle_threshold (spheres in the box)."""
        sim = self.sim
        if sim.n == 0:
            return False
        a = sim.alive == 1
        thr = settle_threshold(self.fill.settle_kinetic_energy, sim.mass[a], 2.0 * sim.rad[a], sim.g)
        return sim.kinetic_energy() / max(int(a.sum()), 1) < thr

    def _sample(self, series: TimeSeries, t: float) -> None:
        sim = self.sim
        overlap = sim.take_max_overlap()
        sim.check_health(overlap)
        extra = self.fields.row_values(sim) if self.fields is not None else {}
        series.add_values(t, sample_native(sim, max_overlap_ratio=overlap, **extra))
        self._maybe_snapshot()

    def _snapshot_index(self, every: float) -> int:
        """k of the snapshot interval [k·every, (k+1)·every) the clock (s since the fill began) is in."""
        return int(np.floor((self.sim.time + self.fill_duration) / every + 1e-9))

    def _maybe_snapshot(self) -> None:
        """Particle snapshots every ``output.snapshot_interval`` simulated seconds, as numbered
        LAMMPS dump files (OVITO) and binary .vtu files listed in ``snapshots/particles.pvd``
        with their simulated times (ParaView); see :mod:`hopperflow.io.vtk`."""
        every = self.every["snapshots"]
        if every is None or self.out_dir is None:
            return
        sim = self.sim
        k = self._snapshot_index(every)
        if k <= self.last_snapshot:
            return
        self.last_snapshot = k
        d = self.out_dir / "snapshots"
        d.mkdir(exist_ok=True)
        from ...io.particles import write_lammps_dump

        parts = sim.particles()
        if self.s.output.lammps_dump:
            write_lammps_dump(
                d / f"particles.{sim.steps:09d}.dump",
                parts,
                self.s.box,
                timestep=sim.steps,
                time=sim.time,
            )
        if self.s.output.vtk:  # binary .vtu + particles.pvd (ParaView plays it in simulated time)
            from ...io.vtk import SnapshotSeries

            SnapshotSeries(d).add(sim.steps, sim.time, parts, sim.particle_ids())

    def _retime_fill_snapshots(self) -> None:
        """An extended fill's snapshots, like its time series, end at the opening t = 0: the
        snapshot of step k of the fill gets the time k·Δt − (fill length), s, in particles.pvd
        and in its dump (idempotent: a resume that ends the fill again writes the same)."""
        d = None if self.out_dir is None else self.out_dir / "snapshots"
        if d is None or not d.is_dir():
            return
        from ...io.particles import set_dump_time
        from ...io.vtk import SnapshotSeries

        sim, total = self.sim, self.fill_duration

        def time_of(step: int) -> float:
            return step * sim.dt - total

        SnapshotSeries(d).retime(time_of, sim.steps)
        for f in d.glob("particles.*.dump"):
            step = int(f.name.split(".")[1])
            if step <= sim.steps:
                set_dump_time(f, time_of(step))

    def _report(self, t: float, t_end: float, stage: str | None = None) -> None:
        el = self.wall_elapsed + (_time.perf_counter() - self._t0)
        rate = self.sim.particle_steps / el if el > 0 else 0.0
        fill = self.phase == "fill"
        if stage is None:  # the nominal fill, its extension until the bed settles, the discharge
            stage = ("filling" if self.sim.time < -0.5 * self.sim.dt else "settling") if fill else "discharging"
        done = t if fill else self.fill_duration + t
        self.progress.update(
            phase=self.phase,
            time=t,
            end=t_end,
            particles=int(self.sim.in_hopper().sum()),
            rate=rate,
            discharged=self.sim.discharged_mass(),
            stage=stage,
            total_time=done,
            total_end=self.fill_duration + self.discharge.run_time,
        )

    def run(self) -> EngineOutput:
        sim = self.sim
        self._t0 = _time.perf_counter()
        resumed = self.try_resume()
        sample = self.every["timeseries"]
        assert sample is not None, "the time series reporter has an interval"
        n_sample = max(1, steps_for(sample, sim.dt))
        ckpt_every = self.every["checkpoint"]  # wall-clock s
        assert ckpt_every is not None, "the checkpoint reporter has an interval"
        self.last_ckpt = _time.perf_counter()
        if not resumed:
            if self.given_bed is not None:
                sim.add_particles(self.given_bed)
                self.requested = len(self.given_bed)
                self.fill_duration = 0.0
            sim.time = -self.fill_duration
        # the first steps compile the kernels (numba, cached on disk): say so in progress.json
        self._report_end = self.fill_duration if self.phase == "fill" else self.discharge.run_time
        self._report(
            (sim.time + self.fill_duration) if self.phase == "fill" else sim.time, self._report_end, stage="compiling"
        )
        # ---------------- fill
        if self.phase == "fill":
            t_fill_end = 0.0  # the clock runs from −fill_time; the nominal fill ends at 0
            t_cap = self.fill.cap - self.fill_duration  # the longest fill (Fill.cap), on the clock
            if not resumed and self.fill_duration > 0:
                self._maybe_insert()
                self._sample(self.fill_ts, sim.time)
            self._report_end = self.fill_duration
            while True:
                t_ref = self._sample_time()
                end = t_fill_end if t_ref < t_fill_end - 0.5 * sim.dt else t_cap
                if t_ref >= end - 0.5 * sim.dt:
                    break
                self._advance(min(n_sample, steps_for(end - t_ref, sim.dt) or 1), t_ref)
                sim.full_rebuild()
                self._sample(self.fill_ts, sim.time)
                self._maybe_insert()
                self._report(sim.time + self.fill_duration, self.fill_duration)
                # every sphere in (or no room for more) and the bed settled: an explicit
                # threshold ends the fill at once, the default one ends an extended fill
                if (
                    fill_may_end(
                        self.fill.settle_kinetic_energy,
                        sim.time >= t_fill_end - 0.5 * sim.dt,
                        self.sim.inserted_count >= self.requested or self.no_room,
                    )
                    and self._settled()
                ):
                    break
                if interrupted() or _time.perf_counter() - self.last_ckpt > ckpt_every:
                    self.save_checkpoint()
                    self.last_ckpt = _time.perf_counter()
                    if interrupted():
                        raise Interrupted()
            # an extended fill: its time series ends at the opening t = 0 like a nominal one
            extra = max(sim.time, 0.0)
            if extra > 0.0:
                self.fill_ts.rows = [(r[0] - extra,) + tuple(r[1:]) for r in self.fill_ts.rows]
            self.fill_duration += sim.time
            if extra > 0.0:
                self._retime_fill_snapshots()
            # release: the clock restarts at the opening
            if self.fields is not None:
                self.fields.fill_end(sim)
            self.bed = sim.bed_with_history()
            sim.wallset.set_cap(False)
            sim.full_rebuild()
            sim.time = 0.0
            self.phase = "discharge"
            self.last_discharged = sim.discharged_mass()
            self._sample(self.ts, 0.0)
            self.save_checkpoint()
            self.last_ckpt = _time.perf_counter()
        # ---------------- discharge
        discharge = self.discharge
        t_end = discharge.run_time
        self._report_end = t_end
        while self._sample_time() < t_end - 0.5 * sim.dt:
            t_ref = self._sample_time()
            self._advance(min(n_sample, steps_for(t_end - t_ref, sim.dt) or 1), t_ref)
            sim.full_rebuild()
            self._sample(self.ts, sim.time)
            if self.fields is not None:
                self.fields.sample(sim)
            self._report(sim.time, t_end)
            m = sim.discharged_mass()
            if m > self.last_discharged:
                self.last_discharged = m
                self.last_discharge_time = sim.time
            reason = discharge.stop_reason(sim.time, int(sim.in_hopper().sum()), self.last_discharge_time)
            if reason:  # the protocol's stop rules (hopperflow.model.protocol)
                self.stop_reason = reason
                break
            if interrupted() or _time.perf_counter() - self.last_ckpt > ckpt_every:
                self.save_checkpoint()
                self.last_ckpt = _time.perf_counter()
                if interrupted():
                    raise Interrupted()
        if not self.stop_reason:
            self.stop_reason = "run_time"
        if self.fields is not None:
            self.fields.finish(sim)
        return self.output()

    def output(self) -> EngineOutput:
        sim = self.sim
        el = self.wall_elapsed + (_time.perf_counter() - self._t0)
        info = dict(
            engine=sim.engine_name,
            law=self.s.contact.law,
            timestep_s=sim.dt,
            particles_requested=self.requested,
            particles_inserted=sim.inserted_count,
            hopper_full=bool(self.no_room and sim.inserted_count < self.requested),
            simulated_time_s=float(sim.time),
            fill_time_s=self.fill_duration,
            fill_time_nominal_s=self.s.protocol.fill_time,
            fill_cap_s=self.s.protocol.fill_cap,
            wall_time_s=el,
            particle_steps=int(sim.particle_steps),
            steps=int(sim.steps),
            stop_reason=self.stop_reason,
            threads=sim.nchunk,
            neighbor_rebuilds=int(sim.rebuilds),
            timestep=sim.ts.to_dict(),
        )
        info.update(sim.engine_info())
        if self.fields is not None:
            info.update(self.fields.info)
        bed = self.bed if self.bed is not None else sim.particles()
        return EngineOutput(self.ts.arrays(), bed, sim.particles(), info, self.fill_ts.arrays())


def run(
    scenario: SetupOrScenario,
    out_dir: str | Path | None,
    *,
    bed: ParticleSet | None = None,
    progress=None,
    simulation: type = Simulation,
) -> EngineOutput:
    """Fill (or start from ``bed``), release and discharge ``scenario`` on the CPU; with
    ``out_dir`` None nothing is written (no checkpoints, no snapshots). ``scenario``: the resolved
    :class:`~hopperflow.model.setup.Setup` (the runner's; a scenario is resolved here).
    ``simulation``: the Simulation class to run the protocol with (the GPU engine passes
    ``GpuSimulation``)."""
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
    r = _Run(scenario, out_dir, bed, progress, simulation)
    try:
        with polling():
            return r.run()
    except SimulationError as err:
        err.partial = r.output()  # what was measured before the failure
        raise
