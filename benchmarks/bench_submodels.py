"""The cost of composed contact models (docs/physics.md, contact sub-models) on the native engine, in one process: the
same bed advanced alternately by the preset ``hertz_mindlin`` (kernels.py), its decomposition
as sub-models (hertz/material + coeff_restitution + mindlin, kernels_model.py), and that model
plus rolling (sds) and cohesion (sjkr), plus twisting (marshall). Slices alternate so that all
see the same machine. Prints particle-steps/s and the ratios to the preset.

    python benchmarks/bench_submodels.py                  # builds benchmarks/.cache/bed3k.npz once
    python benchmarks/bench_submodels.py --slices 8 --steps 200 --threads 1
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from hopperflow.io.particles import load_bed
from hopperflow.model.scenario import load_scenario

HERE = Path(__file__).resolve().parent
CACHE = HERE / ".cache"
BED_OVERRIDES = ["particles.count=3000", "protocol.fill_time=1.0", "name='bench-bed3k'"]
MODELS = {
    "preset hertz_mindlin": [],
    "composed hertz/material+coeff_restitution+mindlin": ["contact.normal='hertz/material'"],
    "composed + rolling sds + cohesion sjkr": [
        "contact.rolling='sds'",
        "contact.rolling_stiffness=1e5",
        "contact.rolling_friction=0.1",
        "contact.cohesion='sjkr'",
        "contact.cohesion_energy_density=1e3",
    ],
    "composed + rolling sds + cohesion sjkr + twisting marshall": [
        "contact.rolling='sds'",
        "contact.rolling_stiffness=1e5",
        "contact.rolling_friction=0.1",
        "contact.cohesion='sjkr'",
        "contact.cohesion_energy_density=1e3",
        "contact.twisting='marshall'",
    ],
}


def make_bed() -> Path:
    """A settled bed of the quick hopper (3000 spheres), made once."""
    bed = CACHE / "bed3k.npz"
    if bed.exists():
        return bed
    from hopperflow.workflows.api import run_scenario

    CACHE.mkdir(exist_ok=True)
    s = load_scenario("quick", BED_OVERRIDES + ["protocol.run_time=0.02"])
    res = run_scenario(s, CACHE / "bed3k-run")
    (CACHE / "bed3k-run" / "bed.npz").replace(bed)
    print(f"bed: {res.summary['particles_in_bed']} particles")
    return bed


def simulation(overrides: list[str], threads: int):
    from hopperflow.engines.native.simulation import Simulation

    s = load_scenario("quick", BED_OVERRIDES + overrides)
    sim = Simulation(s, threads=threads)
    sim.add_particles(load_bed(make_bed()))
    sim.full_rebuild()  # cap closed: the bed stays packed, all contacts loaded
    t = time.perf_counter()
    sim.advance(5)  # compile / warm up
    return sim, time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=200, help="steps per slice")
    ap.add_argument("--slices", type=int, default=8, help="slices per model")
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    sims, compile_s = {}, {}
    for name, ov in MODELS.items():
        sims[name], compile_s[name] = simulation(ov, a.threads)
    wall = dict.fromkeys(MODELS, 0.0)
    names = list(MODELS)
    for k in range(a.slices):
        for name in names if k % 2 == 0 else names[::-1]:
            t = time.perf_counter()
            sims[name].advance(a.steps)
            wall[name] += time.perf_counter() - t
    base = None
    out = {}
    for name in names:
        n = sims[name].n
        rate = n * a.steps * a.slices / wall[name]
        base = base or rate
        out[name] = {
            "particles": n,
            "particle_steps_per_s": rate,
            "relative_to_preset": rate / base,
            "first_call_s": compile_s[name],
        }
        print(f"{name:60s} {rate:10.4g} particle-steps/s  {rate / base:6.3f}  (first call {compile_s[name]:.1f} s)")
    print(json.dumps({"threads": a.threads, "steps": a.steps, "slices": a.slices, "results": out}))


if __name__ == "__main__":
    main()
