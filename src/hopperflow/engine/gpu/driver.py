"""The GPU engine's protocol: the native driver's (fill, release, discharge, checkpoints, time
series, snapshots) with a :class:`~.simulation.GpuSimulation` in place of the native one."""

from __future__ import annotations

from pathlib import Path

from ...io.particles import ParticleSet
from ...scenario import Scenario
from ..base import EngineOutput, SimulationError
from ..native import driver as native_driver
from .simulation import GpuSimulation, device_name


class _GpuRun(native_driver._Run):
    def __init__(self, s: Scenario, out_dir: Path, bed: ParticleSet | None, progress):
        super().__init__(s, out_dir, bed, progress)
        self.sim = GpuSimulation(s)

    def output(self) -> EngineOutput:
        out = super().output()
        out.info["engine"] = "gpu"
        out.info["device"] = device_name()
        return out


def run(scenario: Scenario, out_dir: str | Path, *, bed: ParticleSet | None = None, progress=None) -> EngineOutput:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    r = _GpuRun(scenario, out_dir, bed, progress)
    try:
        return r.run()
    except SimulationError as err:
        err.partial = r.output()
        raise
