"""The Python API: run a scenario and get its data back, in memory.

    import hopperflow as hf
    s = hf.load_scenario("quick", ["particles.count=400"])
    r = hf.run(s)                      # writes nothing
    r.timeseries["flow_rate_kg_s"], r.bed, r.summary["regime"]
    r = hf.run(s, out_dir="runs/q")    # also writes the standard run directory

This is the layer above the core: it supplies the regime classifier (analysis) and the
flow-rate figure (plotting) to :mod:`hopperflow.workflows.runner`, which the core never imports.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..engines.base import EngineOutput
from ..io.particles import ParticleSet, load_bed
from ..model.scenario import Scenario, load_scenario  # noqa: F401  (re-exported: hf.load_scenario)


@dataclass
class RunOutput:
    """One run's data: the discharge time series (columns of ``timeseries.csv``, SI units), the
    fill's, the settled bed at the opening, the particles left at the end, the summary (the
    content of ``summary.json``, with ``regime``) and the run directory (None: nothing written)."""

    timeseries: dict[str, np.ndarray]
    bed: ParticleSet
    final: ParticleSet | None
    summary: dict
    fill_timeseries: dict[str, np.ndarray] = field(default_factory=dict)
    out_dir: Path | None = None

    @property
    def regime(self) -> str:
        return self.summary["regime"]


def _hooks():
    from ..analysis.regime import classify_discharge
    from ..present.plots import plot_flow_rate

    def figure(timeseries, path, *, summary=None, title=""):
        """The flow-rate figure. The field figures of a run with ``[output] fields`` are drawn by
        ``hopperflow analyze RUN`` and the report (:func:`hopperflow.present.plot_fields.plot_run_fields`,
        ~1.5 s: a fixed cost that outweighed the fields' own on short runs, docs/benchmarks.md)."""
        return plot_flow_rate(timeseries, path, summary=summary, title=title)

    return classify_discharge, figure


def run_scenario(s: Scenario, out_dir: str | Path, **kw):
    """:func:`hopperflow.workflows.runner.run_scenario` with this layer's regime classifier and figure
    (what the CLI and the studies call)."""
    from . import runner

    classify, figure = _hooks()
    return runner.run_scenario(s, out_dir, classify=classify, figure=figure, **kw)


def run(
    scenario: Scenario | str,
    out_dir: str | Path | None = None,
    *,
    bed: ParticleSet | str | Path | None = None,
    progress=None,
    resume: bool = True,
) -> RunOutput:
    """Run ``scenario`` (a Scenario, or a preset name / TOML path) with the engine it names.

    Without ``out_dir`` nothing is written anywhere (the native engine keeps no checkpoint; the
    LAMMPS engine works in a temporary directory that is removed). With ``out_dir`` the standard
    run directory is written (and resumed / returned at once if finished, as
    :func:`hopperflow.workflows.runner.run_scenario`)."""
    from . import runner
    from .checks import check_scenario_type, check_start

    s = load_scenario(scenario) if isinstance(scenario, (str, Path)) else scenario
    check_scenario_type(s)
    classify, figure = _hooks()
    if out_dir is not None:
        res = runner.run_scenario(
            s, out_dir, from_bed=bed, progress=progress, resume=resume, classify=classify, figure=figure
        )
        done = res.output
        if done is None:  # a finished run: read its data back
            d = Path(out_dir)
            fill = d / "fill_timeseries.csv"
            return RunOutput(
                runner.read_timeseries(d / "timeseries.csv"),
                load_bed(d / "bed.npz"),
                None,
                res.summary,
                runner.read_timeseries(fill) if fill.exists() else {},
                d,
            )
        return RunOutput(done.timeseries, done.bed, done.final, res.summary, done.fill_timeseries, Path(out_dir))
    # the same checks as with a directory (and as the CLI and a study's cases): hopperflow.workflows.checks
    start = check_start(s, bed)
    bed, setup = start.bed, start.setup  # the scenario resolved once, for the engine
    engine = runner._engine_module(s.engine.name)
    runner._engine_ready(s, engine)
    if s.engine.name == "native":
        out: EngineOutput = engine.run(setup, None, bed=bed, progress=progress)
    else:
        with tempfile.TemporaryDirectory(prefix="hopperflow-") as tmp:
            out = engine.run(setup, Path(tmp), bed=bed, progress=progress)
    summary = runner.summarize(setup, out, classify)
    return RunOutput(out.timeseries, out.bed, out.final, summary, out.fill_timeseries, None)
