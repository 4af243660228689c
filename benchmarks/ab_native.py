"""Paired before/after speed of two versions of hopperflow, in one process.

Two benchmark runs in separate processes minutes apart differ by more than most code changes on
a shared VM (see docs/benchmarks.md). This script copies the package of two source trees under
other names, loads the benchmark bed (bench_native.py's) into one native Simulation of each, and
times them alternately, ``--slices`` slices of ``--steps`` steps each (the order of the pair
alternates too), so both see the same machine. It prints both speeds, their ratio, and whether
the two trajectories are still bit-identical at the end.

    git worktree add /tmp/before <commit>
    python benchmarks/ab_native.py /tmp/before .            # B = this tree
    python benchmarks/ab_native.py /tmp/before . --law hertz_mindlin --slices 24
"""

from __future__ import annotations

import argparse
import importlib
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_native  # noqa: E402  (the same bed)


def _first(package: str, *modules: str):
    """The first of ``modules`` that the copied ``package`` has (the layout changed over time)."""
    for m in modules:
        try:
            return importlib.import_module(f"{package}.{m}")
        except ModuleNotFoundError as err:
            if err.name != f"{package}.{m}" and not f"{package}.{m}".startswith(str(err.name)):
                raise
    raise ModuleNotFoundError(f"{package}: none of {modules}")


def load_copy(tree: Path, name: str, root: Path, law: str, bed: Path | None = None, overrides=None):
    shutil.copytree(tree / "src" / "hopperflow", root / name, ignore=shutil.ignore_patterns("__pycache__"))
    scenario = _first(name, "model.scenario", "scenario")  # the layered layout, or the flat one before it
    simulation = _first(name, "engines.native.simulation", "engine.native.simulation")
    particles = importlib.import_module(f"{name}.io.particles")
    if overrides is None:
        preset, overrides = "paper-mini", bench_native.BED_OVERRIDES
    else:
        preset, overrides = overrides
    s = scenario.load_scenario(preset, list(overrides) + [f"contact.law='{law}'"])
    sim = simulation.Simulation(s)
    sim.add_particles(particles.load_bed(bed if bed is not None else bench_native.make_bed()))
    sim.wallset.set_cap(False)
    sim.full_rebuild()
    sim.advance(5)  # compile / warm up
    return sim


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("before", type=Path, help="source tree A (has src/hopperflow)")
    ap.add_argument("after", type=Path, help="source tree B")
    ap.add_argument("--law", default="hertz_history")
    ap.add_argument("--steps", type=int, default=100, help="steps per slice")
    ap.add_argument("--slices", type=int, default=16, help="slices per version")
    ap.add_argument(
        "--small-bed",
        action="store_true",
        help="bench_submodels.py's 3000-sphere bed of the quick hopper (made once) instead of the 24k one",
    )
    a = ap.parse_args()
    bed = overrides = None
    if a.small_bed:
        import bench_submodels

        bed, overrides = bench_submodels.make_bed(), ("quick", bench_submodels.BED_OVERRIDES)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        sys.path.insert(0, str(root))
        sims = {
            "A": load_copy(a.before.resolve(), "hf_before", root, a.law, bed, overrides),
            "B": load_copy(a.after.resolve(), "hf_after", root, a.law, bed, overrides),
        }
        wall = {"A": 0.0, "B": 0.0}
        work = {"A": 0, "B": 0}
        for k in range(a.slices):
            for key in ("A", "B") if k % 2 == 0 else ("B", "A"):
                sim = sims[key]
                p0 = sim.particle_steps
                t = time.perf_counter()
                sim.advance(a.steps)
                wall[key] += time.perf_counter() - t
                work[key] += sim.particle_steps - p0
    speed = {key: work[key] / wall[key] for key in wall}
    print(f"A {a.before}: {speed['A']:.3g} particle-steps/s")
    print(f"B {a.after}: {speed['B']:.3g} particle-steps/s")
    print(f"B/A = {speed['B'] / speed['A']:.3f}   ({a.slices} × {a.steps} steps each, {a.law})")
    same = sims["A"].x.shape == sims["B"].x.shape and np.array_equal(sims["A"].x, sims["B"].x)
    print(f"trajectories bit-identical: {same}")


if __name__ == "__main__":
    main()
