"""Find and run LAMMPS: the PyPI ``lammps`` wheel (one process or N MPI ranks) or a site command.

The PyPI wheel ships ``lmp`` and ``liblammps.so`` linked against MPICH's ``libmpi.so.12``, which
the ``mpich`` wheel installs into the environment's ``lib/`` — a directory the dynamic loader does
not search. ``lammps.lammps()`` from Python then fails with "libmpi.so.12: cannot open shared
object file". We never load LAMMPS into this process: we run the wheel's ``lmp`` executable in a
subprocess (under the wheel's own ``mpiexec`` for N > 1 ranks) with ``LD_LIBRARY_PATH`` extended
by the directory that holds ``libmpi.so.12``. :func:`preload_mpi` is there for anyone who wants the
Python module anyway.

:func:`run_lammps` runs a complete deck (``lmp -in``); :class:`LammpsSession` feeds ``lmp`` its
commands through a pipe so that Python can decide the next one from LAMMPS's state (the driven
fill, fill.py). Errors are :class:`LammpsError` (a :class:`~hopperflow.engines.base.SimulationError`)
carrying LAMMPS's own last ``ERROR`` line and the log's path.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..base import SimulationError

STOP_FILE = "hf_stop"  # created on SIGINT/SIGTERM; looked for after every chunk of the deck's runs (deck.py)
STOPPED_STATUS = 3  # LAMMPS's exit status after it wrote its checkpoint (deck.CHECKPOINT_STATUS)
WAIT_S = 0.05  # wall seconds between two looks at LAMMPS (its exit, a signal)


class LammpsStopped(Exception):
    """LAMMPS stopped on SIGINT/SIGTERM after writing its checkpoint (exit :data:`STOPPED_STATUS`)."""


def _request_stop(workdir: Path) -> None:
    """A signal arrived (:func:`hopperflow.io.rundir.interrupted`): create the stop file that the
    deck looks for after every chunk of its runs (once)."""
    from ...io.rundir import interrupted

    if interrupted():
        stop = workdir / STOP_FILE
        if not stop.exists():
            stop.touch()


def _child_setup() -> None:  # pragma: no cover - runs in the child before exec
    """LAMMPS in its own session (a Ctrl-C in the terminal reaches Python, which stops LAMMPS
    cleanly with a checkpoint; LAMMPS itself would die at once) that dies with its parent."""
    os.setsid()
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            ctypes.CDLL(None).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


class LammpsError(SimulationError):
    """LAMMPS is missing, lacks a package, or a LAMMPS run failed (message says which, and where
    the log is)."""

    def __init__(self, message: str, log_path: Path | None = None, lammps_message: str | None = None):
        super().__init__(message)
        self.log_path = log_path
        self.lammps_message = lammps_message


@dataclass
class LammpsInstall:
    """How to start LAMMPS: ``argv`` prefix (e.g. ``[mpiexec, -n, 4, lmp]``) and extra env."""

    argv: list[str]
    env: dict[str, str] = field(default_factory=dict)
    source: str = "pypi"  # "pypi" or "site"
    ranks: int = 1

    def describe(self) -> str:
        return " ".join(shlex.quote(a) for a in self.argv)


def _mpi_lib_dir() -> Path | None:
    """Directory holding the ``libmpi.so.12`` of the ``mpich`` wheel (None when not found)."""
    try:
        from importlib import metadata

        for f in metadata.files("mpich") or []:
            if "libmpi.so" in str(f):
                return Path(f.locate()).resolve().parent
    except Exception:  # noqa: BLE001 - the wheel may simply be absent
        pass
    cand = Path(sys.prefix) / "lib"
    if (cand / "libmpi.so.12").exists():
        return cand
    return None


def _pypi_lammps_dir() -> Path | None:
    """The installed ``lammps`` wheel's package directory (holds ``lmp`` and ``liblammps.so``)."""
    try:
        import importlib.util

        spec = importlib.util.find_spec("lammps")
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.submodule_search_locations:
        return None
    d = Path(list(spec.submodule_search_locations)[0])
    return d if (d / "lmp").exists() else None


def _mpiexec() -> str | None:
    """The ``mpiexec`` that belongs to the wheel's MPICH (same environment), else one on PATH."""
    for name in ("mpiexec", "mpiexec.hydra", "mpirun"):
        cand = Path(sys.prefix) / "bin" / name
        if cand.exists() and os.access(cand, os.X_OK):
            return str(cand)
    return shutil.which("mpiexec")


def loader_env() -> dict[str, str]:
    """Environment additions that make the wheel's ``lmp`` find ``libmpi.so.12``."""
    libdir = _mpi_lib_dir()
    if libdir is None:
        return {}
    old = os.environ.get("LD_LIBRARY_PATH", "")
    parts = [str(libdir)] + [p for p in old.split(":") if p and p != str(libdir)]
    return {"LD_LIBRARY_PATH": ":".join(parts)}


def preload_mpi() -> bool:
    """Load ``libmpi.so.12`` with RTLD_GLOBAL so that ``import lammps; lammps.lammps()`` works in
    this process. Returns True when a library was loaded."""
    import ctypes

    libdir = _mpi_lib_dir()
    if libdir is None:
        return False
    ctypes.CDLL(str(libdir / "libmpi.so.12"), mode=ctypes.RTLD_GLOBAL)
    return True


def find_lammps(ranks: int = 1, command: str | None = None) -> LammpsInstall:
    """How to run LAMMPS on ``ranks`` MPI ranks, or with a site ``command`` ("srun lmp",
    "mpirun -np 64 lmp"; used verbatim, ``ranks`` is then the site's business).

    Raises :class:`LammpsError` when neither is available."""
    if command:
        argv = shlex.split(command)
        if not argv or shutil.which(argv[0]) is None and not Path(argv[0]).exists():
            raise LammpsError(
                f"engine.lammps_command = {command!r}: '{argv[0] if argv else ''}' is not an executable on PATH"
            )
        return LammpsInstall(argv, {}, "site", ranks)
    d = _pypi_lammps_dir()
    if d is None:
        raise LammpsError(
            "the LAMMPS engine needs LAMMPS: install it with `pip install 'hopperflow[lammps]'` "
            "(the PyPI 'lammps[mpi]' wheel), or name a site build with --lammps-command 'srun lmp'"
        )
    lmp = str(d / "lmp")
    env = loader_env()
    if ranks > 1:
        mpiexec = _mpiexec()
        if mpiexec is None:
            raise LammpsError(
                f"engine.ranks = {ranks} needs an 'mpiexec'; none was found next to Python "
                f"({sys.prefix}/bin) or on PATH. Install 'lammps[mpi]' (it brings mpich) or use "
                "--lammps-command"
            )
        return LammpsInstall([mpiexec, "-n", str(ranks), lmp], env, "pypi", ranks)
    return LammpsInstall([lmp], env, "pypi", 1)


def last_error(log_text: str) -> str | None:
    """LAMMPS's last ``ERROR`` message in a log/screen text (with the line that follows it when
    LAMMPS wraps the message), or None."""
    lines = log_text.splitlines()
    for k in range(len(lines) - 1, -1, -1):
        s = lines[k].strip()
        if s.startswith("ERROR") or "ERROR:" in s or s.startswith("ERROR on proc"):
            msg = s
            # LAMMPS prints "Last input line: ..." or "(src/...)" just after some errors
            if k + 1 < len(lines) and lines[k + 1].strip().startswith("Last command"):
                msg += " | " + lines[k + 1].strip()
            return msg
    return None


_INFO_CACHE: dict[tuple, str] = {}


def check_granular(inst: LammpsInstall, workdir: Path) -> None:
    """Refuse a LAMMPS without the GRANULAR package, before any real work is done."""
    key = tuple(inst.argv)
    workdir = Path(workdir).resolve()
    if key not in _INFO_CACHE:
        probe = workdir / "lammps_probe.in"
        probe.write_text("info config styles pair\n")
        argv = _serial_argv(inst) + ["-in", str(probe), "-log", "none", "-nocite"]
        try:
            out = subprocess.run(
                argv, cwd=workdir, env={**os.environ, **inst.env}, capture_output=True, text=True, timeout=120
            )
        except (OSError, subprocess.TimeoutExpired) as err:
            raise LammpsError(f"cannot start LAMMPS ({' '.join(argv)}): {err}") from None
        finally:
            probe.unlink(missing_ok=True)
        text = out.stdout + out.stderr
        if out.returncode != 0:
            raise LammpsError(
                f"LAMMPS ({' '.join(argv)}) did not start (exit {out.returncode}): "
                f"{last_error(text) or text.strip()[-500:]}"
            )
        _INFO_CACHE[key] = text
    text = _INFO_CACHE[key]
    if "gran/hertz/history" not in text or "granular" not in text:
        raise LammpsError(
            f"this LAMMPS ({inst.describe()}) was built without the GRANULAR package (no pair styles "
            "granular / gran/hertz/history); rebuild with -D PKG_GRANULAR=on or use the PyPI wheel"
        )


def _serial_argv(inst: LammpsInstall) -> list[str]:
    """The LAMMPS executable alone (for the probe): strip a leading mpiexec/srun wrapper."""
    if inst.source == "pypi":
        return [inst.argv[-1]]
    argv = list(inst.argv)
    for k, a in enumerate(argv):
        if Path(a).name.startswith("lmp") or "lammps" in Path(a).name:
            return argv[k:]
    return argv


def run_lammps(
    inst: LammpsInstall,
    deck: Path,
    workdir: Path,
    log_name: str = "log.lammps",
    *,
    poll: Callable[[], None] | None = None,
    poll_interval: float = 1.0,
    timeout: float | None = None,
) -> float:
    """Run ``deck`` in ``workdir``; returns the wall time (s). Screen output goes to
    ``lammps.screen``; ``poll`` is called every ``poll_interval`` s while LAMMPS runs (progress).

    Raises :class:`LammpsError` with LAMMPS's last ERROR line and the log path on failure."""
    workdir = Path(workdir).resolve()
    deck = Path(deck).resolve()
    log = workdir / log_name
    screen = workdir / "lammps.screen"
    argv = inst.argv + ["-in", str(deck), "-log", log_name, "-nocite"]
    env = {**os.environ, **inst.env, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    t0 = time.perf_counter()
    with open(screen, "w") as out:
        try:
            proc = subprocess.Popen(
                argv, cwd=workdir, env=env, stdout=out, stderr=subprocess.STDOUT, preexec_fn=_child_setup
            )
        except OSError as err:
            raise LammpsError(f"cannot start LAMMPS ({' '.join(argv)}): {err}") from None
        last_poll = t0
        try:
            while True:
                try:
                    rc = proc.wait(timeout=WAIT_S)
                    break
                except subprocess.TimeoutExpired:
                    _request_stop(Path(workdir))
                    if poll is not None and time.perf_counter() - last_poll >= poll_interval:
                        last_poll = time.perf_counter()
                        poll()
                    if timeout is not None and time.perf_counter() - t0 > timeout:
                        proc.kill()
                        proc.wait()
                        raise LammpsError(
                            f"LAMMPS ran longer than {timeout:g} s and was stopped; log: {log}", log
                        ) from None
        except BaseException:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            raise
    wall = time.perf_counter() - t0
    if poll is not None:
        poll()
    if rc == STOPPED_STATUS:
        raise LammpsStopped()
    if rc != 0:
        raise _failure(rc, log, screen)
    return wall


def _failure(rc: int | None, log: Path, screen: Path) -> LammpsError:
    """The LammpsError for a LAMMPS that stopped with status ``rc``: its last ERROR line."""
    text = ""
    for p in (log, screen):
        if p.exists():
            text += p.read_text(errors="replace") + "\n"
    msg = last_error(text)
    if msg is None:
        tail = screen.read_text(errors="replace").strip().splitlines()[-5:] if screen.exists() else []
        msg = " / ".join(tail) or f"exit status {rc}"
    return LammpsError(f"LAMMPS failed: {msg} (log: {log})", log, msg)


class LammpsSession:
    """LAMMPS (any :class:`LammpsInstall`: the wheel, N ranks under ``mpiexec``, a site command)
    reading its commands from a pipe, so that Python can decide the next command from the state:
    ``send`` commands, ``query`` values (LAMMPS ``print``s them to a small file that we wait for),
    ``close`` (end of input: LAMMPS finishes what it was given and exits).

    Every command except the queries is also written to ``transcript`` (when given): a deck that
    replays the session with ``lmp -in``. Errors are :class:`LammpsError` with LAMMPS's last
    ERROR line, as :func:`run_lammps`."""

    QUERY = "hf_query.txt"

    def __init__(
        self,
        inst: LammpsInstall,
        workdir: Path,
        log_name: str = "log.lammps",
        *,
        transcript: Path | None = None,
        timeout: float | None = None,
        poll: Callable[[], None] | None = None,
        poll_interval: float = 1.0,
    ):
        self.workdir = Path(workdir).resolve()
        self.log = self.workdir / log_name
        self.screen = self.workdir / "lammps.screen"
        self.timeout, self.poll, self.poll_interval = timeout, poll, poll_interval
        self.t0 = time.perf_counter()
        self._last_poll = self.t0
        self._seq = 0
        (self.workdir / self.QUERY).unlink(missing_ok=True)
        self._transcript = open(transcript, "w") if transcript is not None else None
        argv = inst.argv + ["-log", log_name, "-nocite"]
        env = {**os.environ, **inst.env, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
        self._out = open(self.screen, "w")
        try:
            self.proc = subprocess.Popen(
                argv,
                cwd=self.workdir,
                env=env,
                stdin=subprocess.PIPE,
                stdout=self._out,
                stderr=subprocess.STDOUT,
                text=True,
                preexec_fn=_child_setup,
            )
        except OSError as err:
            self._out.close()
            raise LammpsError(f"cannot start LAMMPS ({' '.join(argv)}): {err}") from None

    def _check(self) -> None:
        rc = self.proc.poll()
        if rc is not None:
            self._out.flush()
            if rc == STOPPED_STATUS:
                raise LammpsStopped()
            raise _failure(rc, self.log, self.screen)
        _request_stop(self.workdir)
        now = time.perf_counter()
        if self.timeout is not None and now - self.t0 > self.timeout:
            self.kill()
            raise LammpsError(f"LAMMPS ran longer than {self.timeout:g} s and was stopped; log: {self.log}", self.log)
        if self.poll is not None and now - self._last_poll >= self.poll_interval:
            self._last_poll = now
            self.poll()

    def send(self, *lines: str, record: bool = True) -> None:
        text = "".join(line.rstrip("\n") + "\n" for line in lines)
        if record and self._transcript is not None:
            self._transcript.write(text)
            self._transcript.flush()
        assert self.proc.stdin is not None  # opened with stdin=PIPE
        try:
            self.proc.stdin.write(text)
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError):
            self.proc.wait()
            self._check()
            raise
        self._check()

    def query(self, *exprs: str) -> list[float]:
        """Values of LAMMPS equal-style formulas (``time``, ``c_ztop``, ``mass(all)`` …) once
        LAMMPS has executed everything sent before (waits for it)."""
        self._seq += 1
        head = f"HF {self._seq} "
        body = " ".join(f"$({e}:%.17g)" for e in exprs)
        self.send(f'print "{head}{body} END" file {self.QUERY} screen no', record=False)
        path = self.workdir / self.QUERY
        wait = 0.001
        while True:
            try:
                text = path.read_text()
            except OSError:
                text = ""
            if text.startswith(head) and text.rstrip().endswith("END"):
                return [float(v) for v in text.split()[2:-1]]
            self._check()
            time.sleep(wait)
            wait = min(2 * wait, 0.05)

    def close(self) -> float:
        """End the input, wait for LAMMPS to finish; returns the session's wall time (s)."""
        assert self.proc.stdin is not None  # opened with stdin=PIPE
        try:
            self.proc.stdin.close()
        except (BrokenPipeError, OSError):
            pass
        last_poll = time.perf_counter()
        while True:
            try:
                rc = self.proc.wait(timeout=WAIT_S)
                break
            except subprocess.TimeoutExpired:
                _request_stop(self.workdir)
                if self.poll is not None and time.perf_counter() - last_poll >= self.poll_interval:
                    last_poll = time.perf_counter()
                    self.poll()
                if self.timeout is not None and time.perf_counter() - self.t0 > self.timeout:
                    self.kill()
                    raise LammpsError(
                        f"LAMMPS ran longer than {self.timeout:g} s and was stopped; log: {self.log}", self.log
                    ) from None
        self._out.close()
        if self._transcript is not None:
            self._transcript.close()
        if self.poll is not None:
            self.poll()
        if rc == STOPPED_STATUS:
            raise LammpsStopped()
        if rc != 0:
            raise _failure(rc, self.log, self.screen)
        return time.perf_counter() - self.t0

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        for f in (self._out, self._transcript):
            if f is not None and not f.closed:
                f.close()
