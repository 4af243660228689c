"""Run with NUMBA_ENABLE_CUDASIM=1 (tests/test_submodels_gpu.py does): the same collisions with
composed models on the CPU (numba.njit) and through the CUDA target (cuda.jit device functions
of the same sources; the simulator without a GPU). Prints JSON: per case, the largest relative
difference of the rebound values and extreme forces."""

import json
import sys

import numpy as np

from hopperflow.engines.collide import CollisionSpec
from hopperflow.engines.collide_model import simulate_model_collision

BASE = dict(
    radius=0.005,
    youngs_modulus=1e7,
    poisson_ratio=0.33,
    speed=0.5,
    restitution=0.7,
    friction=0.3,
    angle_deg=30.0,
    spin=20.0,
)
CASES = {
    "hertz/material+mindlin+sds+marshall": dict(
        rolling="sds", rolling_stiffness=50.0, rolling_friction=0.1, twisting="marshall"
    ),
    "hooke+velocity+linear_history+epsd+sds+sjkr": dict(
        normal="hooke",
        normal_stiffness=2e3,
        damping="velocity",
        normal_damping=0.01,
        tangential="linear_history",
        tangential_stiffness=1e3,
        rolling="epsd",
        rolling_friction=0.2,
        twisting="sds",
        twisting_stiffness=1e-5,
        twisting_friction=1e-4,
        cohesion="sjkr",
        cohesion_energy_density=1e3,
    ),
    "dmt+viscoelastic+mindlin_rescale": dict(
        normal="dmt",
        surface_energy=0.02,
        damping="viscoelastic",
        normal_damping=1e4,
        tangential="mindlin_rescale",
        timestep=2e-6,
    ),
}
KEYS = (
    "restitution_normal",
    "max_normal_force_N",
    "min_normal_force_N",
    "rebound_tangential_velocity_m_s",
    "rebound_angular_velocity_rad_s",
    "steps",
)


def main() -> None:
    out = {}
    for target in sys.argv[1:] or ["wall", "sphere"]:
        for name, kw in CASES.items():
            spec = CollisionSpec(target=target, **BASE, **kw)
            cpu = simulate_model_collision(spec, "cpu")
            gpu = simulate_model_collision(spec, "cuda")
            rel = max(abs(gpu[k] - cpu[k]) / max(abs(cpu[k]), 1e-300) for k in KEYS)
            hist = float(np.max(np.abs(gpu["history"]["normal_force_N"] - cpu["history"]["normal_force_N"])))
            out[f"{target}:{name}"] = {"rel": rel, "history_abs": hist, "steps": cpu["steps"]}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
