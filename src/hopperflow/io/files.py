"""Small file helpers shared by every writer: atomic writes, JSON-ready values, the time-series
table (``timeseries.csv``). One implementation each."""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np


def atomic_write(path: str | Path, write: Callable[[Path], None], *, suffix: str = ".tmp") -> None:
    """``write(tmp)`` then rename ``tmp`` onto ``path``: readers never see a half-written file.
    ``suffix`` is appended to the name for the temporary (``.tmp.npz`` keeps numpy's extension)."""
    path = Path(path)
    tmp = path.with_name(path.name + suffix)
    try:
        write(tmp)
        tmp.replace(path)
    except OSError as err:
        tmp.unlink(missing_ok=True)  # no stale temporary (a full disk, say)
        if err.filename is None:  # a failed write() names no file: name the one being written
            err.filename = str(path)
        raise


def atomic_write_text(path: str | Path, text: str, *, fsync: bool = False) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "w") as fh:
            fh.write(text)
            if fsync:
                fh.flush()
                os.fsync(fh.fileno())

    atomic_write(path, write)


def json_safe(x):
    """A JSON-ready copy: numpy scalars → Python, non-finite floats → None, keys → str."""
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.ndarray):
        return json_safe(x.tolist())
    return x


def write_json(path: str | Path, obj, *, fsync: bool = False) -> None:
    """``obj`` (made JSON-safe) as indented JSON, atomically."""
    atomic_write_text(path, json.dumps(json_safe(obj), indent=2) + "\n", fsync=fsync)


REQUIRED_TIMESERIES = ("time_s", "discharged_mass_kg", "particles_in_hopper")


def timeseries_problem(path: Path) -> str | None:
    """None when every row of a time-series CSV has the header's number of numeric fields."""
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as err:
        return f"{path}: {getattr(err, 'strerror', None) or err}"
    lines = text.split("\n")
    if not text.endswith("\n"):
        return f"{path} is truncated (line {len(lines)} is cut off)"
    header = lines[0].split(",")
    for i, ln in enumerate(lines[1:-1], start=2):
        parts = ln.split(",")
        if len(parts) != len(header):
            return f"{path}, line {i}: {len(parts)} fields, the header has {len(header)} (the file is damaged)"
        try:
            [float(x) for x in parts]
        except ValueError:
            return f"{path}, line {i}: a field is not a number (the file is damaged)"
    return None


def read_timeseries(
    path: str | Path, *, required=REQUIRED_TIMESERIES, error=ValueError, advice: str = ""
) -> dict[str, np.ndarray]:
    """timeseries.csv (or fill_timeseries.csv) → {column: array} for every column of its header;
    ``error`` (a ValueError subclass) names the file and the missing column, or the damaged line
    (:func:`timeseries_problem`; ``advice`` is appended to that message)."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: no such file")
    with path.open() as fh:
        header = fh.readline().strip().split(",")
    for col in required:
        if col not in header:
            raise error(f"{path}, line 1: missing column '{col}'")
    problem = timeseries_problem(path)
    if problem:
        raise error(f"{problem}; {advice}" if advice else problem)
    has_rows = any(ln.strip() for ln in path.read_text().splitlines()[1:])
    data = np.genfromtxt(path, delimiter=",", skip_header=1, ndmin=2) if has_rows else np.zeros((0, 0))
    if data.size == 0:
        data = np.zeros((0, len(header)))
    return {c: data[:, i].astype(float) for i, c in enumerate(header)}


def write_timeseries(path: str | Path, arrays: dict[str, np.ndarray], columns=None) -> None:
    """{column: array} → CSV (csv module dialect) with a header line, values in %.10g
    (``columns``: their order, default the arrays' own)."""
    cols = list(columns) if columns is not None else list(arrays)
    n = len(arrays.get(cols[0], [])) if cols else 0
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for i in range(n):
            w.writerow([f"{arrays[c][i]:.10g}" for c in cols])
