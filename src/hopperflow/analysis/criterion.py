"""The bed-height criterion for Beverloo flow (the paper's §Results; docs/spec.md §5.4, §6).

Per case, from the settled bed at the opening:

- h: height of the bed's free surface above the cone–cylinder junction z = 0 (m) — the paper's
  reference (docs/spec.md §5.4), the head of the bed standing in the cylinder;
- N_layers = h / d (particle layers), Π_h = h / D, Π_p = φ h / D with the measured packing
  fraction φ (the paper's dimensionless pressure parameter, P ~ ρ_b g h).

**Every vessel.** The paper's h is the height of the bed in the cylinder above the cone. Where
the bed's surface lies below the junction (a funnel, or a hopper filled only into its cone) that
height does not exist: h < 0 would give Π_h ≤ 0 for any bed, so N_layers, Π_h and Π_p are
None ("not applicable") there, and the criterion row says so with the bed height above the
outlet plane (``bed_height_above_outlet_m``, the pipe exit, where discharge is counted).
Π_h is never negative.

The paper proposes Beverloo (steady) flow for Π_h > 2, equivalently N_layers > 20 at D/d = 10,
or Π_p > 1.2 at φ ≈ 0.6. :func:`bed_height_criterion` predicts 'steady' above the threshold and
'decaying' below and says, per case, whether the observed regime agrees (a clog is neither:
the criterion is silent on clogging, ``agrees`` is None). Cases it cannot judge — polydisperse
cases (not part of the D/d series), cases whose fill is incomplete, cases without a bed height —
are listed in ``excluded`` with the reason, and rows carry a ``note`` when they are not judged.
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
    note: str = ""  # why the row is not judged (not applicable, a clog), "" when it is
    # the outlet pressure over the discharge / its Janssen saturation value (analysis/saturation.py)
    outlet_pressure_fraction: float | None = None


@dataclass
class CriterionResult:
    quantity: str
    threshold: float
    rows: list[CriterionRow] = field(default_factory=list)
    excluded: list[tuple[str, str]] = field(default_factory=list)  # (label, reason): not in rows

    @property
    def n_agree(self) -> int:
        return sum(1 for r in self.rows if r.agrees)

    @property
    def n_tested(self) -> int:
        return sum(1 for r in self.rows if r.agrees is not None)

    def summary(self) -> str:
        """Which cases were judged and why the others were not, in words."""
        judged = [r.label for r in self.rows if r.agrees is not None]
        head = f"{self.n_agree} of {self.n_tested} judged cases agree"
        head += f" ({', '.join(judged)})" if judged else " (no case could be judged)"
        out = [f"{r.label}: {r.note}" for r in self.rows if r.agrees is None and r.note]
        out += [f"{a}: {b}" for a, b in self.excluded]
        return head + ("; not judged: " + "; ".join(out) if out else "")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["n_agree"], d["n_tested"] = self.n_agree, self.n_tested
        d["excluded"] = [{"label": a, "reason": b} for a, b in self.excluded]
        d["summary"] = self.summary()
        for r in d["rows"]:
            for k, v in r.items():
                if isinstance(v, float):
                    r[k] = finite_or_none(v)
        return d


def bed_numbers(bed_height_m, outlet_diameter_m, particle_diameter_m, packing_fraction):
    """(N_layers, Π_h, Π_p) = (h/d, h/D, φh/D), h in m above the cone–cylinder junction; None where
    an input is missing or h < 0 (the bed ends in the cone: not applicable, see the module
    docstring), so that Π_h is never negative."""
    if bed_height_m is None or not float(bed_height_m) >= 0.0:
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
        label = c.get("label", "?")
        if c.get("polydisperse"):
            out.excluded.append((label, "polydisperse cases are left out (not part of the D/d series)"))
            continue
        if c.get("fill_problem"):
            out.excluded.append((label, f"fill incomplete: {c['fill_problem']}"))
            continue
        D, d, h = c["outlet_diameter_m"], c["particle_diameter_m"], c.get("bed_height_m")
        if h is None or D is None or not d:
            out.excluded.append((label, "no bed height, outlet or particle diameter"))
            continue
        n_layers, pi_h, pi_p = bed_numbers(h, D, d, c.get("packing_fraction"))
        value = {"pi_h": pi_h, "n_layers": n_layers, "pi_p": pi_p}[quantity]
        predicted = None if value is None else ("steady" if value > thr else "decaying")
        obs = c.get("regime")
        agrees = None if predicted is None or obs not in ("steady", "decaying") else predicted == obs
        note = ""
        if not float(h) >= 0.0:
            h_out = c.get("bed_height_above_outlet_m")
            where = f", {h_out:.3g} m above the outlet plane" if h_out is not None else ""
            note = (
                f"not applicable: the bed ends in the cone ({-float(h):.3g} m below the cone–cylinder "
                f"junction{where}); the paper's h is the bed height in the cylinder"
            )
        elif value is None:
            note = f"not applicable: no {quantity} (packing fraction missing)"
        elif obs not in ("steady", "decaying"):
            note = f"regime is {obs}: the criterion is silent on clogging"
        out.rows.append(
            CriterionRow(
                label, D / d, h, n_layers, pi_h, pi_p, predicted, obs, agrees, note, c.get("outlet_pressure_fraction")
            )
        )
    return out
