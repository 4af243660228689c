"""Contact sub-models (docs/physics.md): the native engine runs composed contact models (engines/native/kernels_model.py)
— the same impacts as ``collide`` (model/contact/model.py's function, collide_model.py's integrator)
agree to round-off, rolling and twisting torques, jkr's beyond-contact range and the wide
history rows included — and its state (pair and wall history rows) survives a bed file."""

import math

import numpy as np
import pytest

from hopperflow.engines.collide import CollisionSpec, simulate_collision
from hopperflow.engines.native.simulation import LawSetup, Simulation
from hopperflow.io.particles import ParticleSet
from hopperflow.model import materials as mat
from hopperflow.model.contact.registry import get_law
from hopperflow.model.walls import Disc

pytestmark = pytest.mark.slow  # compiles the parallel force kernels for each choice (~40 s)

E, NU, R, RHO = 1.0e7, 0.33, 0.005, 3000.0
MODEL = dict(
    normal="jkr",
    damping="coeff_restitution",
    tangential="mindlin_rescale",
    rolling="sds",
    twisting="marshall",
    surface_energy=0.05,
    rolling_stiffness=50.0,
    rolling_friction=0.1,
)


def _engine_run(spec, result):
    """The impact of ``spec`` on the native engine, for as many steps as collide took."""
    choice = spec.model_choice()
    two = spec.target == "sphere"
    e_star = mat.effective_modulus(E, NU, E, NU)
    g_star = mat.effective_shear_modulus(E, NU, E, NU)
    cm = choice.coefficients(e_star, g_star, spec.restitution, spec.friction, wall=False)
    cw = choice.coefficients(e_star, g_star, spec.restitution, spec.friction, wall=True)
    law = LawSetup(get_law("composed"), cm, cw, choice)
    th = math.radians(spec.angle_deg)
    vt, vn = spec.speed * math.sin(th), spec.speed * math.cos(th)
    if two:
        x = [[0.0, 0.0, 0.1 - R], [0.0, 0.0, 0.1 + R]]
        v = [[vt, 0.0, vn], [-vt, 0.0, -vn]]
        w = [[0.0, spec.spin, 0.0]] * 2
    else:
        x, v, w = [[0.0, 0.0, R]], [[vt, 0.0, -vn]], [[0.0, spec.spin, 0.0]]
    p = ParticleSet(np.array(x), np.full(len(x), 2 * R), RHO, np.array(v), np.array(w))
    floor = Disc("floor", 0.0, 1.0).pack()[None, :]
    box = np.array([[-0.5, 0.5], [-0.5, 0.5], [-0.1, 0.5]])
    sim = Simulation(p, floor, law, result["timestep_s"], box=box, gravity=(0.0, 0.0, 0.0), threads=1)
    sim.step(result["steps"])
    return sim


@pytest.mark.parametrize("target", ["wall", "sphere"])
def test_native_engine_matches_collide_with_every_torque(target):
    spec = CollisionSpec(
        target=target,
        radius=R,
        density=RHO,
        youngs_modulus=E,
        poisson_ratio=NU,
        restitution=0.7,
        friction=0.3,
        speed=0.4,
        angle_deg=35.0,
        spin=-60.0,
        **MODEL,
    )
    r = simulate_collision(spec)
    assert r["separated"]
    sim = _engine_run(spec, r)
    a = 0  # collide reports body A: the sphere, or the lower sphere (the engine's particle 0)
    vn_after = sim.v[a, 2] if target == "wall" else -sim.v[a, 2]
    assert vn_after == pytest.approx(r["rebound_normal_velocity_m_s"], rel=1e-9)
    assert sim.v[a, 0] == pytest.approx(r["rebound_tangential_velocity_m_s"], rel=1e-9)
    assert sim.w[a, 1] == pytest.approx(r["rebound_angular_velocity_rad_s"], rel=1e-9)
    # the spin changed by more than the tangential torque alone would (rolling resistance on)
    assert abs(r["rebound_angular_velocity_rad_s"] - spec.spin) > 1.0


def test_a_resting_composed_bed_keeps_its_history_rows_in_the_bed_file():
    spec = CollisionSpec(
        target="wall",
        radius=R,
        density=RHO,
        youngs_modulus=E,
        poisson_ratio=NU,
        restitution=0.7,
        friction=0.3,
        speed=0.4,
        angle_deg=35.0,
        spin=-60.0,
        **MODEL,
    )
    r = simulate_collision(spec)
    half = dict(r, steps=r["steps"] // 2)  # mid-contact
    sim = _engine_run(spec, half)
    bed = sim.bed_with_history()
    wh = bed.extra["wall_hist"]
    assert wh.shape == (1, 1, 9) and wh[0, 0, 8] == 1.0 and np.any(wh[0, 0, 4:7] != 0.0)
    # a checkpoint mid-contact: a copy restored from state() continues bit for bit
    copy = _engine_run(spec, dict(r, steps=0))
    copy.load_state({k: np.array(v) if isinstance(v, np.ndarray) else v for k, v in sim.state().items()})
    sim.step(200)
    copy.step(200)
    assert np.array_equal(copy.v, sim.v) and np.array_equal(copy.w, sim.w) and np.array_equal(copy.whist, sim.whist)
