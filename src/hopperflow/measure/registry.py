"""The measurement registry: what a time-series row holds, by name (SI units).

Each :class:`Measurement` has a name (the column of ``timeseries.csv``), a unit, and how each
backend computes it: ``native(sim)`` on a :class:`hopperflow.engines.native.simulation.Simulation`
between reports, and ``lammps`` for the LAMMPS deck. The built-in columns are
:data:`hopperflow.engines.base.TIMESERIES_COLUMNS` (the file format); a registered measurement adds
a column after them. ``flow_rate_kg_s`` is derived from the discharged mass by
:class:`hopperflow.measure.bed.TimeSeries`; ``max_overlap_ratio`` is supplied by the sampler (it is
taken, and reset, before the health check).

The LAMMPS side of a registered (non-built-in) ``sampled`` measurement:

* ``lammps``: a LAMMPS **equal-style variable formula** — the right-hand side of
  ``variable m_NAME equal FORMULA`` — evaluated on every row of the deck's ``fix print``
  (fill and discharge time series). It may use LAMMPS's thermo keywords and group/region
  functions (``atoms``, ``mass(all)``, ``count(all,above)``), the deck's own names (region
  ``above`` = z ≥ z_exit; computes ``ket``, ``ker``; variables ``v_ke``, ``v_nin``, ``v_nall``)
  and whatever ``lammps_setup`` defines (``c_ID``, ``v_NAME``).
* ``lammps_setup``: LAMMPS commands written once, after the deck's own measurement definitions
  and before the fill (``compute …``, atom-style ``variable …``); give their IDs a prefix of
  the measurement's own to avoid clashes with the deck's.

:func:`lammps_measurements` lists them (in registration order: the columns' order); the deck
names the variable ``m_NAME`` and appends ``${m_NAME}`` and NAME to ``fix print``'s row and
title, and :func:`hopperflow.engines.lammps.engine.read_timeseries` reads the column back by the
name in that title. A measurement with ``lammps = None`` is not computed by LAMMPS: the LAMMPS
engine leaves its column out. The built-in columns' ``lammps`` strings are documentation only
(the deck writes them itself, :mod:`hopperflow.engines.lammps.deck`).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

# Columns of timeseries.csv, in order (SI units; time 0 = opening of the outlet).
TIMESERIES_COLUMNS = (
    "time_s",
    "discharged_mass_kg",
    "flow_rate_kg_s",
    "particles_in_hopper",
    "kinetic_energy_J",
    "max_overlap_ratio",
)


@dataclass(frozen=True)
class Measurement:
    name: str
    unit: str
    description: str
    native: Callable | None = None  # sim -> float
    lammps: str | None = None  # LAMMPS equal-style formula (built-ins: documentation; see above)
    kind: str = "sampled"  # "time" | "sampled" | "derived" | "supplied"
    lammps_setup: tuple[str, ...] = ()  # LAMMPS commands the formula needs (compute, variable …)


MEASUREMENTS: dict[str, Measurement] = {}


def register_measurement(m: Measurement) -> Measurement:
    MEASUREMENTS[m.name] = m
    return m


def unregister_measurement(name: str) -> None:
    if name in TIMESERIES_COLUMNS:
        raise ValueError(f"{name!r} is a built-in column of timeseries.csv")
    MEASUREMENTS.pop(name, None)


def timeseries_columns() -> tuple[str, ...]:
    """The built-in columns, then the registered extra ones (the plugins' included)."""
    from ..model.plugins import load_plugins

    load_plugins()
    return TIMESERIES_COLUMNS + tuple(n for n in MEASUREMENTS if n not in TIMESERIES_COLUMNS)


_LAMMPS_NAME = re.compile(r"[A-Za-z0-9_]+")


def lammps_measurements() -> tuple[Measurement, ...]:
    """The registered extra (non-built-in) ``sampled`` measurements that LAMMPS computes (a
    ``lammps`` formula), in registration order; raises ValueError for a name LAMMPS cannot use
    as a variable name (letters, digits, underscores)."""
    out = []
    for m in MEASUREMENTS.values():
        if m.name in TIMESERIES_COLUMNS or m.kind != "sampled" or m.lammps is None:
            continue
        if not _LAMMPS_NAME.fullmatch(m.name):
            raise ValueError(f"measurement name {m.name!r}: a LAMMPS column needs letters, digits and underscores only")
        if not m.lammps.strip() or "\n" in m.lammps:
            raise ValueError(f"measurement {m.name!r}: lammps = {m.lammps!r} is not a one-line LAMMPS formula")
        out.append(m)
    return tuple(out)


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
