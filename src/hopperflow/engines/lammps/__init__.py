"""The LAMMPS engine: scenario → LAMMPS deck, run on the PyPI build (1 or N MPI ranks) or a
site's own ``lmp``, and the results read back into hopperflow's EngineOutput (docs/lammps.md)."""

from .engine import read_run_dir, run, write_deck
from .runner import LammpsError, find_lammps, preload_mpi
from .snapshots import collect_snapshots


def unavailable(scenario) -> str | None:
    """Why this scenario cannot run here (no LAMMPS executable, no mpiexec for engine.ranks),
    or None: asked by the runner before the run directory is written."""
    try:
        find_lammps(scenario.engine.ranks, scenario.engine.lammps_command)
    except LammpsError as err:
        return str(err)
    return None


def versions() -> dict:
    """For versions.json: the installed LAMMPS Python package's version (a site ``lmp`` given
    with engine.command reports its own in log.lammps)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return {"lammps": version("lammps")}
    except PackageNotFoundError:
        return {"lammps": None}


__all__ = [
    "run",
    "write_deck",
    "read_run_dir",
    "collect_snapshots",
    "LammpsError",
    "find_lammps",
    "preload_mpi",
    "versions",
    "unavailable",
]
