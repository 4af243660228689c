"""Funnel results as a powder lab reports them: the flow time in s/50 g (ASTM B213 Hall, ASTM B964
Carney; ISO 4490).

The standards time the discharge of a 50.0 g test portion. From a simulated discharge the flow
time is the portion's mass over the steady mass flow rate Q (kg/s) of the regime analysis
(:mod:`hopperflow.analysis.regime`),

    t_50 = M / Q,   σ_t = M σ_Q / Q²   (M = 0.050 kg; first-order error propagation),

so it does not depend on how much powder the simulation filled in, only on the steady rate; Q is
the real mass rate (a coarse-grained sphere carries the mass of the α³ real ones it stands for).
It is given only for the funnels (``hopper.shape`` = ``hall`` or ``carney``); it is null when the
run has no steady rate: regime ``clogged`` (the funnel does not flow: the lab's "no flow") or
``decaying`` (no plateau to time; the reason says so).
"""

from __future__ import annotations

import math
from typing import Any

from ..model.vessels.funnel import FUNNEL_SAMPLE_KG

FUNNELS = {"hall": "Hall (ASTM B213)", "carney": "Carney (ASTM B964)"}


def flow_time_per_50g(q_kg_s: float | None, q_err_kg_s: float | None) -> tuple[float | None, float | None]:
    """(t_50, σ_t) in s for the steady rate Q ± σ_Q (kg/s); (None, None) without a positive finite Q."""
    if q_kg_s is None or not math.isfinite(q_kg_s) or q_kg_s <= 0.0:
        return None, None
    t = FUNNEL_SAMPLE_KG / q_kg_s
    err = None
    if q_err_kg_s is not None and math.isfinite(q_err_kg_s):
        err = FUNNEL_SAMPLE_KG * q_err_kg_s / q_kg_s**2
    return t, err


def funnel_fields(shape: str | None, regime: str | None, q_kg_s, q_err_kg_s) -> dict[str, Any]:
    """The keys a funnel run adds to summary.json and to its analysis.json entry (none for another
    vessel): ``funnel`` (the device), ``flow_time_s_per_50g`` and ``flow_time_s_per_50g_err`` (s;
    null unless the regime is steady) and, when null, ``flow_time_note`` saying why."""
    if shape not in FUNNELS:
        return {}
    t, err = flow_time_per_50g(q_kg_s, q_err_kg_s) if regime == "steady" else (None, None)
    out: dict[str, Any] = {"funnel": FUNNELS[shape], "flow_time_s_per_50g": t, "flow_time_s_per_50g_err": err}
    if t is None:
        out["flow_time_note"] = (
            "no flow: the funnel clogged"
            if regime == "clogged"
            else f"no steady mass rate (regime {regime}): the flow time is not defined"
        )
    return out


def summary_funnel_fields(scenario, summary: dict) -> dict[str, Any]:
    """:func:`funnel_fields` for a run's summary (the scenario's vessel, the summary's regime and steady rate)."""
    return funnel_fields(
        scenario.hopper.shape,
        summary.get("regime"),
        summary.get("steady_flow_rate_kg_s"),
        summary.get("steady_flow_rate_err_kg_s"),
    )
