"""The GPU engine's protocol: the native driver (fill, release, discharge, checkpoints, time
series, snapshots) run with :class:`~.simulation.GpuSimulation` in place of the native
Simulation; no protocol code of its own (info["engine"] = "gpu", info["device"])."""

from __future__ import annotations

from pathlib import Path

from ...io.particles import ParticleSet
from ...model.setup import SetupOrScenario
from ..base import EngineOutput
from ..native import driver as native_driver
from .simulation import GpuSimulation


def run(
    scenario: SetupOrScenario, out_dir: str | Path | None, *, bed: ParticleSet | None = None, progress=None
) -> EngineOutput:
    return native_driver.run(scenario, out_dir, bed=bed, progress=progress, simulation=GpuSimulation)
