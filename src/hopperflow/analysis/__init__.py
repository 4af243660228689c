"""Analysis: pure functions over time series and case records, returning dataclasses with values
and uncertainties (docs/analysis.md).

- :func:`classify_run` (regime.py): steady / decaying / clogged, steady Q ± block error, peak,
  decay time constant;
- :func:`fit_beverloo` (beverloo.py): Q = C ρ √g (D − k d)^a, fits C, Ck or Cka, particle or bulk
  density, t-based confidence intervals, residuals, excluded cases;
- :func:`bed_height_criterion` (criterion.py): h, N_layers, Π_h, Π_p, threshold, prediction;
- :func:`compare_powders`, :func:`read_measured_flow`, :func:`dimensionless_flow_rate`
  (experiment.py): polydisperse mean ± std over seeds vs measured flow, Q*;
- :func:`analyze`, :class:`StudyAnalysis` (runs.py): the same over run and study directories,
  returning typed results — :class:`Analysis` (kind, options, results), :class:`StudyResults`
  (cases, missing, beverloo, criterion, powders), :class:`CaseRecord` (one run, its
  :class:`RegimeResult` as ``discharge``), :class:`MissingCase`, :class:`FitFailure` — that become
  the content of analysis.json only through their ``to_dict()``.
"""

from .beverloo import (
    BeverlooFit,
    BeverlooOptions,
    FitError,
    FitFailure,
    Parameter,
    beverloo_flow_rate,
    fit_beverloo,
    fit_beverloo_arrays,
)
from .criterion import CriterionResult, CriterionRow, bed_height_criterion
from .experiment import (
    MeasuredFlowError,
    PowderComparison,
    PowderRow,
    compare_powders,
    convert_flow,
    dimensionless_flow_rate,
    read_measured_flow,
)
from .records import CaseRecord, MissingCase
from .regime import RegimeResult, classify_run
from .runs import Analysis, AnalysisError, StudyAnalysis, StudyResults, analyze, analyze_run

__all__ = [
    "Analysis",
    "AnalysisError",
    "StudyAnalysis",
    "StudyResults",
    "analyze",
    "analyze_run",
    "CaseRecord",
    "MissingCase",
    "BeverlooFit",
    "BeverlooOptions",
    "FitError",
    "FitFailure",
    "Parameter",
    "CriterionResult",
    "CriterionRow",
    "PowderComparison",
    "PowderRow",
    "beverloo_flow_rate",
    "fit_beverloo",
    "fit_beverloo_arrays",
    "bed_height_criterion",
    "MeasuredFlowError",
    "compare_powders",
    "convert_flow",
    "dimensionless_flow_rate",
    "read_measured_flow",
    "RegimeResult",
    "classify_run",
]
