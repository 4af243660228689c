"""Every check of a scenario, a starting bed and the start state a run begins from, in one place.

Each entry point goes through :func:`check_start` before it writes anything or takes a step:
``hopperflow run`` (cli.py), :func:`hopperflow.workflows.api.run` with and without ``out_dir`` and every
study case (both through :func:`hopperflow.workflows.runner.run_scenario`). It refuses, with a
:class:`~hopperflow.model.scenario.ScenarioError` or a :class:`~hopperflow.io.particles.ParticleFileError`
(both ValueError; exit status 2 on the command line) naming the field or the bed's row:

- a field outside its physical range (:data:`PHYSICAL_RANGES`, docs/ranges.md; also checked
  when the scenario is made, :func:`range_problems`);
- a fixed time step above the stable limit (:func:`hopperflow.model.timestep.choose_timestep`), a time
  step that is not a positive finite number, a discharge shorter than one step, or more than
  :data:`MAX_STEPS` steps in all (fill cap + run time) / Δt;
- a scenario whose fill cannot insert a sphere (:func:`check_fills`);
- a starting bed (``--from``) with a non-finite value, a sphere outside the hopper, a sphere
  as wide as the outlet or wider, or two spheres overlapping by more than
  :data:`MAX_BED_OVERLAP` of the smaller one's diameter (a neighbour search with
  ``scipy.spatial.cKDTree``, O(N log N)); :func:`check_bed`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

# (lowest, highest, unit, zero allowed): the values a real simulation can have. The bounds are
# generous (a micron powder to a 10 m boulder, aerogel to osmium and beyond), and keep every
# derived quantity (masses, Hertz contact times, step counts) a finite double.
from ..model.ranges import (  # noqa: F401  (re-exported)
    MAX_STEPS,
    PHYSICAL_RANGES,
    _describe_range,
    range_problems,
)

MAX_BED_OVERLAP = 0.1  # overlap / smaller diameter of two spheres of a starting bed


@dataclass
class StartState:
    """What a run starts from, checked: the starting bed (None: filled), the time step, and the
    scenario resolved once with that bed (:class:`hopperflow.model.setup.Setup`), which the engines,
    measurements and writers take."""

    bed: Any
    timestep: Any
    setup: Any = None


def check_scenario_type(s) -> None:
    """A clear TypeError for something that is not a Scenario (``hf.run(None)``)."""
    from ..model.scenario import Scenario

    if not isinstance(s, Scenario):
        raise TypeError(
            f"expected a hopperflow Scenario (from hf.load_scenario), a preset name or a TOML path, "
            f"got {type(s).__name__}"
        )


def check_steps(s, ts, filled: bool) -> None:
    """The time step and the step count it implies: a finite Δt > 0, a discharge of at least one
    step, and at most :data:`MAX_STEPS` steps in all (ScenarioError)."""
    from ..model.scenario import ScenarioError

    dt = ts.dt
    if not (math.isfinite(dt) and dt > 0):
        raise ScenarioError(
            f"the time step this scenario implies is {dt!r} s (not a positive finite number): check "
            "particles.diameter, particles.density and material.youngs_modulus"
        )
    p = s.protocol
    if p.run_time < dt:
        raise ScenarioError(
            f"protocol.run_time = {p.run_time:g} s is shorter than one time step ({dt:.3g} s): the "
            "discharge would take no step; give a longer run_time"
        )
    total = ((p.fill_cap if filled else 0.0) + p.run_time) / dt
    if total > MAX_STEPS:
        raise ScenarioError(
            f"this scenario needs {total:.3g} time steps ((fill cap {p.fill_cap if filled else 0:g} s + "
            f"protocol.run_time {p.run_time:g} s) / time step {dt:.3g} s), more than {MAX_STEPS:.0e}: "
            "shorten protocol.run_time / protocol.fill_time, or use larger or softer spheres"
        )


def check_bed(bed, s, source: str = "the bed") -> None:
    """A starting bed: every value finite, every sphere inside the hopper
    (:func:`check_inside`), none as wide as the outlet, and no two overlapping by
    more than :data:`MAX_BED_OVERLAP` of the smaller diameter (cKDTree neighbour search).
    ParticleFileError naming the row(s), 1-based."""
    from scipy.spatial import cKDTree

    from ..io.particles import ParticleFileError

    check_inside(bed, s, source)
    D = s.hopper.outlet_diameter
    big = np.flatnonzero(bed.diameters >= D)
    if big.size:
        i = int(big[np.argmax(bed.diameters[big])])
        raise ParticleFileError(
            f"{source}: {big.size} of {len(bed)} spheres are as wide as the outlet (hopper.outlet_diameter = "
            f"{D:g} m) or wider, e.g. row {i + 1}: diameter {bed.diameters[i]:g} m; nothing could leave the "
            "hopper (a damaged file? a number cut short?)"
        )
    if len(bed) < 2:
        return
    dmax = float(bed.diameters.max())
    pairs = cKDTree(bed.positions).query_pairs(r=dmax, output_type="ndarray")
    if not len(pairs):
        return
    i, j = pairs[:, 0], pairs[:, 1]
    dist = np.linalg.norm(bed.positions[i] - bed.positions[j], axis=1)
    ratio = (0.5 * (bed.diameters[i] + bed.diameters[j]) - dist) / np.minimum(bed.diameters[i], bed.diameters[j])
    bad = np.flatnonzero(ratio > MAX_BED_OVERLAP)
    if bad.size:
        k = int(bad[np.argmax(ratio[bad])])
        a, b = sorted((int(i[k]), int(j[k])))
        raise ParticleFileError(
            f"{source}: {bad.size} pairs of spheres overlap by more than {MAX_BED_OVERLAP:g} of the smaller "
            f"diameter, the worst rows {a + 1} and {b + 1} (centres {dist[k]:.3g} m apart, diameters "
            f"{bed.diameters[a]:g} and {bed.diameters[b]:g} m: overlap {ratio[k]:.3g} d); such a bed "
            "explodes at the first step; separate the spheres (or start from a settled bed.npz)"
        )


def check_start(s, from_bed=None) -> StartState:
    """Every check before a run (module docstring), in order: the scenario (its type, its
    physical ranges), the starting bed when ``from_bed`` is given (a path, or a ParticleSet),
    the time step it implies, the fill (no bed) and the step count. Returns the bed (read), the
    :class:`~hopperflow.model.timestep.TimestepInfo` and the resolved
    :class:`~hopperflow.model.setup.Setup`. Nothing is written."""
    from ..io.particles import ParticleSet, read_particles
    from ..model.scenario import ScenarioError
    from ..model.setup import resolve

    check_scenario_type(s)
    from ..engines.registry import check_engine_name

    check_engine_name(s.engine.name)  # the model knows no engines: the run checks the name
    if problems := range_problems(s):
        raise ScenarioError("\n".join(problems))
    bed = None
    if from_bed is not None:
        if isinstance(from_bed, ParticleSet):
            bed, src = from_bed, "the bed"
        elif isinstance(from_bed, (str, Path)):
            bed, src = read_particles(from_bed, s.particles.density), str(from_bed)
        else:
            raise TypeError(f"bed: expected a ParticleSet or a path, got {type(from_bed).__name__}")
        check_bed(bed, s, src)
    setup = resolve(s, bed)  # the time step first (a refused step raises here), then the rest, once
    if bed is None:
        check_fills(s, setup.particles.max_diameter)
    check_steps(s, setup.timestep, filled=bed is None)
    return StartState(bed, setup.timestep, setup)


def check_fills(s, max_diameter: float | None = None) -> None:
    """Refuse, before any computation, a scenario that cannot put a sphere in the hopper;
    ``max_diameter``: the largest diameter (m) when already resolved, else from ``particles.*``."""
    from ..engines.native.insertion import lattice_spacing
    from ..model.psd import diameter_bounds
    from ..model.scenario import ScenarioError

    if s.protocol.fill_time <= 0:
        raise ScenarioError(
            "protocol.fill_time = 0 s leaves no time to insert spheres: give a fill time > 0 s, or start "
            "from a bed with --from BED"
        )
    dmax = max_diameter if max_diameter is not None else diameter_bounds(s.particles)[1]
    sp = lattice_spacing(dmax, s.protocol.insertion_packing)
    h = s.hopper
    if h.cylinder_radius - 0.5 * sp <= 0 or h.cylinder_height - 0.5 * dmax < sp:
        src = "particles.psd" if s.particles.psd is not None else "particles.diameter"
        raise ScenarioError(
            f"{src}: the largest sphere (d = {dmax:.3g} m, insertion lattice {sp:.3g} m) does not fit in the "
            f"upper cylinder (radius {h.cylinder_radius:g} m, height {h.cylinder_height:g} m): nothing could be "
            "inserted; use smaller spheres (e.g. a smaller particles.psd.gsd or a max_diameter)"
        )


def check_inside(bed, s, source: str = "the bed") -> None:
    """Refuse a starting bed with a sphere that is not finite or lies outside the hopper (its
    centre beyond the wall radius r(z), below the pipe exit or above the cylinder): ValueError
    with the count and the first such row (1-based)."""
    from ..io.particles import ParticleFileError
    from ..model.geometry import profile_points

    if len(bed) == 0:
        raise ParticleFileError(f"{source}: no particles")
    h = s.hopper
    x, y, z = bed.positions.T
    finite = (
        np.isfinite(bed.positions).all(axis=1)
        & np.isfinite(bed.velocities).all(axis=1)
        & np.isfinite(bed.omegas).all(axis=1)
        & np.isfinite(bed.diameters)
        & np.isfinite(bed.densities)
    )
    bad_size = ~finite | ~(bed.diameters > 0) | ~(bed.densities > 0)
    if bad_size.any():
        i = int(np.flatnonzero(bad_size)[0])
        raise ParticleFileError(
            f"{source}: {int(bad_size.sum())} of {len(bed)} spheres have a non-finite value or a diameter or "
            f"density <= 0, e.g. row {i + 1}: x, y, z = {tuple(float(v) for v in bed.positions[i])}, "
            f"diameter {bed.diameters[i]:g} m, density {bed.densities[i]:g} kg/m^3"
        )
    prof = np.array(profile_points(h))
    rw = np.interp(z, prof[:, 1], prof[:, 0])
    tol = 1e-9 * max(h.cylinder_radius, 1.0)
    out = (np.hypot(x, y) > rw + tol) | (z < h.z_exit - tol) | (z > h.cylinder_height + tol)
    if out.any():
        i = int(np.flatnonzero(out)[0])
        raise ParticleFileError(
            f"{source}: {int(out.sum())} of {len(bed)} spheres lie outside the hopper (centre beyond the wall, "
            f"below the pipe exit z = {h.z_exit:g} m or above the cylinder top z = {h.cylinder_height:g} m), "
            f"e.g. row {i + 1}: x, y, z = {tuple(float(v) for v in bed.positions[i])} m; "
            "move the bed into the hopper or change the hopper"
        )
