"""Native-engine speed on a settled bed discharging (issue: ≥ 20 000 particles).

Measures particle-steps per second = particles × steps / wall second over the first
``--steps`` steps after the outlet opens, for each contact law, on all cores.

    python benchmarks/bench_native.py                # makes (once) and reuses the bed
    python benchmarks/bench_native.py --steps 3000 --threads 2

The bed: the paper-mini hopper widened to R_max = 1.5 m with 24 000 spheres of d = 0.1 m
(D/d = 10), filled by the native engine and cached in benchmarks/.cache/bed24k.npz.
Compile time is excluded (a warm-up of a few steps runs first).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numba
import numpy as np

from hopperflow.io.particles import load_bed

try:  # the tree under test may predate hopperflow.workflows.api (benchmarks/ab_native.py runs old trees)
    from hopperflow.workflows.api import run_scenario
except ImportError:
    from hopperflow.workflows.runner import run_scenario  # type: ignore[no-redef]
from hopperflow.model.scenario import load_scenario

HERE = Path(__file__).resolve().parent
CACHE = HERE / ".cache"
BED_OVERRIDES = [
    "hopper.cylinder_radius=1.5",
    "hopper.cone_height=1.3333333333333333",
    "hopper.cylinder_height=4.5",
    "particles.count=24000",
    "protocol.fill_time=3.0",
    "name='bench-bed'",
]


def make_bed() -> Path:
    bed = CACHE / "bed24k.npz"
    if bed.exists():
        return bed
    CACHE.mkdir(exist_ok=True)
    s = load_scenario("paper-mini", BED_OVERRIDES + ["protocol.run_time=0.05"])
    res = run_scenario(s, CACHE / "bed-run", resume=False)
    (CACHE / "bed-run" / "bed.npz").replace(bed)
    print(f"bed: {res.summary['particles_in_bed']} particles, h = {res.summary['bed_height_m']:.3g} m")
    return bed


def measure(law: str, steps: int, threads: int | None) -> dict:
    from hopperflow.engines.native.simulation import Simulation

    s = load_scenario("paper-mini", BED_OVERRIDES + [f"contact.law='{law}'"])
    sim = Simulation(s, threads=threads)
    sim.add_particles(load_bed(make_bed()))
    sim.wallset.set_cap(False)
    sim.full_rebuild()
    sim.advance(5)  # compile / warm up
    n0, r0 = sim.n, sim.rebuilds
    ps0 = sim.particle_steps
    t0 = time.perf_counter()
    done = 0
    while done < steps:
        k = min(600, steps - done)
        sim.advance(k)
        sim.full_rebuild()  # what the driver does at every sample (0.05 s)
        done += k
    el = time.perf_counter() - t0
    return {
        "law": law,
        "particles": n0,
        "steps": steps,
        "wall_s": el,
        "particle_steps_per_s": (sim.particle_steps - ps0) / el,
        "neighbor_rebuilds": sim.rebuilds - r0,
        "threads": sim.nchunk,
        "timestep_s": sim.dt,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    a = ap.parse_args()
    rows = [measure(law, a.steps, a.threads) for law in ("hertz_history", "hertz_mindlin")]
    machine = {
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "numba": numba.__version__,
        "numpy": np.__version__,
    }
    for r in rows:
        print(
            f"{r['law']:<14} N = {r['particles']:6d}  {r['steps']} steps  {r['wall_s']:.2f} s  "
            f"{r['particle_steps_per_s']:.3g} particle-steps/s  ({r['threads']} threads, "
            f"{r['neighbor_rebuilds']} list rebuilds)"
        )
    if a.json:
        a.json.write_text(json.dumps({"machine": machine, "results": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
