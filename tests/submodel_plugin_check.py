"""Run by tests/test_submodels_plugin.py with a toy plugin installed (the ``hopperflow.plugins``
entry point of a package on PYTHONPATH) that registers cohesion = "bridge", a constant
capillary-bridge force F = 2πσR* while in contact. Prints JSON.

  cpu   collide and the native engine with the plugin's sub-model; the LAMMPS refusal
  cuda  collide on the CPU and through the CUDA target (run with NUMBA_ENABLE_CUDASIM=1)
"""

import json
import math
import sys

import numpy as np

from hopperflow.engines.collide import CollisionSpec
from hopperflow.engines.collide_model import simulate_model_collision

SIGMA, R = 0.07, 0.005
SPEC = dict(
    target="wall",
    radius=R,
    youngs_modulus=1e7,
    poisson_ratio=0.33,
    restitution=1.0,
    friction=0.3,
    speed=0.3,
    angle_deg=20.0,
    spin=10.0,
    cohesion="bridge",
    parameters={"bridge_tension": SIGMA},
)


def cpu() -> dict:
    from hopperflow.engines.lammps.laws import law_commands
    from hopperflow.engines.native.simulation import LawSetup, Simulation
    from hopperflow.io.particles import ParticleSet
    from hopperflow.model.contact.registry import get_law
    from hopperflow.model.scenario import load_scenario
    from hopperflow.model.walls import Disc

    spec = CollisionSpec(**SPEC)
    r = simulate_model_collision(spec)
    s = load_scenario("quick", ["contact.cohesion='bridge'", f"contact.parameters={{bridge_tension={SIGMA}}}"])
    from hopperflow.model.contact.model import choice_of, scenario_coefficients

    choice = choice_of(s.contact, s.material)
    try:
        law_commands(s)
        lammps = "translated"
    except ValueError as err:
        lammps = str(err)
    # the engine: the same impact (collide's material and coefficients)
    import hopperflow.model.materials as mat

    e_star = mat.effective_modulus(1e7, 0.33, 1e7, 0.33)
    g_star = mat.effective_shear_modulus(1e7, 0.33, 1e7, 0.33)
    cm = choice.coefficients(e_star, g_star, 1.0, 0.3)
    law = LawSetup(get_law("composed"), cm, cm, choice)
    th = math.radians(SPEC["angle_deg"])
    p = ParticleSet(
        np.array([[0.0, 0.0, R]]),
        np.array([2 * R]),
        3000.0,
        np.array([[0.3 * math.sin(th), 0.0, -0.3 * math.cos(th)]]),
        np.array([[0.0, 10.0, 0.0]]),
    )
    box = np.array([[-0.5, 0.5], [-0.5, 0.5], [-0.1, 0.5]])
    sim = Simulation(
        p, Disc("floor", 0.0, 1.0).pack()[None, :], law, r["timestep_s"], box=box, gravity=(0.0, 0.0, 0.0), threads=1
    )
    sim.step(r["steps"])
    _ = scenario_coefficients(s)
    # the most tensile step: Hertz at its overlap (undamped, e = 1) minus the bridge, 2πσR*
    k = int(np.argmin(r["history"]["normal_force_N"]))
    delta = float(r["history"]["overlap_m"][k])
    expected = 4.0 / 3.0 * e_star * math.sqrt(R) * delta**1.5 - 2 * math.pi * SIGMA * R
    return {
        "min_normal_force_N": r["min_normal_force_N"],
        "expected_min_N": expected,
        "pull_off_N": -2 * math.pi * SIGMA * R,
        "collide": [
            r["rebound_normal_velocity_m_s"],
            r["rebound_tangential_velocity_m_s"],
            r["rebound_angular_velocity_rad_s"],
        ],
        "engine": [float(sim.v[0, 2]), float(sim.v[0, 0]), float(sim.w[0, 1])],
        "lammps": lammps,
        "choice": list(choice.key()),
    }


def cuda() -> dict:
    spec = CollisionSpec(**SPEC)
    a = simulate_model_collision(spec, "cpu")
    b = simulate_model_collision(spec, "cuda")
    keys = ("restitution_normal", "min_normal_force_N", "max_normal_force_N", "rebound_angular_velocity_rad_s")
    return {"rel": max(abs(b[k] - a[k]) / abs(a[k]) for k in keys), "device": b["device"]}


if __name__ == "__main__":
    print(json.dumps({"cpu": cpu, "cuda": cuda}[sys.argv[1]]()))
