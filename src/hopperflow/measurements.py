"""The measurement registry: what a time-series row holds, by name (SI units).

Each :class:`Measurement` has a name (the column of ``timeseries.csv``), a unit, and how each
backend computes it: ``native(sim)`` on a :class:`hopperflow.engine.native.simulation.Simulation`
between reports, and ``lammps`` (the LAMMPS expression the deck's ``fix print`` uses, or None
when the LAMMPS engine does not provide it: that engine then leaves the column out). The
built-in columns are :data:`hopperflow.engine.base.TIMESERIES_COLUMNS` (the file format); a
registered measurement adds a column after them. ``flow_rate_kg_s`` is derived from the
discharged mass by :class:`hopperflow.measure.TimeSeries`; ``max_overlap_ratio`` is supplied by
the sampler (it is taken, and reset, before the health check).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .engine.base import TIMESERIES_COLUMNS


@dataclass(frozen=True)
class Measurement:
    name: str
    unit: str
    description: str
    native: Callable | None = None  # sim -> float
    lammps: str | None = None  # the deck's expression (documentation of the LAMMPS side)
    kind: str = "sampled"  # "time" | "sampled" | "derived" | "supplied"


MEASUREMENTS: dict[str, Measurement] = {}


def register_measurement(m: Measurement) -> Measurement:
    MEASUREMENTS[m.name] = m
    return m


def unregister_measurement(name: str) -> None:
    if name in TIMESERIES_COLUMNS:
        raise ValueError(f"{name!r} is a built-in column of timeseries.csv")
    MEASUREMENTS.pop(name, None)


def timeseries_columns() -> tuple[str, ...]:
    """The built-in columns, then the registered extra ones."""
    return TIMESERIES_COLUMNS + tuple(n for n in MEASUREMENTS if n not in TIMESERIES_COLUMNS)


def sample_native(sim, **supplied) -> dict[str, float]:
    """Every registered ``sampled`` measurement of ``sim`` (plus the ``supplied`` values)."""
    vals = dict(supplied)
    for m in MEASUREMENTS.values():
        if m.kind == "sampled" and m.native is not None and m.name not in vals:
            vals[m.name] = float(m.native(sim))
    return vals


def _in_hopper(sim) -> float:
    return float(np.count_nonzero(sim.in_hopper()))


for _m in (
    Measurement("time_s", "s", "time since the opening of the outlet (< 0 during the fill)", kind="time"),
    Measurement(
        "discharged_mass_kg",
        "kg",
        "mass that crossed the pipe exit plane z_exit since the opening",
        lambda sim: sim.discharged_mass(),
        "inserted mass − mass(all, above z_exit)",
    ),
    Measurement("flow_rate_kg_s", "kg/s", "discharged mass in the bin ending at this row / bin width", kind="derived"),
    Measurement("particles_in_hopper", "1", "particles above the pipe exit plane", _in_hopper, "count(above)"),
    Measurement(
        "kinetic_energy_J",
        "J",
        "translational + rotational kinetic energy",
        lambda sim: sim.kinetic_energy(),
        "ke + erotate/sphere",
    ),
    Measurement("max_overlap_ratio", "1", "largest overlap / diameter since the previous row", kind="supplied"),
):
    register_measurement(_m)
