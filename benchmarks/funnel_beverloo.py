"""A funnel run against Beverloo's law with the bulk density (docs/powders.md, "Validation").

    Q_B = C ρ_b √g (D − k d)^(5/2),   C = 0.58, k = 1.5 (the issue's values)

with ρ_b = φ ρ the settled bed's measured bulk density (summary.json ``packing_fraction`` ×
``density_kg_m3``), D the orifice and d the *simulated* number-mean diameter of the bed (a
coarse-grained run's spheres: the law is applied to the system that was simulated). It prints the
run's steady Q ± σ, Q_B, their ratio, and the flow times in s/50 g; and, for reference, Q_B of
the real powder (d / α), which the coarse-grained run does not claim to reproduce.

    PYTHONPATH=src python benchmarks/funnel_beverloo.py runs/hall
"""

from __future__ import annotations

import argparse
import json
import math
import tomllib
from pathlib import Path

from hopperflow.analysis.beverloo import beverloo_flow_rate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--C", type=float, default=0.58)
    ap.add_argument("--k", type=float, default=1.5)
    a = ap.parse_args()
    sm = json.loads((a.run_dir / "summary.json").read_text())
    scen = tomllib.loads((a.run_dir / "scenario.toml").read_text())
    D, d, rho, phi = sm["outlet_diameter_m"], sm["particle_diameter_m"], sm["density_kg_m3"], sm["packing_fraction"]
    alpha = sm.get("coarse_grain") or scen.get("particles", {}).get("coarse_grain") or 1.0
    rho_b = phi * rho
    q, err = sm.get("steady_flow_rate_kg_s"), sm.get("steady_flow_rate_err_kg_s")
    qb = float(beverloo_flow_rate(D, d, rho_b, a.C, a.k))
    qb_real = float(beverloo_flow_rate(D, d / alpha, rho_b, a.C, a.k))
    print(f"run: {a.run_dir}  shape {scen.get('hopper', {}).get('shape')}  regime {sm['regime']}")
    print(f"D = {D * 1e3:.4g} mm, simulated d = {d * 1e6:.4g} um (alpha = {alpha:g}), D/d = {D / d:.3g}")
    print(f"phi = {phi:.4g}, rho_b = {rho_b:.4g} kg/m^3")
    if q is None:
        print("no steady flow rate: nothing to compare")
        return
    print(f"Q_sim = {q:.4g} +- {err:.2g} kg/s  (t50 = {0.05 / q:.4g} +- {0.05 * err / q**2:.2g} s/50 g)")
    print(f"Q_Beverloo(C = {a.C:g}, k = {a.k:g}, simulated d) = {qb:.4g} kg/s  (t50 = {0.05 / qb:.4g} s/50 g)")
    rel = q / qb - 1.0
    print(f"Q_sim / Q_Beverloo = {q / qb:.4f}  ({100 * rel:+.1f} %, +- {100 * err / qb:.1f} % from sigma_Q)")
    print(
        f"reference, the real powder (d / alpha = {d / alpha * 1e6:.4g} um): Q_Beverloo = {qb_real:.4g} kg/s "
        f"(t50 = {0.05 / qb_real:.4g} s/50 g)"
    )
    if not math.isfinite(rel):
        raise SystemExit(1)


if __name__ == "__main__":
    main()
