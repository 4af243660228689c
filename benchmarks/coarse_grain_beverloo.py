"""Coarse-graining against Beverloo: the same dry hopper and the same mass of the same real powder
at several α (particles.coarse_grain), steady Q compared with the shift Beverloo's
(D − k α d)^{5/2} predicts relative to the smallest α (docs/physics.md, "Coarse-graining").

    NUMBA_NUM_THREADS=1 PYTHONPATH=src python benchmarks/coarse_grain_beverloo.py \
        --ratio 14 --alphas 2 1.5 1 --out /tmp/cg_bench

``--ratio`` is D / d_real; each α runs ``--count`` / α³ spheres (the same mass), in the quick
preset's hopper (D = 0.7 m) unless ``--set`` overrides it. Prints one line per α and a JSON
summary; too slow for a unit test (the α = 1 case has α_max³ times the spheres).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

K_BEVERLOO = 1.5


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ratio", type=float, default=14.0, help="D / d_real")
    ap.add_argument("--alphas", type=float, nargs="+", default=[2.0, 1.5, 1.0])
    ap.add_argument("--count", type=int, default=24000, help="spheres at alpha = 1 (count / alpha^3 at alpha)")
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--out", default="/tmp/cg_bench")
    ap.add_argument("--set", action="append", default=[], help="extra section.field=value overrides")
    a = ap.parse_args()

    import hopperflow as hf
    from hopperflow.model.scenario import load_scenario

    base = load_scenario("quick", a.set)
    D = base.hopper.outlet_diameter
    d = D / a.ratio
    rows = []
    for alpha in a.alphas:
        n = max(1, round(a.count / alpha**3))
        s = load_scenario(
            "quick",
            [
                *a.set,
                f"particles.diameter={d!r}",
                f"particles.coarse_grain={alpha!r}",
                f"particles.count={n}",
                f"protocol.seed={a.seed}",
                "engine.threads=1",
                "output.vtk=false",
                "output.lammps_dump=false",
            ],
        )
        out = Path(a.out) / f"alpha{alpha:g}"
        t0 = time.time()
        hf.run(s, out_dir=out)
        sm = json.loads((out / "summary.json").read_text())
        row = {
            "alpha": alpha,
            "D_over_alpha_d": D / (alpha * d),
            "particles_simulated": sm.get("particles_simulated"),
            "particles_real": sm.get("particles_real"),
            "regime": sm.get("regime"),
            "Q_kg_s": sm.get("steady_flow_rate_kg_s"),
            "Q_err_kg_s": sm.get("steady_flow_rate_err_kg_s"),
            "bed_mass_kg": sm.get("bed_mass_kg"),
            "wall_s": time.time() - t0,
        }
        rows.append(row)
        print(json.dumps(row), flush=True)
    ref = min(rows, key=lambda r: r["alpha"])
    for r in rows:
        pred = ((D - K_BEVERLOO * r["alpha"] * d) / (D - K_BEVERLOO * ref["alpha"] * d)) ** 2.5
        r["beverloo_predicted_ratio"] = pred
        if r["Q_kg_s"] and ref["Q_kg_s"]:
            r["measured_ratio"] = r["Q_kg_s"] / ref["Q_kg_s"]
            r["measured_over_predicted"] = r["measured_ratio"] / pred
    print(json.dumps({"D_m": D, "d_real_m": d, "k": K_BEVERLOO, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
