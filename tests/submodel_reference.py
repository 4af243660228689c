"""The fixed-seed trajectories of the two preset laws on the native engine, as the code before
docs/physics.md, contact sub-models (the sub-model composition) produced them: tests/test_submodels_presets.py compares the
current engine against tests/data/preset_trajectories.npz bit for bit.

Regenerate (only when a change is MEANT to alter the presets' trajectories):
    PYTHONPATH=src python tests/submodel_reference.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data" / "preset_trajectories.npz"
LAWS = ("hertz_mindlin", "hertz_history")
STEPS = 8000


def run_preset(law: str) -> dict[str, np.ndarray]:
    """60 polydisperse spheres dropped with random velocities and spins into the quick hopper,
    8000 steps (1.3 s); returns the final state arrays (positions, velocities, spins, forces, torques,
    pair and wall histories)."""
    from hopperflow.engines.native.simulation import Simulation
    from hopperflow.io.particles import ParticleSet
    from hopperflow.model.scenario import load_scenario

    s = load_scenario(
        "quick",
        [f"contact.law={law}", "particles.count=60", "material.restitution=0.6", "material.friction=0.4"],
    )
    rng = np.random.default_rng(20261217)
    n = 60
    d = s.particles.diameter * rng.uniform(0.8, 1.2, n)
    # a 4 x 4 x 4 lattice (60 used) of spacing 1.2 d around the cone–cylinder junction: the
    # largest spheres just touch, the cluster falls onto the cone
    g = (np.arange(4) - 1.5) * 1.2 * s.particles.diameter
    lattice = np.array([(a, b, c) for c in g for b in g for a in g])[:n]
    pos = lattice + np.array([0.0, 0.0, 0.1]) + rng.uniform(-0.005, 0.005, (n, 3))
    vel = rng.normal(scale=0.2, size=(n, 3))
    om = rng.normal(scale=30.0, size=(n, 3))
    sim = Simulation(s, threads=1)
    sim.wallset.set_cap(True)  # the bottom cap closed, as in the fill
    sim.add_particles(ParticleSet(pos, d, s.particles.density, vel, om))
    # the cluster is still packed after 8000 steps of this dt: many pair and wall contacts
    touching = []
    for _ in range(4):
        sim.step(STEPS // 4)
        touching.append(
            [int(np.count_nonzero(np.abs(sim.hist).sum(1))), int(np.count_nonzero(np.abs(sim.whist).sum(2)))]
        )
    out = {k: np.array(getattr(sim, k)) for k in ("x", "v", "w", "f", "tq", "whist")}
    out["hist"] = np.array(sim.hist)
    out["nbr"] = np.array(sim.nbr)
    out["dt"] = np.array(sim.dt)
    out["touching"] = np.array(touching)  # (pairs, wall contacts) with history after each quarter
    return out


def main() -> None:
    arrays = {}
    for law in LAWS:
        for k, a in run_preset(law).items():
            arrays[f"{law}/{k}"] = a
    import llvmlite.binding as ll
    import numba

    # numba compiles for the host CPU (fastmath): bit-identity holds on the CPU model it was made on
    arrays["host_cpu"] = np.array(ll.get_host_cpu_name())
    arrays["numba"] = np.array(numba.__version__)
    DATA.parent.mkdir(exist_ok=True)
    np.savez_compressed(DATA, **arrays)
    print(f"wrote {DATA}")


if __name__ == "__main__":
    main()
