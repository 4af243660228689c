"""Measurements shared by every engine (docs/spec.md §5): the time series recorder, the bed height and
the packing fraction of a settled bed. SI units."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..io.particles import ParticleSet
from ..model.geometry import volume_below
from ..model.scenario import Hopper
from .registry import TIMESERIES_COLUMNS


class TimeSeries:
    """Rows of the time series, one value per column by name (the columns of
    :func:`hopperflow.measure.registry.timeseries_columns` when the series is made); the flow rate is
    derived: (discharged mass − previous) / (time − previous time)."""

    def __init__(self, columns: tuple[str, ...] | None = None):
        from .registry import timeseries_columns

        self.columns = tuple(columns) if columns is not None else timeseries_columns()
        self.rows: list[tuple[float, ...]] = []

    def add(
        self,
        time_s: float,
        discharged_mass_kg: float,
        particles_in_hopper: int,
        kinetic_energy_J: float,
        max_overlap_ratio: float,
        **more: float,
    ) -> None:
        self.add_values(
            time_s,
            dict(
                discharged_mass_kg=discharged_mass_kg,
                particles_in_hopper=float(particles_in_hopper),
                kinetic_energy_J=kinetic_energy_J,
                max_overlap_ratio=max_overlap_ratio,
                **more,
            ),
        )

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
        return {
            key: np.array(self.rows, float).reshape(-1, len(self.columns)),
            f"{key}_columns": np.array(self.columns),
        }

    def load_checkpoint(self, z, key: str) -> None:
        rows = np.asarray(z[key], float)
        cols = [str(c) for c in z[f"{key}_columns"]] if f"{key}_columns" in z else list(TIMESERIES_COLUMNS)
        idx = [cols.index(c) if c in cols else -1 for c in self.columns]
        self.rows = [tuple(float(r[i]) if i >= 0 else math.nan for i in idx) for r in rows]


@dataclass
class BedMeasurement:
    """Free-surface height of a settled bed and its packing fraction.

    bed_height_m: above the cone–cylinder junction z = 0 (docs/spec.md §5.4; negative when the bed stays
    in the cone); bed_height_above_outlet_m: above the pipe exit z_exit;
    bed_height_above_orifice_m: above the cone's lower end (where D is defined);
    packing_fraction: solid volume / hopper volume between z_exit + d and the surface − 2d
    (d the largest diameter of a polydisperse bed).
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
    # margins of the measured region: the largest diameter (= d for one size), so that the rough
    # surface of a polydisperse bed (big spheres standing out) stays out of it
    dmax = float(np.max(p.diameters))
    dm = dmean if dmax == float(np.min(p.diameters)) else dmax
    lo = h.z_exit + dm
    hi = surface - 2.0 * dm
    if hi > lo:
        sel = (z >= lo) & (z < hi)
        solid = float(np.sum(np.pi / 6.0 * p.diameters[sel] ** 3))
        volume = volume_below(h, hi) - volume_below(h, lo)
        # a vessel whose outline starts above the hopper fields' z_exit (a plugin's flat silo on
        # z = 0) holds no volume in a measured region below its lowest point: no packing there
        phi = solid / volume if volume > 0.0 else math.nan
    else:
        phi = math.nan
    return BedMeasurement(surface, surface - h.z_exit, surface + h.cone_height, phi, surface)


DEFAULT_SETTLE_FRACTION = 1e-3  # settled: kinetic energy per sphere < this × m̄ g d̄


def settle_threshold(
    settle_kinetic_energy: float | None, masses: np.ndarray, diameters: np.ndarray, g: float = 9.81
) -> float:
    """Kinetic energy per sphere (J) below which a bed counts as settled:
    ``protocol.settle_kinetic_energy`` when given, else 10⁻³ m̄ g d̄ (m̄, d̄ the mean mass and
    diameter: the energy of lifting the mean sphere by a thousandth of its diameter)."""
    if settle_kinetic_energy is not None:
        return float(settle_kinetic_energy)
    if len(masses) == 0:
        return math.inf
    return DEFAULT_SETTLE_FRACTION * float(np.mean(masses)) * g * float(np.mean(diameters))


def fill_may_end(settle_kinetic_energy: float | None, past_nominal: bool, all_in: bool) -> bool:
    """The fill's end rule, before its settle test (docs/physics.md; both engines call it after each
    ``sample_interval`` of the fill): every sphere is in (``all_in``: inserted >= requested, or
    no room for more) and either ``protocol.settle_kinetic_energy`` is given (an explicit
    threshold ends the fill at once) or the nominal ``protocol.fill_time`` has passed
    (``past_nominal``: the default threshold ends only an extended fill). The fill then ends if
    the kinetic energy per sphere is below :func:`settle_threshold`; otherwise it goes on, up to
    ``protocol.fill_cap`` (max_fill_time, default 3 × fill_time)."""
    return bool((settle_kinetic_energy is not None or past_nominal) and all_in)


def kinetic_energy_per_particle(p: ParticleSet) -> float:
    """Mean translational + rotational kinetic energy of the spheres of ``p`` (J); solid
    spheres, I = m d²/10."""
    if len(p) == 0:
        return 0.0
    m = p.masses
    trans = 0.5 * m * np.einsum("ij,ij->i", p.velocities, p.velocities)
    rot = 0.5 * (0.1 * m * p.diameters**2) * np.einsum("ij,ij->i", p.omegas, p.omegas)
    return float(np.sum(trans + rot) / len(p))


def fill_state(
    p: ParticleSet,
    requested: int | None,
    settle_kinetic_energy: float | None,
    g: float = 9.81,
    hopper_full: bool = False,
) -> dict:
    """Whether a bed at the opening is the requested, settled bed (docs/physics.md): counts, its
    kinetic energy per sphere against the settle threshold, and ``fill_problem`` ("" when
    complete, else the reasons; a case with a problem is left out of fits and predictions).
    Fewer spheres than requested is a problem unless ``hopper_full`` (the engine found no room
    for more above a settled bed: the bed is then the hopper filled to the top, as the D/d = 5
    and 8 cases of the paper-mini study at fixed N are)."""
    ke = kinetic_energy_per_particle(p)
    thr = settle_threshold(settle_kinetic_energy, p.masses, p.diameters, g)
    settled = bool(len(p) > 0 and ke < thr)
    problems = []
    n = len(p)
    if requested is not None and n < requested and not hopper_full:
        problems.append(f"{n} of {requested} spheres in the bed")
    if not settled:
        problems.append(f"bed not settled (kinetic energy {ke:.3g} J per sphere >= {thr:.3g} J)")
    return {
        "bed_particles": n,
        "hopper_full": bool(hopper_full),
        "bed_settled": settled,
        "bed_kinetic_energy_per_particle_J": ke,
        "settle_threshold_J": thr,
        "fill_complete": not problems,
        "fill_problem": "; ".join(problems),
    }
