"""Measured flow rates, polydisperse aggregation and similarity scaling (docs/spec.md §6).

Measured-flow CSV (``#`` comments allowed): columns ``label, mean, std, unit`` and optionally
``device`` (the measuring device's name: Hall, Carney, any name; one PSD label may carry several
devices, one row each), ``orifice_diameter_m`` and ``bulk_density_kg_m3`` of that device. Two rows
with the same label and device are refused (the file and both lines named). Units: ``kg/s``,
``g/s``, ``g/min``, ``kg/min``, ``kg/h``, or a flow time ``s/<mass>g`` / ``s/<mass>kg`` such as
``s/50g`` (the Hall flowmeter, ASTM B213: the time for 50 g to pass a 2.54 mm orifice). A flow
time t for mass m is the rate Q = m/t with σ_Q = Q σ_t / t (first-order propagation).

Dimensionless flow rate (similarity, docs/spec.md §6): Q* = Q / (ρ_b √g D^{5/2}) with the bulk density
ρ_b = φ ρ (kg/m³). From Beverloo, Q* = C (ρ/ρ_b)(1 − k d/D)^{5/2}, a function of D/d only (and of
the material through C and k), so a scaled simulation at the device's D/d predicts the device:
Q_device = Q* ρ_b,device √g D_device^{5/2}. When the simulated D/d differs from the device's, the
Beverloo ratio [(1 − k/(D/d)_dev) / (1 − k/(D/d)_sim)]^{5/2} corrects it (given k); each
comparison row says which k it used and whether it was fitted (``size_correction``).

hopperflow ships no measurements: ``examples/measured_flow_template.csv`` is a template (the
columns and their units, no rows), and reading it is refused with a message saying to copy it
and add one's own rows. A "measured" series therefore only ever comes from a file the user
supplies, and the report names that file under the figure. :func:`is_shipped_example` tells a
file in hopperflow's examples folder from a user's own.
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..model.table import read_table
from .records import case_fields
from .stats import finite_or_none

G_DEFAULT = 9.81

_RATE_UNITS = {"kg/s": 1.0, "g/s": 1e-3, "g/min": 1e-3 / 60, "kg/min": 1 / 60, "kg/h": 1 / 3600}
_TIME_UNIT = re.compile(r"^s\s*/\s*([0-9.]+)\s*(g|kg)$")


class MeasuredFlowError(ValueError):
    """A measured-flow CSV that cannot be used: names the file, the line and the field."""


@dataclass
class MeasuredFlow:
    label: str
    mean_kg_s: float
    std_kg_s: float
    unit: str
    mean_raw: float
    std_raw: float
    orifice_diameter_m: float | None = None
    bulk_density_kg_m3: float | None = None
    device: str = ""


def is_shipped_example(path: str | Path | None) -> bool:
    """True when ``path`` is one of the example files shipped in ``hopperflow/examples``."""
    if not path:
        return False
    try:
        here = (Path(__file__).resolve().parent.parent / "examples").resolve()
        return Path(path).resolve().parent == here
    except OSError:
        return False


def convert_flow(mean: float, std: float, unit: str) -> tuple[float, float]:
    """(mean, std) in ``unit`` → kg/s. Raises ValueError for an unknown unit."""
    u = unit.strip().lower().replace(" ", "")
    if u in _RATE_UNITS:
        f = _RATE_UNITS[u]
        return mean * f, std * f
    m = _TIME_UNIT.match(u)
    if m:
        mass = float(m.group(1)) * (1e-3 if m.group(2) == "g" else 1.0)
        if not (math.isfinite(mass) and mass > 0):
            raise ValueError(f"unit {unit!r}: the mass of a flow time must be > 0 (e.g. s/50g)")
        if mean <= 0:
            raise ValueError(f"a flow time must be > 0 s, got {mean:g}")
        q = mass / mean
        return q, q * std / mean
    raise ValueError(f"unknown unit {unit!r}; allowed: {', '.join(_RATE_UNITS)}, s/<mass>g, s/<mass>kg")


def read_measured_flow(path: str | Path) -> list[MeasuredFlow]:
    """Read and validate a measured-flow CSV (module docstring). Errors name file, line, field."""
    path = Path(path)
    if not path.is_file():
        raise MeasuredFlowError(f"{path}: measured-flow file not found")
    hline, _, rows = read_table(
        path, ("label", "mean", "std", "unit"), MeasuredFlowError, "a header label,mean,std,unit"
    )
    out = []
    seen: dict[tuple[str, str], int] = {}
    for lineno, rec in rows:
        for col in ("label", "mean", "std", "unit"):
            if not rec.get(col):
                raise MeasuredFlowError(f"{path}, line {lineno}: field '{col}' is empty")
        nums: dict[str, Any] = {}  # float, or None for an empty optional field
        for col in ("mean", "std", "orifice_diameter_m", "bulk_density_kg_m3"):
            raw = rec.get(col)
            if raw in (None, "") and col not in ("mean", "std"):
                nums[col] = None
                continue
            try:
                nums[col] = float(raw)
            except ValueError:
                raise MeasuredFlowError(f"{path}, line {lineno}: field '{col}' = {raw!r} is not a number") from None
            if not math.isfinite(nums[col]) or nums[col] < 0 or (col != "std" and nums[col] == 0):
                raise MeasuredFlowError(f"{path}, line {lineno}: field '{col}' = {raw!r} must be positive")
        device = (rec.get("device") or "").strip()
        key = (rec["label"], device)
        if key in seen:
            dev = f" and device '{device}'" if device else " (no device column value)"
            raise MeasuredFlowError(
                f"{path}, line {lineno}: label '{rec['label']}'{dev} already given on line {seen[key]}; "
                "one row per label and device (add a 'device' column to tell devices apart)"
            )
        seen[key] = lineno
        try:
            q, s = convert_flow(nums["mean"], nums["std"], rec["unit"])
        except ValueError as err:
            raise MeasuredFlowError(f"{path}, line {lineno}: field 'unit': {err}") from None
        out.append(
            MeasuredFlow(
                rec["label"],
                q,
                s,
                rec["unit"],
                nums["mean"],
                nums["std"],
                nums["orifice_diameter_m"],
                nums["bulk_density_kg_m3"],
                device,
            )
        )
    if not out:
        if is_shipped_example(path):
            raise MeasuredFlowError(
                f"{path}: hopperflow's template holds no measurements (columns and units only); copy it, "
                "add your own rows below the header and pass your copy (--measured FILE or measured = FILE)"
            )
        raise MeasuredFlowError(f"{path}: no rows below the header (line {hline})")
    return out


def dimensionless_flow_rate(flow_rate_kg_s, bulk_density_kg_m3, outlet_diameter_m, g: float = G_DEFAULT):
    """Q* = Q / (ρ_b √g D^{5/2}) (dimensionless; docs/spec.md §6)."""
    return np.asarray(flow_rate_kg_s, float) / (
        np.asarray(bulk_density_kg_m3, float) * math.sqrt(g) * np.asarray(outlet_diameter_m, float) ** 2.5
    )


def scale_to_device(
    q_star, bulk_density_kg_m3, orifice_diameter_m, g: float = G_DEFAULT, ratio_sim=None, ratio_device=None, k=None
):
    """Q_device = Q* ρ_b √g D^{5/2} (kg/s), optionally Beverloo-corrected from D/d = ratio_sim to
    ratio_device with shape factor k."""
    q = float(q_star) * bulk_density_kg_m3 * math.sqrt(g) * orifice_diameter_m**2.5
    if k is not None and ratio_sim and ratio_device:
        q *= (max(1 - k / ratio_device, 0.0) / max(1 - k / ratio_sim, 1e-12)) ** 2.5
    return q


@dataclass
class PowderRow:
    """One PSD: simulated Q (mean ± std over seeds, kg/s), Q*, and the measurement if any."""

    label: str
    n_seeds: int
    regimes: list[str | None]
    flow_rate_kg_s: float | None
    flow_rate_std_kg_s: float | None
    q_star: float | None
    q_star_std: float | None
    diameter_ratio: float | None
    measured_kg_s: float | None = None
    measured_std_kg_s: float | None = None
    predicted_device_kg_s: float | None = None
    predicted_device_std_kg_s: float | None = None
    device_diameter_ratio: float | None = None
    note: str = ""
    excluded: list[str] = field(default_factory=list)  # "case: reason" of seeds left out
    device: str = ""  # the measuring device of the measurement compared (the CSV's device column)
    size_correction: str = ""  # the Beverloo D/d correction to the device: its k, fitted or not, factor


@dataclass
class PowderComparison:
    rows: list[PowderRow] = field(default_factory=list)
    measured_file: str | None = None
    compared_in: str = "kg/s"
    shipped_example: bool = False  # the file is in hopperflow's examples folder (none with rows is shipped)

    def to_dict(self) -> dict:
        d = asdict(self)
        for r in d["rows"]:
            for k, v in r.items():
                if isinstance(v, float):
                    r[k] = finite_or_none(v)
        return d


def compare_powders(
    cases,
    measured: list[MeasuredFlow] | None = None,
    *,
    g: float = G_DEFAULT,
    k: float | None = None,
    measured_file: str | None = None,
    k_fitted: bool = False,
) -> PowderComparison:
    """Group polydisperse case records (:class:`~hopperflow.analysis.records.CaseRecord` objects,
    or dicts as in analysis.json with psd_label, regime, flow_rate_kg_s, density_kg_m3,
    packing_fraction, outlet_diameter_m, diameter_ratio) by PSD label; mean ± sample std of Q over
    seeds; Q* with ρ_b = φρ; matched to the measurement of the same label. When the measurement
    gives the device's orifice and bulk density, the simulated Q* is scaled to the device
    (module docstring) and that prediction is what is compared, with the Beverloo size correction
    of shape factor ``k`` (``k_fitted``: it comes from a Ck fit, else it is a fixed value); one
    row per PSD label and measuring device."""
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for c in map(case_fields, cases):
        if c.get("psd_label"):
            groups.setdefault(c["psd_label"], []).append(c)
    meas: dict[str, list[MeasuredFlow]] = {}
    for mf in measured or []:
        meas.setdefault(mf.label, []).append(mf)
    out = PowderComparison(measured_file=measured_file, shipped_example=is_shipped_example(measured_file))
    for label, all_cs in groups.items():
        # a seed whose bed is not the requested, settled bed says nothing about this powder
        excluded = [
            f"{c.get('label', '?')}: fill incomplete: {c['fill_problem']}" for c in all_cs if c.get("fill_problem")
        ]
        cs = [c for c in all_cs if not c.get("fill_problem")]
        if not cs:
            out.rows.append(
                PowderRow(
                    label,
                    0,
                    [],
                    None,
                    None,
                    None,
                    None,
                    all_cs[0].get("diameter_ratio"),
                    note="every seed left out: its bed is not the requested, settled bed",
                    excluded=excluded,
                )
            )
            continue
        qs = np.array([c["flow_rate_kg_s"] for c in cs if c.get("flow_rate_kg_s") is not None], float)
        qstar = np.array(
            [
                dimensionless_flow_rate(
                    c["flow_rate_kg_s"], c["density_kg_m3"] * c["packing_fraction"], c["outlet_diameter_m"], g
                )
                for c in cs
                if c.get("flow_rate_kg_s") is not None and c.get("packing_fraction")
            ],
            float,
        )
        row = PowderRow(
            label,
            len(cs),
            [c.get("regime") for c in cs],
            float(qs.mean()) if len(qs) else None,
            float(qs.std(ddof=1)) if len(qs) > 1 else None,
            float(qstar.mean()) if len(qstar) else None,
            float(qstar.std(ddof=1)) if len(qstar) > 1 else None,
            cs[0].get("diameter_ratio"),
        )
        row.excluded = excluded
        if any(r != "steady" for r in row.regimes):
            row.note = "non-steady seeds use the mean discharge rate between 10 % and 90 % of the mass"
        if excluded:
            row.note = (row.note + "; " if row.note else "") + f"{len(excluded)} seed(s) left out (fill incomplete)"
        for j, m in enumerate(meas.get(label) or [None]):
            r = row if j == 0 else copy.deepcopy(row)
            if m is not None:
                _compare_to(r, m, cs, g, k, k_fitted, out)
            out.rows.append(r)
    extra = sorted(set(meas) - set(groups))
    for label in extra:
        for m in meas[label]:
            out.rows.append(
                PowderRow(
                    label,
                    0,
                    [],
                    None,
                    None,
                    None,
                    None,
                    None,
                    m.mean_kg_s,
                    m.std_kg_s,
                    note="measured only: no simulated PSD with this label",
                    device=m.device,
                )
            )
    return out


def _compare_to(row: PowderRow, m: MeasuredFlow, cs, g: float, k, k_fitted: bool, out: PowderComparison) -> None:
    """Fill ``row`` with measurement ``m`` and, with the device's orifice and bulk density, the
    simulation scaled to the device (Q*, and the Beverloo size correction with k, said)."""
    row.device = m.device
    row.measured_kg_s, row.measured_std_kg_s = m.mean_kg_s, m.std_kg_s
    if m.orifice_diameter_m and m.bulk_density_kg_m3 and row.q_star is not None:
        dmean = cs[0].get("psd_mean_diameter_raw_m")
        row.device_diameter_ratio = m.orifice_diameter_m / dmean if dmean else None
        f = scale_to_device(
            1.0, m.bulk_density_kg_m3, m.orifice_diameter_m, g, row.diameter_ratio, row.device_diameter_ratio, k
        )
        row.predicted_device_kg_s = row.q_star * f
        row.predicted_device_std_kg_s = row.q_star_std * f if row.q_star_std is not None else None
        out.compared_in = "device (scaled by Q*)"
        if k is not None and row.diameter_ratio and row.device_diameter_ratio:
            corr = f / scale_to_device(1.0, m.bulk_density_kg_m3, m.orifice_diameter_m, g)
            row.size_correction = (
                f"Beverloo size correction from D/d = {row.diameter_ratio:.3g} to the device's "
                f"D/d = {row.device_diameter_ratio:.3g} with k = {k:.3g} "
                f"({'fitted by the Ck fit' if k_fitted else 'fixed, not fitted'}): factor {corr:.3g}"
            )
        else:
            row.size_correction = "no size correction (no k or no device D/d)"
