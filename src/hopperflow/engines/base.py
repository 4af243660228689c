"""The one engine interface: ``engine.run(scenario, out_dir, ...) -> EngineOutput``.

Every engine (native numba, GPU, LAMMPS) fills the same :class:`EngineOutput`; the runner
(:mod:`hopperflow.workflows.runner`) turns it into the standard run directory, so analysis, studies and
reports never see which engine ran.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..io.particles import ParticleSet
from ..measure.registry import TIMESERIES_COLUMNS  # noqa: F401  (re-exported)

# neighbour skin / largest diameter, for every engine (native lists, the LAMMPS deck's "neighbor")
SKIN_FRACTION = 0.2


class SimulationError(RuntimeError):
    """A run that blew up (NaN, escape through a wall, excessive overlap); message = diagnosis."""

    partial: EngineOutput  # set (not always) to what the run produced before it failed


@dataclass
class EngineOutput:
    """What an engine hands back.

    timeseries: the discharge, one array per TIMESERIES_COLUMNS name (discharged mass counts the
        particles that crossed the pipe exit plane z_exit since the opening).
    fill_timeseries: the same columns during the fill (time < 0), may be empty.
    bed: the settled bed at the opening (before release).
    final: the particles still in the domain at the end.
    info: engine, law, timestep_s, particles_requested, particles_inserted, simulated_time_s,
        wall_time_s, particle_steps, stop_reason, and engine-specific extras.
    """

    timeseries: dict[str, np.ndarray]
    bed: ParticleSet
    final: ParticleSet
    info: dict
    fill_timeseries: dict[str, np.ndarray] = field(default_factory=dict)
