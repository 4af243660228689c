"""Typed case records: one finished run as analysed, and a study case that could not be.

:class:`CaseRecord` is what :func:`hopperflow.analysis.runs.analyze_run` returns; it holds the
run's :class:`~hopperflow.analysis.regime.RegimeResult` typed inside (``discharge``) and becomes
the mapping written into ``analysis.json`` only through :meth:`CaseRecord.to_dict`. The
across-case analyses (:func:`~hopperflow.analysis.beverloo.fit_beverloo`,
:func:`~hopperflow.analysis.criterion.bed_height_criterion`,
:func:`~hopperflow.analysis.experiment.compare_powders`) take CaseRecord objects or the dicts
read back from an ``analysis.json`` (:func:`case_fields` makes them one).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from .regime import RegimeResult


@dataclass
class CaseRecord:
    """One finished run as analysed (SI units: m, kg/m³, kg/s, s).

    ``discharge`` is the regime analysis recomputed from ``timeseries.csv``
    (:func:`~hopperflow.analysis.regime.classify_discharge`); the bed numbers come from
    ``summary.json`` and the study metadata (label, D/d, PSD label, seed) from the manifest.
    :meth:`to_dict` gives the case's entry of ``analysis.json`` (docs/analysis.md): these fields
    in this order, the regime analysis's fields in place of ``discharge``, then the flow rate
    compared across cases and Q*.
    """

    label: str
    run_dir: str
    diameter_ratio: float | None  # D/d (dimensionless)
    psd_label: str | None  # the PSD's label (polydisperse cases), else None
    polydisperse: bool
    seed: int | None
    engine: str | None
    outlet_diameter_m: float | None  # D (m)
    particle_diameter_m: float | None  # d (m; the mean diameter of a PSD)
    density_kg_m3: float | None  # particle density ρ (kg/m³)
    packing_fraction: float | None  # measured bed packing fraction φ
    bulk_density_kg_m3: float | None  # ρ_b = φ ρ (kg/m³)
    particles_requested: int | None
    particles_inserted: int | None
    bed_settled: bool | None
    hopper_full: bool | None
    # "" when the bed at the opening is the requested, settled bed; else why it is not (such a case
    # is left out of the Beverloo fits and the powder predictions)
    fill_problem: str
    bed_height_m: float | None  # h above the cone–cylinder junction (m)
    bed_height_above_outlet_m: float | None  # (m)
    n_layers: float | None  # h / d
    pi_h: float | None  # h / D
    pi_p: float | None  # φ h / D
    wall_time_s: float | None
    simulated_time_s: float | None
    stop_reason: str | None
    psd_mean_diameter_raw_m: float | None  # the PSD's unscaled mean diameter (m)
    discharge: RegimeResult
    q_star: float | None = None  # Q* = Q / (ρ_b √g D^{5/2}) of ``flow_rate_kg_s``
    # the regime summary.json holds when it differs from ``discharge`` (another version or other
    # parameters wrote it): kept, never hidden
    summary_regime: str | None = None
    summary_regime_parameters: dict | None = None
    # p̄_outlet / its Janssen saturation value (runs with [output] fields; analysis/saturation.py)
    outlet_pressure_fraction: float | None = None
    outlet_saturation: dict | None = None
    # the granular Bond numbers F_pull-off / (m g) of a cohesive run (docs/physics.md, contact sub-models; summary.json)
    bond_number_smallest: float | None = None
    bond_number_median: float | None = None
    # hall / carney funnels: the flow time in s/50 g and its error (analysis/funnel.py)
    funnel: dict | None = None

    @property
    def regime(self) -> str:
        """'steady' | 'decaying' | 'clogged' (``discharge.regime``)."""
        return self.discharge.regime

    @property
    def flow_rate_kg_s(self) -> float | None:
        """The flow rate compared across cases (kg/s): steady Q when steady, else the mean rate."""
        return self.discharge.flow_rate_kg_s

    @property
    def steady_flow_rate_kg_s(self) -> float | None:
        return self.discharge.steady_flow_rate_kg_s

    @property
    def steady_flow_rate_err_kg_s(self) -> float | None:
        return self.discharge.steady_flow_rate_err_kg_s

    def to_dict(self) -> dict:
        """The case's entry of ``analysis.json`` (keys, order and values as written)."""
        d: dict[str, Any] = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in _TAIL}
        d.update(self.discharge.to_dict())
        if self.summary_regime is not None:
            d["summary_regime"] = self.summary_regime
            d["summary_regime_parameters"] = self.summary_regime_parameters
        d["flow_rate_kg_s"] = self.flow_rate_kg_s
        d["q_star"] = self.q_star
        if self.outlet_saturation is not None:  # only runs recorded with [output] fields
            d["outlet_pressure_fraction"] = self.outlet_pressure_fraction
            d["outlet_saturation"] = self.outlet_saturation
        if self.bond_number_median is not None:  # cohesive runs only
            d["bond_number_smallest"] = self.bond_number_smallest
            d["bond_number_median"] = self.bond_number_median
        d.update(self.funnel or {})  # funnel runs only
        return d


_TAIL = (
    "discharge",
    "q_star",
    "summary_regime",
    "summary_regime_parameters",
    "outlet_pressure_fraction",
    "outlet_saturation",
    "bond_number_smallest",
    "bond_number_median",
    "funnel",
)


@dataclass
class MissingCase:
    """A study case without a usable run: ``status`` is 'not started', 'interrupted', 'failed',
    'no data: …' or 'unreadable: …'."""

    label: str
    status: str

    def to_dict(self) -> dict:
        return {"label": self.label, "status": self.status}


def case_fields(case: CaseRecord | Mapping[str, Any]) -> Mapping[str, Any]:
    """A case as the mapping of its ``analysis.json`` entry: a :class:`CaseRecord`'s
    :meth:`~CaseRecord.to_dict`, a mapping (a record read back from the file) as it is."""
    if isinstance(case, Mapping):
        return case
    to_dict = getattr(case, "to_dict", None)
    if to_dict is None:
        raise TypeError(f"a case record must be a CaseRecord or a dict, got {type(case).__name__}")
    return to_dict()
