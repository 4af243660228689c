"""Digest of a short fixed-seed run, to check that a refactor keeps trajectories bit-identical.

Run it with two trees and compare the lines (same machine, same thread count)::

    NUMBA_NUM_THREADS=1 PYTHONPATH=OLD/src python benchmarks/trajectory_digest.py > old.txt
    NUMBA_NUM_THREADS=1 PYTHONPATH=NEW/src python benchmarks/trajectory_digest.py > new.txt
    diff old.txt new.txt   # empty: bit-identical

It uses only the package's top-level API (``hf.load_scenario``, ``hf.run``), which every layout
has. Per law (and for one composed model) it prints the SHA-256 of the time series' columns and of the final bed's positions,
velocities and spins at the opening and at the end (float64 bytes).
"""

from __future__ import annotations

import hashlib

import numpy as np

import hopperflow as hf

SMALL = ["particles.count=300", "protocol.fill_time=0.6", "protocol.run_time=0.5", "protocol.seed=7"]


# a composed contact model (the native engine's kernels_model): cohesive JKR normal force with
# Mindlin tangential history, EPSD rolling and SDS twisting resistance
COMPOSED = [
    "contact.normal=jkr",
    "contact.damping=viscoelastic",
    "contact.tangential=mindlin",
    "contact.rolling=epsd",
    "contact.twisting=marshall",
    "contact.surface_energy=0.5",
    "contact.rolling_friction=0.1",
]


def digest(law: str) -> str:
    extra = COMPOSED if law == "composed" else [f"contact.law={law}"]
    s = hf.load_scenario("quick", [*SMALL, *extra])
    r = hf.run(s)
    h = hashlib.sha256()
    for name in sorted(r.timeseries):
        h.update(name.encode())
        h.update(np.ascontiguousarray(r.timeseries[name], dtype=np.float64).tobytes())
    for bed in (r.bed, r.final):
        if bed is None:
            continue
        for a in (bed.positions, bed.velocities, bed.omegas):
            h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    left = len(r.final) if r.final is not None else -1
    return f"{law}: rows={len(r.timeseries['time_s'])} bed={len(r.bed)} left={left} sha256={h.hexdigest()}"


if __name__ == "__main__":
    for law in ("hertz_mindlin", "hertz_history", "composed"):
        print(digest(law), flush=True)
