"""Size and write time of one particle snapshot, legacy ASCII VTK (before) vs binary VTK XML
through meshio (after), for N spheres (default 4×10⁵).

    PYTHONPATH=src python benchmarks/bench_snapshot.py [N] [repeats]

Prints one line per format: file, size in bytes and MB, best wall time of ``repeats`` writes (s).
Positions/velocities are random doubles (a worst case for compression; a settled bed
compresses about as well)."""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hopperflow.io.particles import ParticleSet, write_vtk
from hopperflow.io.vtk import write_particles_vtu


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 400_000
    reps = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    rng = np.random.default_rng(0)
    p = ParticleSet(
        rng.uniform(-5, 5, (n, 3)),
        rng.uniform(0.09, 0.11, n),
        np.full(n, 3000.0),
        rng.normal(0, 1, (n, 3)),
        rng.normal(0, 10, (n, 3)),
    )
    ids = np.arange(1, n + 1)
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        cases = [
            ("legacy ASCII .vtk (write_vtk)", d / "a.vtk", lambda f: write_vtk(f, p)),
            ("binary .vtu, zlib (meshio)", d / "b.vtu", lambda f: write_particles_vtu(f, p, ids)),
            (
                "binary .vtu, uncompressed (meshio)",
                d / "c.vtu",
                lambda f: write_particles_vtu(f, p, ids, compression=None),
            ),
        ]
        print(f"N = {n} spheres, best of {reps} writes")
        for label, f, fn in cases:
            best = float("inf")
            for _ in range(reps):
                t0 = time.perf_counter()
                fn(f)
                best = min(best, time.perf_counter() - t0)
            size = f.stat().st_size
            print(f"{label:38s} {size:>11d} B  {size / 1e6:7.1f} MB  {best:7.2f} s  ({size / n:.0f} B/sphere)")


if __name__ == "__main__":
    main()
