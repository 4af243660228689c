"""A LAMMPS run's snapshot dumps → the run directory's ``snapshots/``, as the native engine writes it.

The deck (deck.py) dumps ``snapshots/fill.<step>.dump`` during the fill (step: since the fill
began; ``ITEM: TIME``: LAMMPS's clock, 0 at the fill's start) and ``snapshots/particles.<step>.dump``
after the opening (``reset_timestep 0``: step and time since the opening). :func:`collect_snapshots`
puts them on the native numbering and clock (engines/native/driver.py ``_maybe_snapshot``): step
counted from the fill's start (a discharge step + the fill's steps), simulated time negative
during the fill (−(fill's length) at its start, 0 at the opening) and from 0 after it; then

* ``output.lammps_dump``: ``snapshots/particles.<step:09d>.dump`` (the LAMMPS text with its
  ``ITEM: TIME`` / ``ITEM: TIMESTEP`` rewritten; the columns are those of
  :func:`hopperflow.io.particles.write_lammps_dump`),
* ``output.vtk``: ``snapshots/particles.<step:09d>.vtu`` and ``particles.pvd``
  (:class:`hopperflow.io.vtk.SnapshotSeries`, LAMMPS's atom ids as ``id``),

and removes LAMMPS's own files. A snapshot at the opening written by both dumps is kept once.
"""

from __future__ import annotations

import re
from pathlib import Path

from ...io.particles import read_lammps_dump
from ...model.setup import SetupOrScenario
from .deck import DISCHARGE_SNAPSHOTS, FILL_SNAPSHOTS, SNAPSHOT_DIR
from .resolved import deck_setup

_NUM = re.compile(r"\.(\d+)\.dump$")


def raw_snapshots(wd: str | Path) -> list[tuple[str, int, Path]]:
    """(phase "fill" or "discharge", LAMMPS step, file) of the deck's snapshot dumps in ``wd``,
    the fill's first, each phase in step order."""
    d = Path(wd) / SNAPSHOT_DIR
    out = []
    for phase, pattern in (("fill", FILL_SNAPSHOTS), ("discharge", DISCHARGE_SNAPSHOTS)):
        found = []
        for p in d.glob(pattern):
            m = _NUM.search(p.name)
            if m:
                found.append((phase, int(m.group(1)), p))
        out += sorted(found, key=lambda e: e[1])
    return out


def _fill_time(wd: Path) -> float:
    """The fill's length (s, LAMMPS time at the opening) from ``inserted.txt``; 0 without one
    (a run from a bed)."""
    try:
        f = (wd / "inserted.txt").read_text().split()
        return float(f[f.index("fill_end_time") + 1])
    except (OSError, ValueError, IndexError):
        return 0.0


def _retimed(text: str, step: int, time: float) -> str:
    """The dump text with its ``ITEM: TIMESTEP`` and ``ITEM: TIME`` values replaced."""
    lines = text.split("\n")
    for i, ln in enumerate(lines[:-1]):
        if ln.strip() == "ITEM: TIMESTEP":
            lines[i + 1] = str(step)
        elif ln.strip() == "ITEM: TIME":
            lines[i + 1] = f"{time:.10g}"
    return "\n".join(lines)


def collect_snapshots(
    s: SetupOrScenario, wd: str | Path, out_dir: str | Path, *, dt: float | None = None, fill_time: float | None = None
) -> int:
    """Move the snapshot dumps of the LAMMPS directory ``wd`` into ``out_dir/snapshots`` (see the
    module docstring); returns the number of snapshots. ``dt`` (s; default the scenario's
    time step) and ``fill_time`` (the fill's length, s; default from ``wd/inserted.txt``) place
    them on the native clock. Also for a cluster run of a ``--deck-only`` deck:
    ``collect_snapshots(scenario, deck_dir, run_dir)``. An earlier series in ``out_dir/snapshots``
    is replaced."""
    wd, out_dir = Path(wd), Path(out_dir)
    raw = raw_snapshots(wd)
    if not raw:
        return 0
    if dt is None:
        dt = deck_setup(s).dt
    if fill_time is None:
        fill_time = _fill_time(wd)
    from ...io.vtk import PVD_NAME, SnapshotSeries

    dest = out_dir / "snapshots"
    if dest.resolve() == (wd / SNAPSHOT_DIR).resolve():
        raise ValueError(f"collect_snapshots: out_dir {out_dir} is the LAMMPS directory {wd}; give a run directory")
    dest.mkdir(parents=True, exist_ok=True)
    for old in [*dest.glob("particles.*.dump"), *dest.glob("particles.*.vtu"), dest / PVD_NAME]:
        old.unlink(missing_ok=True)  # a LAMMPS run starts over: no file of an earlier attempt stays
    series = SnapshotSeries(dest)
    n_fill = int(round(fill_time / dt))  # the fill's steps: the discharge's step 0
    seen: set[int] = set()
    for phase, step, path in raw:
        cum = step if phase == "fill" else n_fill + step
        if cum not in seen:
            seen.add(cum)
            t = (cum - n_fill) * dt  # s: negative during the fill, 0 at the opening
            if s.output.vtk:
                d = read_lammps_dump(path)
                series.add(cum, t, d.particles, d.ids)
            if s.output.lammps_dump:
                (dest / f"particles.{cum:09d}.dump").write_text(_retimed(path.read_text(), cum, t))
        path.unlink()
    try:
        (wd / SNAPSHOT_DIR).rmdir()
    except OSError:
        pass  # something else there: left alone
    return len(seen)
