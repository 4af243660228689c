"""Run by tests/test_jitcache_model.py in a fresh interpreter: a composed contact model (hertz/material +
coeff_restitution + mindlin + ROLLING, argv[1] = sds or epsd) on the native engine, 27 spheres
dropped on a floor for 3000 steps; prints one JSON line: a SHA-256 of the final state, numba's
disk-cache hits and misses of the step loop, and the step loop's cached name."""

import hashlib
import json
import sys

import numpy as np

from hopperflow.engines.collide import CollisionSpec
from hopperflow.engines.native.simulation import LawSetup, Simulation
from hopperflow.io.particles import ParticleSet
from hopperflow.model import materials as mat
from hopperflow.model.contact.registry import get_law
from hopperflow.model.walls import Disc

E, NU, R = 1.0e7, 0.33, 0.005
ROLLING = {"sds": dict(rolling_stiffness=50.0, rolling_friction=0.1), "epsd": dict(rolling_friction=0.1)}


def main(rolling: str) -> None:
    spec = CollisionSpec(
        target="wall", radius=R, youngs_modulus=E, poisson_ratio=NU, restitution=0.7, friction=0.3,
        normal="hertz/material", rolling=rolling, **ROLLING[rolling],
    )  # fmt: skip
    choice = spec.model_choice()
    es, gs = mat.effective_modulus(E, NU, E, NU), mat.effective_shear_modulus(E, NU, E, NU)
    cm = choice.coefficients(es, gs, 0.7, 0.3, wall=False)
    cw = choice.coefficients(es, gs, 0.7, 0.3, wall=True)
    rng = np.random.default_rng(1)
    g = (np.arange(3) - 1) * 2.2 * R
    x = np.array([(a, b, c) for c in g for b in g for a in g]) + [0.0, 0.0, 0.03]
    p = ParticleSet(
        x, np.full(27, 2 * R), 2500.0, rng.normal(scale=0.1, size=(27, 3)), rng.normal(scale=5, size=(27, 3))
    )
    floor = Disc("floor", 0.0, 1.0).pack()[None, :]
    box = np.array([[-0.5, 0.5], [-0.5, 0.5], [-0.1, 0.5]])
    sim = Simulation(p, floor, LawSetup(get_law("composed"), cm, cw, choice), 2e-6, box=box, threads=1)
    sim.step(3000)
    loop = sim.kernels.run_steps
    h = hashlib.sha256()
    for a in (sim.x, sim.v, sim.w, sim.hist, sim.whist):
        h.update(np.ascontiguousarray(np.asarray(a)).tobytes())
    print(
        json.dumps(
            {
                "digest": h.hexdigest(),
                "hits": sum(loop.stats.cache_hits.values()),
                "misses": sum(loop.stats.cache_misses.values()),
                "name": loop.py_func.__qualname__,
            }
        )
    )


if __name__ == "__main__":
    main(sys.argv[1])
