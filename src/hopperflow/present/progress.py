"""Progress of long runs and studies, on a terminal, in a batch log and on disk.

- On a terminal: a rich bar (phase, t / T, particles in the hopper, particle-steps/s, ETA).
- Otherwise (output redirected to a file, Slurm, ``nohup``): one plain line every
  ``interval`` wall seconds (30 s by default) and at each phase change::

    [quick] discharge t = 1.20 / 8.00 s | 2.41e3 left | 1.80 kg out | Q = 1.52 kg/s | 1.3e6 p-steps/s | wall 0:00:42 | ETA 0:03:10

- Always: ``progress.json`` in the run (or study) directory, rewritten atomically (write to a
  temporary file, then ``os.replace``) at most every ``json_interval`` s, at each phase change and
  at the end, with the same fields plus the process id and a state (running, finished, failed,
  interrupted). ``hopperflow status DIR`` reads it (:func:`run_status`, :func:`study_status`).

Units: simulated and wall times in s, masses in kg, flow rates in kg/s.
"""

from __future__ import annotations

import json
import os
import socket
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

from .fmt import fmt_hms, sig

PROGRESS_FILE = "progress.json"
PLAIN_INTERVAL_S = 30.0
JSON_INTERVAL_S = 2.0


# --------------------------------------------------------------------------- formatting


def _g3(x: float | None) -> str:
    return sig(x)


def atomic_write_json(path: Path, data: dict) -> None:
    """Write ``data`` to ``path`` atomically: a reader sees the old file or the new one."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w") as fh:
            fh.write(json.dumps(data, indent=2) + "\n")
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)  # never a stale temporary (a full disk, say)
        if err.filename is None:
            err.filename = str(tmp)
        raise
    for old in path.parent.glob(f".{path.name}.*.tmp"):  # left by a writer that died or hit a full disk
        old.unlink(missing_ok=True)


def _now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


# --------------------------------------------------------------------------- one run


@dataclass(frozen=True)
class ProgressOutput:
    """Where and how often progress is shown (injectable for tests): the ``stream`` (default
    stdout for a run, the console's file or stderr for a study), the ``clock`` (wall seconds,
    monotonic; default :func:`time.monotonic`), the seconds between plain lines (``interval``)
    and between writes of progress.json (``json_interval``)."""

    stream: TextIO | None = None
    clock: Callable[[], float] | None = None
    interval: float = PLAIN_INTERVAL_S
    json_interval: float = JSON_INTERVAL_S


class _Progress:
    """What the run and the study progress share: the progress.json record (its first fields,
    its end state and its throttled atomic write) and the context manager's exit."""

    out_dir: Path | None
    clock: Callable[[], float]
    json_interval: float
    _last_json: float
    _bar: Any
    state: dict

    @staticmethod
    def _initial_state(kind: str, label: str) -> dict:
        return {
            "kind": kind,
            "label": label,
            "state": "running",
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": _now_iso(),
        }

    def finish(self, state: str, message: str = "") -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.finish("finished")
        elif issubclass(exc_type, KeyboardInterrupt):
            self.finish("interrupted", "interrupted by the user (Ctrl-C) or a signal")
        else:
            self.finish("failed", f"{exc_type.__name__}: {exc}")
        if self._bar is not None:
            return self._bar.__exit__(exc_type, exc, tb)
        return False

    def _end(self, state: str, message: str, started: float) -> bool:
        """Record the end state once; False when it was recorded already."""
        if self.state.get("state") != "running":
            return False
        self.state["state"] = state
        if message:
            self.state["message"] = message
        self.state["wall_s"] = self.clock() - started
        return True

    def _json_wanted(self) -> bool:
        return self.out_dir is not None

    def _write_json(self, force: bool = False) -> None:
        if self.out_dir is None or not self._json_wanted():
            return
        now = self.clock()
        if not force and now - self._last_json < self.json_interval:
            return
        self._last_json = now
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            atomic_write_json(self.out_dir / PROGRESS_FILE, self.state)
        except OSError:
            pass  # progress must never stop a run


class RunProgress(_Progress):
    """Context manager; engines call ``update(phase=, time=, end=, particles=, rate=[, discharged=])``.

    ``time``/``end``: simulated time in the phase and its end (s); ``particles``: spheres in the
    hopper; ``rate``: particle-steps per wall second; ``discharged``: mass past the exit (kg).
    ``mode``: "auto" (bar on a terminal, plain lines otherwise), "bar", "plain" or "off";
    ``disable=True`` is "off" (progress.json is still written when ``out_dir`` is given).
    ``output`` (:class:`ProgressOutput`: stream, clock, intervals) is injectable for tests; ``run_time``
    (s, the discharge's planned duration) lets the ETA during the fill include the discharge.
    """

    def __init__(
        self,
        label: str = "",
        disable: bool = False,
        out_dir: str | Path | None = None,
        *,
        mode: str = "auto",
        output: ProgressOutput = ProgressOutput(),
        run_time: float | None = None,
    ):
        self.label = label
        self.stream = output.stream if output.stream is not None else sys.stdout
        self.clock = output.clock or time.monotonic
        self.interval, self.json_interval = output.interval, output.json_interval
        self.out_dir = Path(out_dir) if out_dir is not None else None
        if disable:
            mode = "off"
        if mode == "auto":
            mode = "bar" if getattr(self.stream, "isatty", lambda: False)() else "plain"
        self.mode = mode
        self._bar = None
        self._task: Any = None  # rich TaskID once the bar has one
        self._phase: str | None = None
        self._last_line = -float("inf")
        self._last_json = -float("inf")
        self._t_start = self.clock()
        self._phase_start: tuple[float, float] | None = None  # (wall, simulated) at the phase's start
        self._hist: deque = deque(maxlen=20)  # (simulated t, discharged kg) in the discharge
        self.state = self._initial_state("run", label)
        if run_time is not None:
            self.state["run_time_s"] = float(run_time)
        if mode == "bar":
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self._bar = Progress(
                TextColumn("[bold]{task.fields[phase]:<9}"),
                BarColumn(),
                TextColumn("t = {task.completed:.2f} / {task.total:.2f} s"),
                TextColumn("· {task.fields[particles]} in hopper"),
                TextColumn("· Q = {task.fields[q]}"),
                TextColumn("· {task.fields[rate]:.3g} p-steps/s"),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                console=Console(file=self.stream),
                transient=False,
            )

    # ------------------------------------------------------------------ context
    def __enter__(self):
        if self._bar is not None:
            self._bar.__enter__()
        if self.out_dir is not None and (self.out_dir / "summary.json").is_file():
            self._json_off = True  # a finished run: keep its record (a --fresh rerun writes at its first update)
        self._write_json(force=True)
        return self

    def finish(self, state: str, message: str = "") -> None:
        """Record the end state (finished, failed, interrupted) and print the last line."""
        if not self._end(state, message, self._t_start):
            return
        self.state["eta_s"] = 0.0 if state == "finished" else None
        if self.mode == "plain" and "phase" in self.state:
            self._emit(prefix=f"{state}: ")
        self._write_json(force=True)

    # ------------------------------------------------------------------ engine protocol
    def update(
        self,
        *,
        phase: str,
        time: float,
        end: float,
        particles: int,
        rate: float,
        discharged: float | None = None,
        **_ignored,
    ) -> None:
        now = self.clock()
        new_phase = phase != self._phase
        if new_phase:
            self._phase = phase
            self._phase_start = (now, time)
            self._hist.clear()
        if discharged is not None and phase == "discharge":
            self._hist.append((time, discharged))
        q = None
        if len(self._hist) >= 2 and self._hist[-1][0] > self._hist[0][0]:
            q = (self._hist[-1][1] - self._hist[0][1]) / (self._hist[-1][0] - self._hist[0][0])
        wall = now - self._t_start
        eta = None
        assert self._phase_start is not None  # set on the first update (a new phase)
        w0, t0 = self._phase_start
        if time > t0 and now > w0:
            sim_per_wall = (time - t0) / (now - w0)
            eta = max(end - time, 0.0) / sim_per_wall
            if phase == "fill" and self.state.get("run_time_s"):
                eta += self.state["run_time_s"] / sim_per_wall  # discharge at the fill's pace (upper bound)
        if eta is None:  # not measured yet: keep the estimate made before the run (cli run: cost.py)
            eta = self.state.get("eta_s")
        for key, kw_name in (("stage", "stage"), ("total_time_s", "total_time"), ("total_end_s", "total_end")):
            if _ignored.get(kw_name) is not None:  # compiling / filling / settling / discharging; s
                self.state[key] = _ignored[kw_name]
        self.state.update(
            phase=phase,
            time_s=time,
            end_s=end,
            particles_left=int(particles),
            discharged_mass_kg=discharged,
            flow_rate_kg_s=q,
            particle_steps_per_s=rate,
            wall_s=wall,
            eta_s=eta,
            updated=_now_iso(),
        )
        if self._bar is not None:
            if new_phase:
                self._task = self._bar.add_task(
                    self.label, total=max(end, 1e-12), phase=phase, particles=particles, rate=rate, q="-"
                )
            self._bar.update(
                self._task,
                completed=min(max(time, 0.0), end),
                total=max(end, 1e-12),
                particles=particles,
                rate=rate,
                q="-" if q is None else f"{q:.3g} kg/s",
            )
        elif self.mode == "plain" and (new_phase or now - self._last_line >= self.interval):
            self._emit()
            self._last_line = now
        self._write_json(force=new_phase)

    # ------------------------------------------------------------------ output
    def line(self) -> str:
        st = self.state
        parts = [
            f"[{self.label}] {st.get('phase', '-')} t = {st.get('time_s', 0.0):.2f} / {st.get('end_s', 0.0):.2f} s",
            f"{_g3(st.get('particles_left'))} left",
        ]
        if st.get("discharged_mass_kg") is not None:
            parts.append(f"{_g3(st['discharged_mass_kg'])} kg out")
        parts.append("Q = -" if st.get("flow_rate_kg_s") is None else f"Q = {_g3(st['flow_rate_kg_s'])} kg/s")
        parts += [
            f"{_g3(st.get('particle_steps_per_s'))} p-steps/s",
            f"wall {fmt_hms(st.get('wall_s'))}",
            f"ETA {fmt_hms(st.get('eta_s'))}",
        ]
        return " | ".join(parts)

    def _emit(self, prefix: str = "") -> None:
        print(prefix + self.line(), file=self.stream, flush=True)

    _json_off = False

    def _json_wanted(self) -> bool:
        # a finished run's record is kept until this run's first update
        return not (self._json_off and "phase" not in self.state)


# --------------------------------------------------------------------------- a study


class _Task:
    def __init__(self, description, total, completed, fields):
        self.description, self.total, self.completed, self.fields = description, total, completed, fields


class StudyProgress(_Progress):
    """The subset of ``rich.progress.Progress`` that :func:`hopperflow.workflows.study.run_study` uses
    (``add_task``, ``update``, ``tasks``, context manager), shown as a rich bar on a terminal
    and as plain lines otherwise, and mirrored into ``OUT/progress.json``.

    Plain line: ``[study paper-mini] 3/11 cases | 41 % | running Dd10 (discharge t=2.0/30 s) |
    wall 0:12:03 | ETA 0:17:20``. The ETA is elapsed wall time × (cost left / cost done), the
    cost of a case being its estimated particle-steps.
    """

    def __init__(
        self,
        label: str,
        out_dir: str | Path | None,
        *,
        console=None,
        disable: bool = False,
        mode: str = "auto",
        output: ProgressOutput = ProgressOutput(),
        n_cases: int = 0,
    ):
        self.label = label
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.clock = output.clock or time.monotonic
        self.interval, self.json_interval = output.interval, output.json_interval
        stream = output.stream
        if stream is None:
            stream = console.file if console is not None else sys.stderr
        self.stream = stream
        if disable:
            mode = "off"
        if mode == "auto":
            mode = "bar" if getattr(stream, "isatty", lambda: False)() else "plain"
        self.mode = mode
        self.tasks: list[_Task] = []
        self._t0 = self.clock()
        self._done0: float | None = None
        self._last_line = -float("inf")
        self._last_json = -float("inf")
        self._last_desc = None
        self.state = {**self._initial_state("study", label), "cases_total": n_cases}
        self._bar = None
        if mode == "bar":
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self._bar = Progress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                TextColumn("{task.fields[cases]}"),
                TimeElapsedColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
                console=console,
                transient=False,
            )

    def __enter__(self):
        if self._bar is not None:
            self._bar.__enter__()
        return self

    def add_task(self, description: str, total: float, completed: float = 0.0, **fields) -> int:
        self.tasks.append(_Task(description, total, completed, fields))
        if self._bar is not None:
            self._bar.add_task(description, total=total, completed=completed, **fields)  # type: ignore[arg-type]  # rich accepts a float
        self._refresh(len(self.tasks) - 1, force=True)
        return len(self.tasks) - 1

    def update(
        self,
        task: int,
        *,
        completed: float | None = None,
        advance: float | None = None,
        description: str | None = None,
        **fields,
    ) -> None:
        t = self.tasks[task]
        if completed is not None:
            t.completed = completed
        if advance is not None:
            t.completed += advance
        if description is not None:
            t.description = description
        t.fields.update(fields)
        if self._bar is not None:
            kw: dict[str, Any] = {
                k: v
                for k, v in (("completed", completed), ("advance", advance), ("description", description))
                if v is not None
            }
            self._bar.update(task, **kw, **fields)  # type: ignore[arg-type]  # rich TaskID: a NewType of int
        self._refresh(task)

    def finish(self, state: str, message: str = "") -> None:
        if not self._end(state, message, self._t0):
            return
        if state == "finished":
            self.state["eta_s"] = 0.0
        if self.mode == "plain" and self.tasks:
            print(f"{state}: " + self.line(), file=self.stream, flush=True)
        self._write_json(force=True)

    def line(self) -> str:
        st = self.state
        return " | ".join(
            [
                f"[study {self.label}] {st.get('cases', '-')}",
                f"{100 * st.get('fraction', 0.0):.0f} %",
                st.get("running", "-"),
                f"wall {fmt_hms(st.get('wall_s'))}",
                f"ETA {fmt_hms(st.get('eta_s'))}",
            ]
        )

    def _refresh(self, task: int, force: bool = False) -> None:
        t = self.tasks[task]
        now = self.clock()
        frac = t.completed / t.total if t.total else 0.0
        if self._done0 is None:
            self._done0 = t.completed
        done_now = t.completed - self._done0
        el = now - self._t0
        eta = el * (t.total - t.completed) / done_now if done_now > 0 and el > 0 else None
        cases = t.fields.get("cases", "")
        try:
            n_done = int(str(cases).split("/")[0])
        except ValueError:
            n_done = None
        self.state.update(
            cases=cases,
            cases_done=n_done,
            running=t.description,
            fraction=frac,
            wall_s=el,
            eta_s=eta,
            updated=_now_iso(),
        )
        # a new case (or a phase change inside it) is a "phase change" of the study
        key = t.description.split(" t=")[0]
        changed = key != self._last_desc
        self._last_desc = key
        if self.mode == "plain" and (force or changed or now - self._last_line >= self.interval):
            print(self.line(), file=self.stream, flush=True)
            self._last_line = now
        self._write_json(force=force or changed)


# --------------------------------------------------------------------------- status


def holder_pid(run_dir: str | Path) -> int | None:
    """The id of the live process that holds ``run_dir``, or None.

    The one place that decides "running": the holder of the run directory's OS lock
    (:func:`hopperflow.io.rundir.lock_holder`); for a directory written on another host (a shared
    file system, where the lock says nothing) the ``pid`` in ``progress.json`` of a run still
    marked running.
    """
    from ..io.rundir import lock_holder

    held = lock_holder(Path(run_dir))
    if held is not None:
        return held
    st = _read_progress(Path(run_dir))
    pid = st.get("pid")
    if st.get("state") != "running" or not isinstance(pid, int):
        return None
    if st.get("host") not in (None, socket.gethostname()):
        return pid  # another machine: trust the file
    return pid if _alive(pid) else None  # a writer that holds no lock (a plain RunProgress)


def _alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # a zombie (killed, not yet reaped) counts as gone
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def run_status(run_dir: str | Path) -> dict:
    """State of a run directory: running, finished, failed, interrupted or not started, with
    the fields of its progress.json (if any) and of summary.json when finished."""
    from ..io.rundir import summary_problem

    d = Path(run_dir)
    prog = _read_progress(d)
    out = {k: v for k, v in prog.items() if k != "kind"}
    out["dir"] = str(d)
    pid = holder_pid(d)
    problem = summary_problem(d) if pid is None and (d / "summary.json").is_file() else None
    if pid is not None:
        out["state"] = "running"
        out["pid"] = pid
    elif problem is not None:
        # the same reader as analyze (and the runner's "finished"): a summary or time series that
        # does not read back whole is not a finished run
        out["state"] = "damaged"
        out["message"] = f"{problem}; rerun the same command to redo the run"
    elif (d / "summary.json").is_file():
        out["state"] = "finished"
        try:
            sm = json.loads((d / "summary.json").read_text())
            out.update(
                regime=sm.get("regime"),
                steady_flow_rate_kg_s=sm.get("steady_flow_rate_kg_s"),
                simulated_time_s=sm.get("simulated_time_s"),
                wall_s=sm.get("wall_time_s"),
                particles_inserted=sm.get("particles_inserted"),
            )
        except (OSError, ValueError):
            pass
    elif (d / "error.txt").is_file() or (d / "summary_failed.json").is_file():
        out["state"] = "failed"
        try:
            out["message"] = (d / "error.txt").read_text().strip()
        except OSError:
            pass
    elif prog.get("state") == "running":
        out["state"] = "interrupted"
        out["message"] = f"process {prog.get('pid')} is gone (killed?); rerun the same command to resume"
    elif prog.get("state") in ("interrupted", "failed"):
        out["state"] = prog["state"]
    elif (d / "checkpoint.npz").is_file():
        out["state"] = "interrupted"
    else:
        out["state"] = "not started"
    out["resumable"] = (d / "checkpoint.npz").is_file()
    return out


def _read_progress(d: Path) -> dict:
    """progress.json as a dict ({} when absent or not a JSON object)."""
    try:
        prog = json.loads((d / PROGRESS_FILE).read_text())
    except (OSError, ValueError):
        return {}
    return prog if isinstance(prog, dict) else {}


def _manifest_cases(d: Path) -> tuple[list[str], str | None]:
    """The case names of a study's manifest.json and, when it does not read back, what is wrong
    (the names are then those of the directories under cases/)."""
    path = d / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
        cases = manifest.get("cases") if isinstance(manifest, dict) else None
        if not isinstance(cases, list) or not all(
            isinstance(c, dict) and isinstance(c.get("name"), str) for c in cases
        ):
            raise ValueError("no list of named cases")
        return [c["name"] for c in cases], None
    except FileNotFoundError:
        problem = f"{path}: no such file"
    except (OSError, ValueError) as err:
        problem = f"{path} is unreadable ({getattr(err, 'strerror', None) or err})"
    names = sorted(p.name for p in (d / "cases").iterdir() if p.is_dir()) if (d / "cases").is_dir() else []
    return names, problem


def study_status(study_dir: str | Path) -> dict:
    """State of a study directory: its own progress.json and each case's :func:`run_status`. A
    study whose manifest.json does not read back is "damaged" (its message names the file), with
    the cases found under ``cases/``."""
    d = Path(study_dir)
    names, manifest_problem = _manifest_cases(d)
    cases = []
    for name in names:
        st = run_status(d / "cases" / name)
        st["name"] = name
        cases.append(st)
    prog = _read_progress(d)
    out = {k: v for k, v in prog.items() if k != "kind"}
    out["dir"] = str(d)
    counts: dict[str, int] = {}
    for c in cases:
        counts[c["state"]] = counts.get(c["state"], 0) + 1
    out["counts"] = counts
    out["cases_total"] = len(cases)
    if any(c["state"] == "running" for c in cases) or holder_pid(d) is not None:
        out["state"] = "running"
    elif cases and counts.get("finished", 0) == len(cases):
        out["state"] = "finished"
    elif counts.get("failed"):
        out["state"] = "failed"
    elif counts.get("interrupted") or counts.get("finished") or prog.get("state") in ("running", "interrupted"):
        out["state"] = "interrupted"
    else:
        out["state"] = "not started"
    if manifest_problem is not None and out["state"] != "running":
        out["state"] = "damaged"
        out["message"] = (
            f"{manifest_problem}; remove it and rerun the same study command to rewrite it (finished cases are kept)"
        )
    out["cases"] = cases
    return out


# --------------------------------------------------------------------------- runner hook


class _Tee:
    """Forwards the engine's updates to ``inner`` and records them in ``out_dir/progress.json``."""

    def __init__(self, inner, rec: RunProgress):
        self.inner, self.rec = inner, rec

    def update(self, **kw) -> None:
        self.rec.update(**kw)
        if self.inner is not None:
            self.inner.update(**kw)

    def __enter__(self):
        self.rec.__enter__()
        return self

    def __exit__(self, *exc):
        return self.rec.__exit__(*exc)


def track_run(progress, out_dir: str | Path, scenario=None):
    """What :func:`hopperflow.workflows.runner.run_scenario` wraps the engine call in: ``progress`` itself
    when it already writes ``out_dir/progress.json``, otherwise a tee that does (so every run,
    a study's cases included, can be asked ``hopperflow status``)."""
    import contextlib

    out_dir = Path(out_dir)
    if (
        isinstance(progress, RunProgress)
        and progress.out_dir is not None
        and progress.out_dir.resolve() == out_dir.resolve()
    ):
        return contextlib.nullcontext(progress)
    label = getattr(scenario, "name", "") or out_dir.name
    rt = scenario.protocol.run_time if scenario is not None else None
    return _Tee(progress, RunProgress(label, out_dir=out_dir, mode="off", run_time=rt))
