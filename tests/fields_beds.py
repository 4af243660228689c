"""Small settled beds for the field tests (docs/fields.md): spheres dropped from a loose lattice into a
closed vertical cylinder and left to settle (the native engine, a few seconds of CPU)."""

from __future__ import annotations

import numpy as np

from hopperflow.engines.native.simulation import LawSetup, Simulation
from hopperflow.io.particles import ParticleSet
from hopperflow.model.scenario import load_scenario
from hopperflow.model.timestep import choose_timestep
from hopperflow.model.walls import W_Z0, Disc, Segment, WallModel

D = 0.1


def column_walls(radius: float, height: float) -> WallModel:
    """A cylinder r = ``radius`` from z = −1 m to ``height`` with a floor disc at z = 0 (the
    removable bottom cap)."""
    return WallModel(
        (Segment("cylinder", radius, -1.0, radius, height), Disc("bottom_cap", 0.0, radius, 1.0, removable=True)),
        ((radius, -1.0), (radius, height)),
    )


def settled_column(
    radius: float,
    fill_height: float,
    wall_friction: float,
    *,
    settle: float = 3.0,
    lower_floor: float = 0.0,
    restitution: float = 0.5,
    seed: int = 0,
):
    """(sim, model): spheres of 0.1 m on a jittered lattice up to ``fill_height`` (m) in
    :func:`column_walls`, settled for ``settle`` s; then, with ``lower_floor`` (m), the floor is
    lowered by that much over 0.5 s and the bed left 0.5 s more, so that the bed slides down
    along the wall and its friction is mobilised (the Janssen set-up)."""
    s = load_scenario("quick", [f"material.wall_friction={wall_friction}", f"material.restitution={restitution}"])
    setup = LawSetup.from_scenario(s)
    dt = choose_timestep(s).dt
    model = column_walls(radius, fill_height + 1.0)
    sp = 1.05 * D
    g = np.mgrid[-radius:radius:sp, -radius:radius:sp, 0.06:fill_height:sp].reshape(3, -1).T
    g = g[np.hypot(g[:, 0], g[:, 1]) < radius - 0.55 * D]
    g = g + np.random.default_rng(seed).uniform(-0.002, 0.002, g.shape)
    sim = Simulation(ParticleSet(g, np.full(len(g), D), 3000.0), model, setup, dt, margin=0.1)
    for _ in range(int(settle / 0.25)):
        sim.step(int(0.25 / dt))
        sim.full_rebuild()
    if lower_floor > 0:
        cap = sim.wallset.cap_index
        n = 100
        for _ in range(n):
            sim.walls[cap, W_Z0] -= lower_floor / n
            sim.step(int(0.005 / dt))
        sim.full_rebuild()
        sim.step(int(0.5 / dt))
    return sim, model
