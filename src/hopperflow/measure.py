"""Measurements shared by every engine (SPEC §5): the time series recorder, the bed height and
the packing fraction of a settled bed. SI units."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .engine.base import TIMESERIES_COLUMNS
from .geometry import volume_below
from .io.particles import ParticleSet
from .scenario import Hopper


class TimeSeries:
    """Rows of the time series, one value per column by name (the columns of
    :func:`hopperflow.measurements.timeseries_columns` when the series is made); the flow rate is
    derived: (discharged mass − previous) / (time − previous time)."""

    def __init__(self, columns: tuple[str, ...] | None = None):
        from .measurements import timeseries_columns

        self.columns = tuple(columns) if columns is not None else timeseries_columns()
        self.rows: list[tuple[float, ...]] = []

    def add(self, time_s: float, discharged_mass_kg: float, particles_in_hopper: int,
            kinetic_energy_J: float, max_overlap_ratio: float, **more: float) -> None:
        self.add_values(time_s, dict(discharged_mass_kg=discharged_mass_kg,
                                     particles_in_hopper=float(particles_in_hopper),
                                     kinetic_energy_J=kinetic_energy_J, max_overlap_ratio=max_overlap_ratio,
                                     **more))

    def add_values(self, time_s: float, values: dict[str, float]) -> None:
        """One row at ``time_s`` from values by column name (missing ones: NaN)."""
        m = values["discharged_mass_kg"]
        if self.rows:
            t0, m0 = self.rows[-1][0], self.rows[-1][1]
            q = (m - m0) / (time_s - t0) if time_s > t0 else 0.0
        else:
            q = 0.0
        v = dict(values, time_s=time_s, flow_rate_kg_s=q)
        self.rows.append(tuple(float(v.get(c, math.nan)) for c in self.columns))

    def arrays(self) -> dict[str, np.ndarray]:
        a = np.array(self.rows, dtype=float).reshape(-1, len(self.columns))
        return {name: a[:, k].copy() for k, name in enumerate(self.columns)}

    # checkpoints keep the columns by name
    def to_checkpoint(self, key: str) -> dict[str, np.ndarray]:
        return {key: np.array(self.rows, float).reshape(-1, len(self.columns)),
                f"{key}_columns": np.array(self.columns)}

    def load_checkpoint(self, z, key: str) -> None:
        rows = np.asarray(z[key], float)
        cols = [str(c) for c in z[f"{key}_columns"]] if f"{key}_columns" in z else list(TIMESERIES_COLUMNS)
        idx = [cols.index(c) if c in cols else -1 for c in self.columns]
        self.rows = [tuple(float(r[i]) if i >= 0 else math.nan for i in idx) for r in rows]


@dataclass
class BedMeasurement:
    """Free-surface height of a settled bed and its packing fraction.

    bed_height_m: above the cone–cylinder junction z = 0 (SPEC §5.4; negative when the bed stays
    in the cone); bed_height_above_outlet_m: above the pipe exit z_exit;
    bed_height_above_orifice_m: above the cone's lower end (where D is defined);
    packing_fraction: solid volume / hopper volume between z_exit + d and the surface − 2d.
    """

    bed_height_m: float
    bed_height_above_outlet_m: float
    bed_height_above_orifice_m: float
    packing_fraction: float
    surface_z_m: float

    def to_dict(self) -> dict:
        return asdict(self)


def measure_bed(p: ParticleSet, h: Hopper, n_rings: int | None = None) -> BedMeasurement:
    """Free surface = area-weighted mean, over equal-area cells of the cross-section (rings split
    into sectors), of the highest sphere top in each cell; cells with no sphere are skipped."""
    if len(p) == 0:
        return BedMeasurement(math.nan, math.nan, math.nan, math.nan, math.nan)
    x, y, z = p.positions.T
    r = 0.5 * p.diameters
    top = z + r
    dmean = float(np.mean(p.diameters))
    rho = np.hypot(x, y)
    # the surface lies in the cylinder for deep beds; use the cylinder cross-section, cells
    # about 3 diameters wide, each of equal area
    R = h.cylinder_radius
    if n_rings is None:
        n_rings = max(1, int(R / (3 * dmean)))
    ring = np.minimum((rho / R) ** 2 * n_rings, n_rings - 1).astype(int)
    nsec = max(1, int(round(2 * math.pi * R / (3 * dmean) / math.sqrt(n_rings))))
    sec = ((np.arctan2(y, x) + math.pi) / (2 * math.pi) * nsec).astype(int) % nsec
    cell = ring * nsec + sec
    highest = np.full(n_rings * nsec, -np.inf)
    np.maximum.at(highest, cell, top)
    filled = np.isfinite(highest)
    surface = float(np.mean(highest[filled]))
    # the bed may end inside the cone, where outer cells are empty: use the global top then
    if surface < 0.0:
        surface = float(np.percentile(top, 99.0))
    lo = h.z_exit + dmean
    hi = surface - 2.0 * dmean
    if hi > lo:
        sel = (z >= lo) & (z < hi)
        solid = float(np.sum(np.pi / 6.0 * p.diameters[sel] ** 3))
        phi = solid / (volume_below(h, hi) - volume_below(h, lo))
    else:
        phi = math.nan
    return BedMeasurement(surface, surface - h.z_exit, surface + h.cone_height, phi, surface)
