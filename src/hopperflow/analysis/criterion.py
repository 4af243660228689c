"""The bed-height criterion for Beverloo flow (the paper's §Results; SPEC §5.4, §6).

Per case, from the settled bed at the opening:

- h: height of the bed's free surface above the cone–cylinder junction z = 0 (m) — the paper's
  reference (SPEC §5.4); negative when the bed ends inside the cone;
- N_layers = h / d (particle layers), Π_h = h / D, Π_p = φ h / D with the measured packing
  fraction φ (the paper's dimensionless pressure parameter, P ~ ρ_b g h).

The paper proposes Beverloo (steady) flow for Π_h > 2, equivalently N_layers > 20 at D/d = 10,
or Π_p > 1.2 at φ ≈ 0.6. :func:`bed_height_criterion` predicts 'steady' above the threshold and
'decaying' below and says, per case, whether the observed regime agrees (a clog is neither:
the criterion is silent on clogging, ``agrees`` is None).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from .records import case_fields
from .stats import finite_or_none

THRESHOLDS = {"pi_h": 2.0, "n_layers": 20.0, "pi_p": 1.2}


@dataclass
class CriterionRow:
    label: str
    diameter_ratio: float
    bed_height_m: float | None
    n_layers: float | None
    pi_h: float | None
    pi_p: float | None
    predicted: str | None
    observed: str | None
    agrees: bool | None
    # the outlet pressure over the discharge / its Janssen saturation value (analysis/saturation.py)
    outlet_pressure_fraction: float | None = None


@dataclass
class CriterionResult:
    quantity: str
    threshold: float
    rows: list[CriterionRow] = field(default_factory=list)

    @property
    def n_agree(self) -> int:
        return sum(1 for r in self.rows if r.agrees)

    @property
    def n_tested(self) -> int:
        return sum(1 for r in self.rows if r.agrees is not None)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["n_agree"], d["n_tested"] = self.n_agree, self.n_tested
        for r in d["rows"]:
            for k, v in r.items():
                if isinstance(v, float):
                    r[k] = finite_or_none(v)
        return d


def bed_numbers(bed_height_m, outlet_diameter_m, particle_diameter_m, packing_fraction):
    """(N_layers, Π_h, Π_p) = (h/d, h/D, φh/D); None where an input is missing."""
    if bed_height_m is None:
        return None, None, None
    h = float(bed_height_m)
    n_layers = h / particle_diameter_m if particle_diameter_m else None
    pi_h = h / outlet_diameter_m
    pi_p = packing_fraction * h / outlet_diameter_m if packing_fraction else None
    return n_layers, pi_h, pi_p


def bed_height_criterion(cases, *, quantity: str = "pi_h", threshold: float | None = None) -> CriterionResult:
    """Apply the criterion to case records (:class:`~hopperflow.analysis.records.CaseRecord`
    objects, or dicts as in analysis.json with label, regime, bed_height_m, outlet_diameter_m,
    particle_diameter_m, packing_fraction). ``quantity``: 'pi_h' (default,
    threshold 2), 'n_layers' (20) or 'pi_p' (1.2)."""
    if quantity not in THRESHOLDS:
        raise ValueError(f"criterion quantity {quantity!r}; allowed: {', '.join(THRESHOLDS)}")
    thr = THRESHOLDS[quantity] if threshold is None else float(threshold)
    out = CriterionResult(quantity, thr)
    for c in map(case_fields, cases):
        D, d = c["outlet_diameter_m"], c["particle_diameter_m"]
        nl, ph, pp = bed_numbers(c.get("bed_height_m"), D, d, c.get("packing_fraction"))
        value = {"pi_h": ph, "n_layers": nl, "pi_p": pp}[quantity]
        predicted = None if value is None else ("steady" if value > thr else "decaying")
        obs = c.get("regime")
        agrees = None if predicted is None or obs not in ("steady", "decaying") else predicted == obs
        out.rows.append(
            CriterionRow(
                c.get("label", "?"),
                D / d,
                c.get("bed_height_m"),
                nl,
                ph,
                pp,
                predicted,
                obs,
                agrees,
                c.get("outlet_pressure_fraction"),
            )
        )
    return out
