"""Outlet pressure against its Janssen saturation value (docs/fields.md, part 6).

For a run recorded with ``[output] fields = true`` the time series holds ``p_outlet_Pa``, the
mean vertical compressive stress across the outlet plane z = −cone_height
(:func:`hopperflow.measure.fields_run.outlet_pressure`). Its mean over the discharge — the steady
plateau of a steady run, else the rows until the flow ended — is compared with the Janssen
saturation value of a column of the outlet's diameter D (the Beverloo picture: far enough above
the orifice the stress there no longer depends on the bed height):

    p_sat = ρ_b g λ_D,   λ_D = D / (4 μ_w K)                                   (J1 at D)

with μ_w and K from the static bed's Janssen fit in ``summary.json`` (``janssen``: the mobilised
wall friction and the wall stress ratio) when it has one, else μ_w = the input wall friction
and Jaky's K = 1 − sin(atan μ) of the particles' friction μ (``p_sat_source`` says which).
The fraction p̄_outlet / p_sat is reported beside the regime; ``outlet_saturated`` is
p̄ ≥ :data:`SATURATED_ABOVE` × p_sat.
"""

from __future__ import annotations

import math

import numpy as np

SATURATED_ABOVE = 0.8
G = 9.81


def outlet_saturation(ts: dict, summary: dict, scenario: dict, regime) -> dict | None:
    """{p_outlet_mean_Pa, p_sat_Pa, fraction, outlet_saturated, p_sat_source, t_range_s}, or
    None when the time series has no ``p_outlet_Pa`` column (a run without fields). ``ts``:
    columns by name; ``scenario``: the run's scenario.toml as a dict; ``regime``: its
    :class:`~hopperflow.analysis.regime.RegimeResult`."""
    if "p_outlet_Pa" not in ts:
        return None
    t = np.asarray(ts["time_s"], float)
    p = np.asarray(ts["p_outlet_Pa"], float)
    if regime.regime == "steady" and regime.plateau_start_s is not None and regime.plateau_end_s is not None:
        t0, t1 = regime.plateau_start_s, regime.plateau_end_s
    else:
        t0, t1 = 0.0, regime.flow_end_s if regime.flow_end_s is not None else float(t.max(initial=0.0))
    sel = (t > 0.0) & (t >= t0 - 1e-9) & (t <= t1 + 1e-9) & np.isfinite(p)
    if not sel.any():
        return None
    D = summary.get("outlet_diameter_m") or scenario.get("hopper", {}).get("outlet_diameter")
    rho, phi = summary.get("density_kg_m3"), summary.get("packing_fraction")
    if not (D and rho and phi):
        return None
    j = summary.get("janssen") or {}
    mat = scenario.get("material", {})
    if j.get("mu_wall") and j.get("K") and math.isfinite(j["mu_wall"] * j["K"]) and j["mu_wall"] * j["K"] > 0:
        mu_k, source = j["mu_wall"] * j["K"], "static-bed Janssen fit (mobilised mu_wall, K)"
    else:
        mu = float(mat.get("friction", 0.5))
        mu_w = float(mat.get("wall_friction", mu))
        mu_k, source = mu_w * (1.0 - math.sin(math.atan(mu))), "input wall friction, Jaky K = 1 - sin(atan mu)"
    if not mu_k > 0:
        return None
    p_sat = rho * phi * G * D / (4.0 * mu_k)
    mean = float(np.mean(p[sel]))
    return {
        "p_outlet_mean_Pa": mean,
        "p_sat_Pa": p_sat,
        "fraction": mean / p_sat,
        "outlet_saturated": bool(mean >= SATURATED_ABOVE * p_sat),
        "p_sat_source": source,
        "t_range_s": [float(t[sel].min()), float(t[sel].max())],
    }
