"""``run(scenario, out_dir, *, bed, progress) -> EngineOutput`` through LAMMPS, and ``write_deck``.

LAMMPS's own files go to ``out_dir/lammps/`` (deck, data, log, dumps, raw time series); this
module reads them back into the :class:`~hopperflow.engines.base.EngineOutput` every engine
returns, so the runner writes the standard run directory.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..._version import __version__
from ...io.files import atomic_write
from ...io.particles import ParticleFileError, ParticleSet, read_lammps_dump
from ...io.rundir import CorruptFileError, Interrupted, polling
from ...measure.bed import TimeSeries
from ...model.protocol import phases
from ...model.setup import Setup, SetupOrScenario
from ..base import TIMESERIES_COLUMNS, EngineOutput
from . import deck as D
from . import fill as F
from .fields import DUMPS as FIELD_DUMPS
from .resolved import deck_setup
from .runner import LammpsError, LammpsSession, LammpsStopped, check_granular, find_lammps, run_lammps
from .snapshots import collect_snapshots, raw_snapshots

SUBDIR = "lammps"
POLL_S = 1.0  # wall seconds between two progress reports (a signal is looked for every runner.WAIT_S)
CHECKPOINT = "checkpoint.npz"  # in the run directory, as the native engine's (the runner and status look for it)


def load_checkpoint(out: Path) -> dict | None:
    """``out/checkpoint.npz`` of a stopped LAMMPS run: {"state": the deck's state at the stop
    (deck.read_checkpoint_state), "driven": the driven fill's loop state or None, "extra",
    "wall": wall s so far, "restart": LAMMPS's restart file (bytes)}; None when there is none.
    A damaged one, or another engine's, is a CorruptFileError."""
    import json
    import zipfile

    path = out / CHECKPOINT
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            restart = z["restart"].tobytes()
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, json.JSONDecodeError) as err:
        raise CorruptFileError(
            f"{path} is damaged ({type(err).__name__}: {err}); rerun with --fresh to start the run over"
        ) from None
    if meta.get("engine") != "lammps":
        raise CorruptFileError(f"{path} is not a LAMMPS checkpoint; rerun with --fresh to start the run over")
    meta["restart"] = restart
    return meta


def _keep_rows(path: Path, t_max: float) -> None:
    """Drop the rows of a LAMMPS text file (time first) after ``t_max`` (s)."""
    if not path.exists():
        return
    keep = []
    for line in path.read_text().splitlines():
        f = line.split()
        try:
            if f and not f[0].startswith("#") and float(f[0]) > t_max:
                continue
        except ValueError:
            pass
        keep.append(line)
    path.write_text("".join(x + "\n" for x in keep))


def _rows_to_checkpoint(wd: Path, info: D.DeckInfo, state: dict) -> None:
    """A resumed run's series end at the checkpoint: what an attempt after it wrote before it
    was killed (``kill -9``, a second signal) goes, so that the resumed rows are not taken for
    repeats of it."""
    eps = 0.5 * info.dt
    t = int(state["step"]) * info.dt  # LAMMPS time: from the fill's start, or from the opening
    if state["phase"] == "fill":
        _keep_rows(wd / "fill_timeseries.txt", t - info.fill_steps * info.dt + eps)
        for later in ("timeseries.txt", D.PROGRESS_DISCHARGE, "bed.dump", "inserted.txt", "fill_noroom.txt"):
            (wd / later).unlink(missing_ok=True)
    else:
        _keep_rows(wd / "timeseries.txt", t + eps)
    for done in ("final.dump", "final.txt"):
        (wd / done).unlink(missing_ok=True)


def _save_checkpoint(out: Path, wd: Path, driven: dict | None, extra: dict, before: dict | None, wall: float) -> str:
    """``out/checkpoint.npz`` from the files LAMMPS wrote when it stopped (the restart file, the
    deck's state) and this process's state; returns where the run stopped, in words."""
    import json

    try:
        state = D.read_checkpoint_state(wd / D.CHECKPOINT_STATE)
        restart = (wd / D.CHECKPOINT_RESTART).read_bytes()
    except (OSError, ValueError, IndexError) as err:
        raise LammpsError(f"LAMMPS stopped but wrote no checkpoint ({err}); log: {wd / 'log.lammps'}") from None
    meta = dict(
        engine="lammps",
        version=__version__,
        state=state,
        driven=driven,
        extra=extra,
        wall=float(before.get("wall", 0.0) if before else 0.0) + wall,
    )
    arrays: dict[str, Any] = dict(meta=np.asarray(json.dumps(meta)), restart=np.frombuffer(restart, dtype=np.uint8))
    atomic_write(out / CHECKPOINT, lambda tmp: np.savez(tmp, **arrays), suffix=".tmp.npz")
    return f"the {state['phase']}, step {state['step']}"


def read_dump(path: str | Path) -> ParticleSet:
    """A single-frame ``write_dump … custom id type x y z vx vy vz omegax omegay omegaz diameter
    mass`` file → ParticleSet sorted by id (densities from mass and diameter), through
    :func:`hopperflow.io.particles.read_lammps_dump`; a missing or unreadable dump is a LammpsError."""
    try:
        return read_lammps_dump(path).particles
    except ParticleFileError as err:
        raise LammpsError(str(err)) from None


def _kinetic_energy(p: ParticleSet) -> float:
    m = p.masses
    trans = 0.5 * float(np.sum(m * np.einsum("ij,ij->i", p.velocities, p.velocities)))
    rot = 0.5 * float(np.sum(0.1 * m * p.diameters**2 * np.einsum("ij,ij->i", p.omegas, p.omegas)))
    return trans + rot


def read_timeseries(path: str | Path, first: tuple | None = None) -> dict[str, np.ndarray]:
    """``fix print`` rows (time, discharged mass, in hopper, KE, overlap, atoms, then the
    registered measurements' columns named in the title line) → the standard columns (flow
    rate = Δ discharged mass / Δt over each row's bin), then those named extra columns (the
    LAMMPS engine leaves out a registered measurement that has no ``lammps`` formula: its deck
    prints no such column). ``first`` is a row (time, mass, n, ke, ovl) put in front when LAMMPS
    did not print the initial step (its extra columns: NaN)."""
    path = Path(path)
    rows: list[list[float]] = []
    extra: list[str] = []
    n_raw = len(D.TS_RAW.split())
    if path.exists():
        for line in path.read_text().splitlines():
            s = line.strip()
            if not s:
                continue
            if s.startswith("#"):
                names = s[1:].split()
                if not rows and names[:n_raw] == D.TS_RAW.split():
                    extra = [n for n in names[n_raw:] if n not in TIMESERIES_COLUMNS]
                continue
            try:
                rows.append([float(v) for v in s.split()])
            except ValueError:
                continue
    ts = TimeSeries(TIMESERIES_COLUMNS + tuple(extra))
    if first is not None and (not rows or rows[0][0] > first[0] + 1e-12):
        ts.add(*first)
    for r in rows:
        if ts.rows and r[0] <= ts.rows[-1][0]:
            continue  # a repeated row (a run boundary)
        more = {name: r[n_raw + k] for k, name in enumerate(extra) if n_raw + k < len(r)}
        ts.add(r[0], max(r[1], 0.0), int(round(r[2])), r[3], r[4], **more)  # m0 − mass(above): round-off −1e-12
    return ts.arrays()


def _particle_steps(path: Path, sample_steps: int) -> float:
    """Σ over samples of atoms × steps in the sample (from the atoms column); the first row is
    the run's step 0 and covers no steps."""
    total = 0.0
    last = None
    if path.exists():
        for line in path.read_text().splitlines():
            s = line.split()
            if s and not s[0].startswith("#"):
                try:
                    t, n = float(s[0]), float(s[5])
                except (IndexError, ValueError):
                    continue
                if last is not None and t > last:  # a repeated row (a resumed run's first): no steps
                    total += n * sample_steps
                last = t if last is None else max(last, t)
    return total


def loop_stats(log: Path) -> list[tuple[float, int, int]]:
    """(loop wall time s, steps, atoms at the end) of every ``run`` in a LAMMPS log."""
    out = []
    if log.exists():
        for line in log.read_text(errors="replace").splitlines():
            if line.startswith("Loop time of"):
                f = line.split()
                try:
                    out.append((float(f[3]), int(f[8]), int(f[11])))
                except (IndexError, ValueError):
                    pass
    return out


def _loop_time(log: Path) -> float:
    t = 0.0
    if log.exists():
        for line in log.read_text(errors="replace").splitlines():
            if line.startswith("Loop time of"):
                try:
                    t += float(line.split()[3])
                except (IndexError, ValueError):
                    pass
    return t


def _last_row(path: Path) -> list[float] | None:
    """The last whole numeric row of a text file that LAMMPS appends to (None: none yet)."""
    try:
        with open(path, "rb") as f:
            f.seek(0, 2)
            start = max(0, f.tell() - 4096)
            f.seek(start)
            lines = f.read().decode(errors="replace").splitlines()
    except OSError:
        return None
    for line in reversed(lines[1:] if start > 0 else lines):  # a first line cut by the seek: not a row
        try:
            row = [float(v) for v in line.split()]
        except ValueError:
            continue
        if row:
            return row
    return None


class _Progress:
    """The engine's progress reports (``progress.update``, as the native engine's: phase, stage,
    simulated time of the phase and of the whole run, spheres in the hopper, rate), from the
    rows LAMMPS appends: the time series (every sample) and the progress rows
    (:data:`deck.PROGRESS_FILE`, every few stop checks), so that a sample minutes away does not
    freeze ``hopperflow status``."""

    def __init__(self, progress, wd: Path, info: D.DeckInfo, s: Setup):
        import time

        self.progress, self.wd, self.info, self.s = progress, wd, info, s
        self.t0 = time.perf_counter()
        self.fill_nominal = info.fill_steps * info.dt
        self.run_time = phases(s)[2].run_time
        self._first: tuple[float, float, bool] | None = (
            None  # (wall s, step, in the discharge) of the first progress row
        )

    def _rate(self) -> float:
        import time

        el = time.perf_counter() - self.t0
        ps = _particle_steps(self.wd / "fill_timeseries.txt", self.info.sample_steps) + _particle_steps(
            self.wd / "timeseries.txt", self.info.sample_steps
        )
        return ps / el if el > 0 else 0.0

    def _fill_end(self) -> float:
        try:
            f = (self.wd / "inserted.txt").read_text().split()
            return float(f[f.index("fill_end_time") + 1])
        except (OSError, ValueError, IndexError):
            return self.fill_nominal

    def __call__(self, stage: str | None = None) -> None:
        import time

        if self.progress is None:
            return
        wd = self.wd
        ts = _last_row(wd / "timeseries.txt")
        prog = _last_row(wd / D.PROGRESS_DISCHARGE)
        discharge = ts is not None or prog is not None
        if not discharge:
            prog = _last_row(wd / D.PROGRESS_FILE)
            ts = _last_row(wd / "fill_timeseries.txt")
            if ts is not None:
                ts = [ts[0] + self.fill_nominal] + ts[1:]  # the fill's series counts from -fill_time
        t, n, m = 0.0, self.info.requested if self.info.has_bed else 0, 0.0
        if ts is not None and len(ts) >= 3:
            t, n, m = ts[0], int(ts[2]), ts[1]
        rate = None
        if prog is not None and len(prog) >= 4 and prog[1] >= t:
            t, n = prog[1], int(prog[3])
            # the pace since the first progress row this process saw (a resumed run's too), at
            # the spheres there now: a sample may be minutes away
            now = time.perf_counter()
            if self._first is None or self._first[2] != discharge:
                self._first = (now, prog[0], discharge)
            elif now > self._first[0]:
                rate = (prog[0] - self._first[1]) * prog[2] / (now - self._first[0])
        if discharge:
            fill_done = self._fill_end() if not self.info.has_bed else 0.0
            phase, end, done, total_end = "discharge", self.run_time, fill_done + t, fill_done + self.run_time
            stage = stage or "discharging"
        else:
            phase, end, done, total_end = "fill", self.fill_nominal, t, self.fill_nominal + self.run_time
            stage = stage or ("filling" if t < self.fill_nominal - 0.5 * self.info.dt else "settling")
        self.progress.update(
            phase=phase,
            time=t,
            end=end,
            particles=n,
            rate=self._rate() if rate is None else rate,
            discharged=m if discharge else 0.0,
            stage=stage,
            total_time=done,
            total_end=total_end,
        )


def write_deck(scenario: SetupOrScenario, out_dir: str | Path, *, bed: ParticleSet | None = None) -> Path:
    """``--deck-only``: write ``in.hopper``, ``bed.data`` (when a bed is given) and a Slurm batch
    example ``run_lammps.slurm`` into ``out_dir``; returns the deck's path. ``scenario``: a
    resolved Setup or a scenario (resolved here, :func:`.resolved.deck_setup`)."""
    scenario = deck_setup(scenario)
    out = Path(out_dir)
    info = D.write_deck(scenario, out, bed=bed)
    ranks = max(scenario.engine.ranks, 1)
    (out / "run_lammps.slurm").write_text(D.batch_script(scenario, info.path, ranks))
    return info.path


def read_run_dir(
    scenario: SetupOrScenario, wd: str | Path, info: D.DeckInfo | None = None, *, wall_time: float = float("nan")
) -> EngineOutput:
    """Turn a finished LAMMPS run directory (this engine's, or a cluster run of ``write_deck``'s
    deck) into an EngineOutput. ``scenario``: a resolved Setup or a scenario."""
    wd = Path(wd)
    scenario = deck_setup(scenario)
    dt = info.dt if info else None
    if dt is None:
        dt = scenario.dt
    sample = info.sample_steps if info else scenario.protocol.reporter("timeseries").every_steps(dt)
    bed = read_dump(wd / "bed.dump")
    final = read_dump(wd / "final.dump")
    n_bed = int(np.sum(bed.positions[:, 2] >= scenario.hopper.z_exit)) if len(bed) else 0
    first = (0.0, 0.0, n_bed, _kinetic_energy(bed), float("nan"))
    ts = read_timeseries(wd / "timeseries.txt", first)
    fill = read_timeseries(wd / "fill_timeseries.txt")
    # the fill's end (LAMMPS time since the fill began; atoms); no room (the scheduled deck)
    fill_ph = scenario.protocol.fill
    nominal = (info.fill_steps if info else max(0, round(fill_ph.duration / dt))) * dt
    fill_time, no_room = nominal, False
    if info is None or not info.has_bed:
        try:
            f = (wd / "inserted.txt").read_text().split()
            fill_time = float(f[f.index("fill_end_time") + 1])
        except (OSError, ValueError, IndexError):
            pass
        try:
            no_room = float((wd / "fill_noroom.txt").read_text().split()[1]) > 0.5
        except (OSError, ValueError, IndexError):
            pass
    # an extended fill: its time series is shifted to end at the opening t = 0 (as native)
    extra = max(fill_time - nominal, 0.0)
    if extra > 0.0 and len(fill["time_s"]):
        fill["time_s"] = fill["time_s"] - extra
    stop = (wd / "stop_reason.txt").read_text().strip() if (wd / "stop_reason.txt").exists() else "unknown"
    sim_time = float(ts["time_s"][-1]) if len(ts["time_s"]) else 0.0
    if (wd / "final.txt").exists():
        try:
            sim_time = float((wd / "final.txt").read_text().split()[1])
        except (IndexError, ValueError):
            pass
    steps = _particle_steps(wd / "fill_timeseries.txt", sample) + _particle_steps(wd / "timeseries.txt", sample)
    requested = info.requested if info else scenario.particles.count
    info_d = dict(
        engine="lammps",
        law=scenario.contact.law,
        timestep_s=dt,
        particles_requested=int(requested if info and info.has_bed else scenario.particles.count),
        particles_inserted=len(bed),
        simulated_time_s=sim_time,
        hopper_full=bool(no_room and len(bed) < requested),
        fill_time_s=fill_time,
        fill_time_nominal_s=fill_ph.duration,
        fill_cap_s=fill_ph.cap,
        wall_time_s=wall_time,
        particle_steps=int(steps),
        stop_reason=stop,
        lammps_loop_time_s=_loop_time(wd / "log.lammps"),
        lammps_dir=str(wd),
    )
    if scenario.output.fields:  # the static bed's and the discharge's fields from the deck's dumps (fields.py)
        from .fields import run_fields

        info_d.update(run_fields(scenario, wd, wd.parent, ts, dt, fill, nominal + extra))
    return EngineOutput(ts, bed, final, info_d, fill)


def _driven_fill(sess: LammpsSession, s: Setup, wd: Path, info: D.DeckInfo, poll, resume: dict | None = None) -> dict:
    """The fill, driven segment by segment with the native engine's rules (fill.next_wave,
    fill.fill_ends; engines/native/driver.py ``_Run.run``): a wave at the start, then after each
    ``sample_interval`` the state (time, top of the bed, KE, atoms, mass, mean diameter) decides
    the next wave and whether the fill ends; segments run to the nominal ``fill_time`` and then
    on to ``protocol.fill_cap``. Returns the fill's bookkeeping for the summary.

    Each segment runs in chunks (``chunk_drivenfill.in``, deck.chunk_steps). SIGINT/SIGTERM (the
    session creates the stop file): after the chunk, LAMMPS writes its checkpoint and quits, and
    :class:`LammpsStopped` carries this loop's state (the segment's target, the waves so far,
    the random stream). ``resume``: that state; the loop goes on with the stopped segment."""
    rng = np.random.default_rng(s.protocol.fill.seed)
    requested = s.particles.count
    interval = F.insertion_interval(s)
    fill_time = info.fill_steps * info.dt
    st: dict[str, Any] = dict(inserted=0, waves=0, last=-np.inf, no_room=False)
    if resume is not None:
        st.update(resume["st"])
        rng.bit_generator.state = resume["rng"]

    def maybe_insert(t: float, top: float, ke: float, n: int, mass: float) -> None:
        remaining = requested - st["inserted"]
        if remaining <= 0 or st["no_room"] or t - st["last"] < interval - 1e-12:
            return
        wave, st["no_room"] = F.next_wave(s, remaining, top, ke / max(n, 1), mass / n if n else 1.0, rng)
        if wave is not None:
            name = D.write_wave(wd, st["waves"], wave, s)
            sess.send(f"read_data {name} add append")
            st["inserted"] += len(wave)
            st["waves"] += 1
            st["last"] = t

    def stopped(step: int) -> LammpsStopped:
        """The loop's state for the checkpoint (LAMMPS wrote its own, inside the segment to
        ``step``): as it was when the segment was sent."""
        st_ = {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in st.items()}
        return LammpsStopped(dict(target=step, st=st_, rng=rng.bit_generator.state))

    settled = False
    step = 0
    if resume is None:
        if info.fill_steps > 0:
            maybe_insert(-fill_time, -np.inf, 0.0, 0, 0.0)
    else:
        step = int(resume["target"])
        if st["last"] is None:
            st["last"] = -np.inf
    first = resume is not None
    while True:
        if not first:
            end = info.fill_steps if step < info.fill_steps else info.cap_steps
            if step >= end:
                break
            step = min(step + info.sample_steps, end)
        first = False
        # the segment in chunks (deck.chunk_steps): a signal stops it before the next chunk (after
        # its last: before the next segment's first), LAMMPS writes its checkpoint and quits
        sess.send(f"variable hftgt equal {step}", "include chunk_drivenfill.in")
        try:
            t, top, ke, n, mass, dmean = sess.query("time", "c_ztop", "v_ke", "atoms", "mass(all)", "c_dmean")
        except LammpsStopped:
            raise stopped(step) from None
        n = int(round(n))
        maybe_insert(t - fill_time, top if n else -np.inf, ke, n, mass)
        if poll is not None:
            poll()
        if F.fill_ends(s, step >= info.fill_steps, st["inserted"], requested, st["no_room"], n, ke, mass, dmean):
            settled = True
            break
    return dict(
        insertion_waves=st["waves"],
        fill_settled=settled,
        fill_no_room=st["no_room"],
        hopper_full=bool(st["no_room"] and st["inserted"] < requested),
    )


def run(
    scenario: SetupOrScenario,
    out_dir: str | Path,
    *,
    bed: ParticleSet | None = None,
    progress=None,
    timeout: float | None = None,
    fill: str = "driven",
) -> EngineOutput:
    """Run ``scenario`` through LAMMPS (``engine.ranks`` MPI ranks of the PyPI build, or
    ``engine.lammps_command``), from ``bed`` when given (the outlet then opens at once), else
    filling with hopperflow's insertion waves: ``fill="driven"`` (default) decides each wave
    from the state as the native engine does (LAMMPS reads its commands from a pipe; the
    commands sent are kept as ``lammps/in.hopper``), ``fill="scheduled"`` runs the ``--deck-only``
    deck with its precomputed waves (fill.py). Raises :class:`LammpsError` (a SimulationError) on
    failure. ``scenario``: the runner's resolved :class:`~hopperflow.model.setup.Setup` (or a
    scenario); the deck's time step, constants and Fill come from ``particles.*``, not from the
    bed (:func:`.resolved.deck_setup`)."""
    if fill not in ("driven", "scheduled"):
        raise ValueError(f"fill = {fill!r}: expected 'driven' or 'scheduled'")
    scenario = deck_setup(scenario)
    out = Path(out_dir).resolve()
    wd = out / SUBDIR
    wd.mkdir(parents=True, exist_ok=True)
    ckpt = load_checkpoint(out)
    if ckpt is not None and scenario.output.fields:
        raise LammpsError(
            f"{out / CHECKPOINT}: resuming a LAMMPS run with output.fields is not supported (its field "
            "dumps would repeat the stopped step); rerun with --fresh"
        )
    for stale in (D.STOP_FILE, D.CHECKPOINT_STATE, LammpsSession.QUERY):
        (wd / stale).unlink(missing_ok=True)
    if ckpt is None:
        for stale in (
            "timeseries.txt",
            "fill_timeseries.txt",
            "bed.dump",
            "final.dump",
            "final.txt",
            "stop_reason.txt",
            "inserted.txt",
            "fill_noroom.txt",
            D.PROGRESS_FILE,
            D.PROGRESS_DISCHARGE,
            D.CHECKPOINT_RESTART,
            *FIELD_DUMPS,
        ):
            (wd / stale).unlink(missing_ok=True)
        for old_log in wd.glob("log.part*.lammps"):
            old_log.unlink()
        for stale_snap in raw_snapshots(wd):  # an earlier attempt's snapshot dumps
            stale_snap[2].unlink()
    else:  # the restart file back beside the deck; the stopped part's log kept as log.partN.lammps
        (wd / D.CHECKPOINT_RESTART).write_bytes(ckpt["restart"])
        if (wd / "log.lammps").exists():
            (wd / "log.lammps").replace(wd / f"log.part{len(list(wd.glob('log.part*.lammps')))}.lammps")
    inst = find_lammps(scenario.engine.ranks, scenario.engine.lammps_command)
    check_granular(inst, wd)
    mode = "scheduled" if bed is not None else fill
    state = ckpt["state"] if ckpt is not None else None
    info = D.write_deck(scenario, wd, bed=bed, ranks=inst.ranks, fill=mode, resume=state)
    if state is not None:
        _rows_to_checkpoint(wd, info, state)
    poll = _Progress(progress, wd, info, scenario)
    poll(stage="starting")  # LAMMPS starts (no compile: a built executable)
    extra: dict = {}
    try:
        with polling():  # SIGINT/SIGTERM set a flag: the session stops LAMMPS with a checkpoint
            if mode == "driven" and (state is None or state["phase"] == "fill"):
                transcript = wd / (D.DECK if state is None else "in.resumed_session")
                sess = LammpsSession(inst, wd, transcript=transcript, timeout=timeout, poll=poll, poll_interval=POLL_S)
                try:
                    sess.send(f"include {D.SETUP}")
                    extra = _driven_fill(sess, scenario, wd, info, poll, ckpt["driven"] if ckpt else None)
                    sess.send(f"include {D.DISCHARGE}")
                    wall = sess.close()
                except BaseException:
                    sess.kill()
                    raise
            else:
                if ckpt is not None and ckpt.get("extra"):
                    extra = dict(ckpt["extra"])
                wall = run_lammps(inst, info.path, wd, poll=poll, timeout=timeout, poll_interval=POLL_S)
    except LammpsStopped as stop:
        driven = stop.args[0] if stop.args else None
        import time

        where = _save_checkpoint(out, wd, driven, extra, ckpt, time.perf_counter() - poll.t0)
        step = int(where.rsplit(" ", 1)[-1])
        raise Interrupted(
            f"interrupted: LAMMPS stopped in {where} (t = {step * info.dt:.6g} s into the phase); "
            f"checkpoint {out / CHECKPOINT} (rerun the same command to resume)"
        ) from None
    if ckpt is not None:
        wall += float(ckpt.get("wall", 0.0))
    for done in (D.CHECKPOINT_RESTART, D.CHECKPOINT_STATE, D.STOP_FILE):  # the run ended: no more use
        (wd / done).unlink(missing_ok=True)
    result = read_run_dir(scenario, wd, info, wall_time=wall)
    result.info.update(ranks=inst.ranks, lammps_command=inst.describe(), **extra)
    if info.snapshot_steps is not None:  # the dumps → the native snapshots/ series (snapshots.py)
        result.info["snapshots"] = collect_snapshots(
            scenario, wd, out, dt=info.dt, fill_time=0.0 if bed is not None else result.info["fill_time_s"]
        )
    if bed is None:
        result.info["lammps_fill"] = mode
    return result
