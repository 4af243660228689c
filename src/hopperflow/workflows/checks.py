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
- a scenario whose fill cannot insert a sphere (:func:`hopperflow.workflows.runner.check_fills`);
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
PHYSICAL_RANGES: dict[str, tuple[float, float, str, bool]] = {
    "hopper.cylinder_radius": (1e-4, 1e3, "m", False),
    "hopper.cylinder_height": (1e-4, 1e4, "m", False),
    "hopper.cone_height": (1e-6, 1e4, "m", True),
    "hopper.outlet_diameter": (1e-5, 1e3, "m", False),
    "hopper.outlet_length": (1e-6, 1e4, "m", True),
    "hopper.box_margin": (1e-7, 1e3, "m", False),
    "particles.count": (1, 1e9, "spheres", False),
    "particles.diameter": (1e-6, 10.0, "m", False),
    "particles.density": (1.0, 1e5, "kg/m^3", False),
    "particles.initial_velocity": (-1e3, 1e3, "m/s (each component)", True),
    "particles.psd.median": (1e-7, 10.0, "m", False),
    "particles.psd.gsd": (1.0, 100.0, "", False),
    "particles.psd.min_diameter": (1e-7, 10.0, "m", False),
    "particles.psd.max_diameter": (1e-7, 10.0, "m", False),
    "particles.psd.scale": (1e-6, 1e6, "", False),
    "material.youngs_modulus": (1e3, 1e13, "Pa", False),
    "material.wall_youngs_modulus": (1e3, 1e13, "Pa", False),
    "material.friction": (0.0, 100.0, "", True),
    "material.wall_friction": (0.0, 100.0, "", True),
    "contact.kn": (1.0, 1e16, "Pa", False),
    "contact.kt": (1.0, 1e16, "Pa", False),
    "contact.gamma_n": (1e-12, 1e16, "1/(m s)", True),
    "contact.gamma_t": (1e-12, 1e16, "1/(m s)", True),
    "protocol.timestep": (1e-12, 1.0, "s", False),
    "protocol.steps_per_contact": (10.0, 1e5, "", False),
    "protocol.fill_time": (1e-6, 1e6, "s", True),
    "protocol.max_fill_time": (1e-6, 1e7, "s", False),
    "protocol.settle_kinetic_energy": (1e-30, 1e12, "J", False),
    "protocol.insertion_interval": (1e-9, 1e6, "s", False),
    "protocol.run_time": (1e-6, 1e6, "s", False),
    "protocol.clog_time": (1e-6, 1e6, "s", False),
    "output.sample_interval": (1e-9, 1e6, "s", False),
    "output.snapshot_interval": (1e-9, 1e6, "s", False),
    "output.checkpoint_interval": (1e-9, 1e7, "wall s", False),
    "engine.threads": (0, 4096, "", True),
    "engine.ranks": (1, 1e6, "", False),
    "output.fields_interval": (1e-09, 1000000.0, "s", False),
    "output.fields_width": (1e-08, 1000.0, "m", False),
    "output.fields_window": (1e-06, 1000000.0, "s", False),
    "output.fields_windows": (0.0, 1000000.0, "s (each end)", True),
    "contact.surface_energy": (1e-09, 10.0, "J/m^2", True),
    "contact.cohesion_energy_density": (0.001, 1000000000000.0, "J/m^3", True),
    "contact.rolling_friction": (1e-09, 10.0, "-", True),
    "contact.rolling_stiffness": (1e-09, 1e16, "N/m", True),
    "contact.rolling_damping": (1e-12, 1e16, "kg/s (sds) or N m s (epsd)", True),
    "contact.twisting_stiffness": (1e-12, 1e16, "N m/rad", True),
    "contact.twisting_damping": (1e-12, 1e16, "N m s/rad", True),
    "contact.twisting_friction": (1e-12, 1000.0, "m", True),
    "material.wall_surface_energy": (1e-09, 10.0, "J/m^2", True),
    "material.wall_cohesion_energy_density": (0.001, 1000000000000.0, "J/m^3", True),
    "material.wall_rolling_friction": (1e-09, 10.0, "-", True),
    "material.wall_rolling_stiffness": (1e-09, 1e16, "N/m", True),
    "material.wall_rolling_damping": (1e-12, 1e16, "kg/s (sds) or N m s (epsd)", True),
    "material.wall_twisting_stiffness": (1e-12, 1e16, "N m/rad", True),
    "material.wall_twisting_damping": (1e-12, 1e16, "N m s/rad", True),
    "material.wall_twisting_friction": (1e-12, 1000.0, "m", True),
    "contact.normal_stiffness": (1e-06, 1e16, "N/m (hooke) or Pa (hertz)", False),
    "contact.normal_damping": (1e-12, 1e16, "kg/s or 1/s or 1/(m s) (per damping model)", True),
    "contact.tangential_stiffness": (1e-06, 1e16, "N/m or Pa", False),
    "contact.tangential_damping_ratio": (1e-09, 1000.0, "-", True),
    "contact.parameters": (-1e30, 1e30, "each plugin parameter (its sub-model checks its own range)", True),
}
MAX_STEPS = 1e10  # (fill cap + run time) / Δt: beyond this a run would not end on any machine
MAX_BED_OVERLAP = 0.1  # overlap / smaller diameter of two spheres of a starting bed


def _describe_range(lo: float, hi: float, unit: str, zero: bool) -> str:
    u = f" {unit}" if unit else ""
    if lo < 0:
        return f"|value| <= {hi:g}{u}"
    return f"{'0 or ' if zero and lo > 0 else ''}{lo:g} to {hi:g}{u}"


def _values(d: Any, path: str):
    node = d
    for p in path.split("."):
        node = getattr(node, p, None)
        if node is None:
            return []
    if isinstance(node, (tuple, list)):
        return [v for v in node if isinstance(v, (int, float))]
    return [node] if isinstance(node, (int, float)) and not isinstance(node, bool) else []


def range_problems(s) -> list[str]:
    """One line per field of scenario ``s`` outside :data:`PHYSICAL_RANGES` (field, value, range)."""
    out = []
    for path, (lo, hi, unit, zero) in PHYSICAL_RANGES.items():
        for v in _values(s, path):
            v = float(v)
            if path == "particles.initial_velocity":
                ok = abs(v) <= hi
            else:
                ok = (zero and v == 0) or lo <= v <= hi
            if not ok:
                out.append(
                    f"{path} = {v:g}: outside the physical range {_describe_range(lo, hi, unit, zero)} (docs/ranges.md)"
                )
    return out


@dataclass
class StartState:
    """What a run starts from, checked: the starting bed (None: filled) and the time step."""

    bed: Any
    timestep: Any


def check_scenario_type(s) -> None:
    """A clear TypeError for something that is not a Scenario (``hf.run(None)``)."""
    from hopperflow.model.scenario import Scenario

    if not isinstance(s, Scenario):
        raise TypeError(
            f"expected a hopperflow Scenario (from hf.load_scenario), a preset name or a TOML path, "
            f"got {type(s).__name__}"
        )


def check_steps(s, ts, filled: bool) -> None:
    """The time step and the step count it implies: a finite Δt > 0, a discharge of at least one
    step, and at most :data:`MAX_STEPS` steps in all (ScenarioError)."""
    from hopperflow.model.scenario import ScenarioError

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
    (:func:`hopperflow.workflows.runner.check_bed`), none as wide as the outlet, and no two overlapping by
    more than :data:`MAX_BED_OVERLAP` of the smaller diameter (cKDTree neighbour search).
    ParticleFileError naming the row(s), 1-based."""
    from scipy.spatial import cKDTree

    from hopperflow.io.particles import ParticleFileError
    from hopperflow.workflows.runner import check_bed as check_inside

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
    the time step it implies, the fill (no bed) and the step count. Returns the bed (read) and
    the :class:`~hopperflow.model.timestep.TimestepInfo`. Nothing is written."""
    from hopperflow.io.particles import ParticleSet, read_particles
    from hopperflow.model.scenario import ScenarioError
    from hopperflow.model.timestep import choose_timestep

    check_scenario_type(s)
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
    ts = choose_timestep(s, bed=bed)
    if bed is None:
        from hopperflow.workflows.runner import check_fills

        check_fills(s)
    check_steps(s, ts, filled=bed is None)
    return StartState(bed, ts)
