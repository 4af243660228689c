"""Run-directory machinery shared by ``run``, ``study`` and ``analyze`` (docs/INTERFACES.md):
the writer's lock, the scenario fingerprint and its diff, atomic writes, safe names, readable
checks of the files a finished run leaves, signal handling and one-line error messages.

A run directory holds one run. Its ``fingerprint.json`` is the resolved scenario less the
settings that cannot change the record (``engine.threads``, ``output.checkpoint_interval``,
``name``) plus a digest of the starting bed; a rerun whose fingerprint differs is refused with
the fields that differ, unless ``--fresh``. The writer holds an OS lock (``fcntl.flock``) on
``.lock`` in the directory, released by the OS when the process ends however it ends.
"""

from __future__ import annotations

import copy
import errno
import hashlib
import json
import os
import re
import shutil
import signal
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ..model.names import SAFE_NAME, _short, check_name  # noqa: F401  (re-exported)
from .files import atomic_write_text as _atomic_write_text
from .files import timeseries_problem  # noqa: F401  (re-exported)

LOCK_FILE = ".lock"
FINGERPRINT_FILE = "fingerprint.json"
# settings that do not change what a run records (they may differ between a run and its resume)
VOLATILE = (("name",), ("engine", "threads"), ("output", "checkpoint_interval"))
# files that mark a directory as a run directory (for --fresh)
RUN_MARKERS = ("scenario.toml", FINGERPRINT_FILE, "checkpoint.npz", "summary.json", "summary_failed.json")


class RunDirError(Exception):
    """A run or study directory that cannot be used as asked; exit status ``code``."""

    def __init__(self, msg: str, code: int = 2):
        super().__init__(msg)
        self.code = code


class CorruptFileError(RunDirError):
    """A file of ours that cannot be read back: names the file and what to do."""


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived; the run saved a checkpoint at a sample boundary."""


# --------------------------------------------------------------------------- names


# --------------------------------------------------------------------------- writes


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename (never half a file)."""
    _atomic_write_text(path, text, fsync=True)


def os_error_line(err: OSError) -> str:
    """One line for a filesystem fault: the path and the OS's own words."""
    path = err.filename if err.filename is not None else ""
    if err.filename2:
        path = f"{path} -> {err.filename2}"
    what = err.strerror or str(err)
    hint = ""
    if err.errno in (errno.ENOSPC, errno.EDQUOT):
        hint = "; free some space and rerun the same command to resume"
    elif err.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        hint = "; choose a writable --out"
    elif err.errno in (errno.EEXIST, errno.ENOTDIR):
        hint = "; --out must name a directory (or a path that does not exist yet)"
    return f"{path}: {what}{hint}" if path else f"{what}{hint}"


# --------------------------------------------------------------------------- lock


class DirLock:
    """Exclusive OS lock on ``<dir>/.lock`` (holds the writer's PID). ``acquire`` refuses at once
    with the holder's PID when another process holds it; the OS releases it when the process
    dies, so a stale lock file never blocks a rerun."""

    def __init__(self, directory: Path, what: str = "run directory"):
        self.directory = Path(directory)
        self.what = what
        self._fd: int | None = None

    def acquire(self) -> DirLock:
        import fcntl

        path = self.directory / LOCK_FILE
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                pid = os.pread(fd, 32, 0).decode().strip() or "?"
            finally:
                os.close(fd)
            raise RunDirError(
                f"{self.directory}: this {self.what} is in use by process {pid}; wait for it to end "
                "or use another --out"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor releases the flock
            self._fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


def lock_holder(directory: Path) -> int | None:
    """The PID of the process holding ``directory``'s lock (:class:`DirLock`), or None when no
    process holds it (no lock file, or a stale one whose holder died). Never takes the lock."""
    import fcntl

    path = Path(directory) / LOCK_FILE
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            text = os.pread(fd, 32, 0).decode(errors="replace").strip()
            return int(text) if text.isdigit() else -1
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


# --------------------------------------------------------------------------- fingerprint


def fingerprint(scenario_dict: dict, bed_digest: str | None = None) -> dict:
    """What identifies a run: the resolved scenario less :data:`VOLATILE`, and the bed's digest."""
    d = copy.deepcopy(scenario_dict)
    for path in VOLATILE:
        node = d
        for p in path[:-1]:
            node = node.get(p, {})
        if isinstance(node, dict):
            node.pop(path[-1], None)
    return {"scenario": d, "bed": bed_digest}


def bed_digest(bed) -> str | None:
    """sha256 of a starting bed's positions, velocities, spins, diameters and densities."""
    if bed is None:
        return None
    import numpy as np

    h = hashlib.sha256()
    for a in (bed.positions, bed.velocities, bed.omegas, bed.diameters, bed.densities):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()


def diff_fields(a: Any, b: Any, prefix: str = "") -> list[str]:
    """Dotted names of the fields that differ between two nested dicts."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            out += diff_fields(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    return [] if a == b else [prefix.rstrip(".") or "(all)"]


def _describe(path: str, fp: dict) -> str:
    node: Any = fp
    for p in path.split("."):
        node = node.get(p) if isinstance(node, dict) else None
    return "unset" if node is None else json.dumps(node)


def stored_fingerprint(out_dir: Path) -> dict | None:
    """The fingerprint a directory was written with (``fingerprint.json``, or for a directory of
    an older version its ``scenario.toml``); None for a directory that holds no run."""
    fpath = out_dir / FINGERPRINT_FILE
    if fpath.exists():
        try:
            fp = json.loads(fpath.read_text())
            if not isinstance(fp, dict) or "scenario" not in fp:
                raise ValueError("no 'scenario' entry")
            return fp
        except (ValueError, UnicodeDecodeError) as err:
            raise CorruptFileError(
                f"{fpath} is unreadable ({err}), so the run in {out_dir} cannot be checked against this "
                f"scenario; if it is a run of this scenario, remove {fpath.name} and rerun (the run's "
                "scenario.toml is then compared instead); otherwise use another --out"
            ) from None
    spath = out_dir / "scenario.toml"
    if spath.exists() and any((out_dir / f).exists() for f in ("summary.json", "checkpoint.npz")):
        import tomllib

        try:
            return fingerprint(tomllib.loads(spath.read_text()), "unknown")
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
            raise CorruptFileError(
                f"{spath} is unreadable ({err}), so the run in {out_dir} cannot be checked against this "
                "scenario; use another --out, or --fresh to replace that run"
            ) from None
    return None


def check_fingerprint(out_dir: Path, new: dict) -> None:
    """Refuse (exit 2) a directory written with another fingerprint, naming what differs."""
    old = stored_fingerprint(out_dir)
    if old is None:
        return
    if old.get("bed") == "unknown":  # written by an older version: the bed was not recorded
        old = {**old, "bed": new.get("bed")}
    fields = diff_fields(old.get("scenario"), new.get("scenario"))
    if old.get("bed") != new.get("bed"):
        fields.append("bed")
    if not fields:
        return
    shown = ", ".join(
        f"{f} ({_describe(f, old['scenario'])} there, {_describe(f, new['scenario'])} now)"
        if f != "bed"
        else "the starting bed (--from)"
        for f in fields[:6]
    ) + (f" and {len(fields) - 6} more" if len(fields) > 6 else "")
    raise RunDirError(
        f"{out_dir} holds a run of a different scenario: {shown}; use another --out, or --fresh to replace that run"
    )


# --------------------------------------------------------------------------- the directory's record

RECORD_FILE = ".hopperflow.json"
# what a run writes, in its directory, before and while its engine runs: listed in the record
# before they are written, so that a run killed at any moment (kill -9 included) has them listed
RUN_WRITES = (
    "scenario.toml",
    FINGERPRINT_FILE,
    "versions.json",
    "timestep.json",
    "walls.stl",
    "walls.stl.error.txt",
    "progress.json",
    "checkpoint.npz",
    "checkpoint.npz.tmp.npz",
    "snapshots",
    "lammps",
    "error.txt",
)
# every file a run of an older version (one without a record) can have written: what --fresh may
# remove from such a directory (anything else is named and the --fresh refused)
LEGACY_RUN_FILES = RUN_WRITES + (
    "summary.json",
    "summary_failed.json",
    "timeseries.csv",
    "fill_timeseries.csv",
    "bed.npz",
    "bed.dump",
    "bed.vtu",
    "particles_final.dump",
    "particles_final.vtu",
    "movie.gif",
    "movie.gif.error.txt",
    "flow_rate.png",
    "flow_rate.png.error.txt",
    "analysis.json",
    "report.html",
    "report.md",
    "report_analysis.json",
    "report_files",
    "deck",
)
KINDS = ("run", "study")
_TMP = re.compile(r"^\.?(?P<name>.+?)(\.\d+)?\.tmp(\.npz)?$")


def _our_temporary(name: str, ours: set[str]) -> bool:
    """A temporary left by an atomic write of one of ``ours`` (``summary.json.tmp``,
    ``.progress.json.<pid>.tmp``, ``checkpoint.npz.tmp.npz``)."""
    m = _TMP.match(name)
    return m is not None and m.group("name") in ours


def read_record(directory: Path) -> dict | None:
    """The directory's record ``.hopperflow.json``: {"kind": "run" | "study", "files": [names the
    run or study wrote]}; None when there is none (a new directory, or one of an older version).
    A damaged record raises :class:`CorruptFileError`."""
    path = Path(directory) / RECORD_FILE
    try:
        text = path.read_text()
    except FileNotFoundError:
        return None
    except OSError as err:
        raise CorruptFileError(f"{path}: {err.strerror}") from None
    try:
        rec = json.loads(text)
        if not isinstance(rec, dict) or rec.get("kind") not in KINDS or not isinstance(rec.get("files"), list):
            raise ValueError("expected {'kind': 'run' or 'study', 'files': [...]}")
    except (ValueError, UnicodeDecodeError) as err:
        raise CorruptFileError(
            f"{path} is unreadable ({err}); it records whether the directory holds a run or a study and "
            "which files it wrote: restore it, or use another --out"
        ) from None
    return rec


def _legacy_kind(directory: Path) -> str | None:
    """The kind of a directory written before records existed, from its marker files."""
    d = Path(directory)
    if (d / "manifest.json").exists() or (d / "study.toml").exists():
        return "study"
    if any((d / m).exists() for m in RUN_MARKERS):
        return "run"
    return None


def dir_kind(directory: Path) -> str | None:
    """ "run", "study" or None (neither): the kind recorded when the directory was made, or for a
    directory of an older version the kind its files show. Raises CorruptFileError for a damaged
    record."""
    rec = read_record(directory)
    return rec["kind"] if rec is not None else _legacy_kind(directory)


def _write_record(directory: Path, rec: dict) -> None:
    atomic_write_text(Path(directory) / RECORD_FILE, json.dumps(rec, indent=2) + "\n")


def claim_dir(directory: Path, kind: str) -> None:
    """Make ``directory`` a ``kind`` ("run" or "study") directory, or check it is one: a directory
    of the other kind is refused (RunDirError, exit 2) before anything is written. The kind is
    recorded in ``.hopperflow.json`` when the directory is first used."""
    directory = Path(directory)
    have = dir_kind(directory)
    if have is not None and have != kind:
        other = "hopperflow run" if have == "run" else "hopperflow study"
        raise RunDirError(
            f"{directory} is a {have} directory (written by {other}); a {kind} cannot be written into it: "
            f"use another --out"
        )
    if read_record(directory) is None:
        # a run of an older version: the names a run writes are its files (a study lists none)
        files = [p.name for p in directory.iterdir() if p.name in LEGACY_RUN_FILES] if have == "run" else []
        _write_record(directory, {"kind": kind, "files": sorted(files)})


def note_files(directory: Path, names, *, prune: bool = False) -> None:
    """Add ``names`` (entries of ``directory``, files or folders) to the record's list of what the
    run wrote (the list ``--fresh`` removes); ``prune``: and drop the listed names that are not
    there (at the end of a run: what was listed in advance and not written). A directory without
    a record is left alone."""
    rec = read_record(directory)
    if rec is None:
        return
    new = sorted(set(rec["files"]) | {str(n) for n in names})
    if prune:
        here = entries(directory)
        new = [n for n in new if n in here]
    if new != rec["files"]:
        _write_record(directory, {**rec, "files": new})


def entries(directory: Path) -> set[str]:
    """The names in ``directory`` (not the lock nor the record)."""
    return {p.name for p in Path(directory).iterdir() if p.name not in (LOCK_FILE, RECORD_FILE)}


def clear_run_dir(out_dir: Path) -> None:
    """``--fresh``: remove exactly the files the previous run wrote, as its record
    (``.hopperflow.json``) lists them (for a directory of an older version, without a record: the
    files a run writes, :data:`LEGACY_RUN_FILES`). Anything else in the directory (a user's
    notes, a study, another tool's folder) is named and the ``--fresh`` refused (RunDirError, exit
    2) before anything is removed. A study directory is refused too."""
    out_dir = Path(out_dir)
    here = entries(out_dir)
    if not here:
        return
    rec = read_record(out_dir)
    kind = rec["kind"] if rec is not None else _legacy_kind(out_dir)
    if kind == "study":
        raise RunDirError(f"{out_dir} is a study directory; --fresh removes only a previous run: use another --out")
    if kind is None:
        raise RunDirError(
            f"{out_dir} is not a run directory (it has no scenario.toml, summary.json or "
            "checkpoint.npz); --fresh removes only a previous run; use another --out"
        )
    ours = set(rec["files"]) if rec is not None else set(LEGACY_RUN_FILES)
    foreign = sorted(n for n in here if n not in ours and not _our_temporary(n, ours | set(LEGACY_RUN_FILES)))
    if foreign:
        shown = ", ".join(foreign[:8]) + (f" and {len(foreign) - 8} more" if len(foreign) > 8 else "")
        raise RunDirError(
            f"{out_dir} holds files the run did not write: {shown}; --fresh removes only the run's own files "
            "and removed nothing: move those elsewhere, or use another --out"
        )
    for n in sorted(here):
        p = out_dir / n
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink(missing_ok=True)
    _write_record(out_dir, {"kind": "run", "files": []})


# --------------------------------------------------------------------------- finished runs


def summary_problem(out_dir: Path) -> str | None:
    """None when ``summary.json`` and ``timeseries.csv`` read back whole, else what is wrong."""
    spath = out_dir / "summary.json"
    try:
        sm = json.loads(spath.read_text())
        if not isinstance(sm, dict) or "regime" not in sm:
            return f"{spath} is incomplete (no 'regime' entry)"
    except (ValueError, UnicodeDecodeError) as err:
        return f"{spath} is unreadable ({err})"
    except OSError as err:
        return f"{spath}: {err.strerror}"
    return timeseries_problem(out_dir / "timeseries.csv")


def finished(out_dir: Path) -> bool:
    """A run directory whose summary and time series read back whole."""
    return (out_dir / "summary.json").exists() and summary_problem(out_dir) is None


# --------------------------------------------------------------------------- signals

_state = {"flag": False, "polled": 0}


def interrupted() -> bool:
    """True once SIGINT or SIGTERM has arrived inside :func:`interrupt_guard`."""
    return bool(_state["flag"])


@contextmanager
def polling():
    """Mark a loop that checks :func:`interrupted` between steps (a signal then only sets the
    flag, so no exception is raised inside compiled code)."""
    _state["polled"] += 1
    try:
        yield
    finally:
        _state["polled"] -= 1


@contextmanager
def interrupt_guard():
    """SIGINT and SIGTERM become :class:`Interrupted`: at once where nothing polls, or at the next
    sample boundary inside :func:`polling` (a second signal does not wait)."""

    def handler(signum, frame):
        first = not _state["flag"]
        _state["flag"] = True
        if not (_state["polled"] and first):
            raise Interrupted()

    old = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, handler)
    except ValueError:  # not the main thread: leave the signals alone
        pass
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
        _state["flag"] = False
