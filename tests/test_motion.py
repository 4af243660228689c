"""Free fall, sliding-then-rolling on an inclined plane, energy conservation — native engine."""

import math

import numpy as np
import pytest

from hopperflow.engines.native import kernels as K
from hopperflow.engines.native.simulation import Simulation
from hopperflow.io.particles import ParticleSet
from hopperflow.model import materials as mat
from hopperflow.model.geometry import DISC, N_WALL_COLS, W_ACTIVE, W_NZ, W_R0, W_TYPE, W_Z0
from hopperflow.model.scenario import load_scenario

G = 9.81


def _plane(z=0.0, radius=1e3):
    row = np.zeros(N_WALL_COLS)
    row[[W_TYPE, W_ACTIVE, W_R0, W_Z0, W_NZ]] = [DISC, 1.0, radius, z, 1.0]
    return row[None, :]


def _box_scenario(extra=()):
    return load_scenario(
        "quick",
        [
            "hopper.cylinder_radius=5.0",
            "hopper.cone_height=0.0",
            "hopper.outlet_diameter=0.5",
            "hopper.outlet_length=1.0",
            "hopper.cylinder_height=5.0",
            *extra,
        ],
    )


def test_free_fall_is_exact():
    s = _box_scenario()
    sim = Simulation(s, walls=_plane(-50.0))
    sim.add_particles(ParticleSet(np.array([[0.0, 0.0, 4.0]]), np.array([0.1]), 3000.0, np.array([[0.3, 0.0, 1.0]])))
    n = 2000
    sim.advance(n)
    t = n * sim.dt
    assert sim.x[0, 2] == pytest.approx(4.0 + 1.0 * t - 0.5 * G * t * t, rel=1e-12)
    assert sim.x[0, 0] == pytest.approx(0.3 * t, rel=1e-12)
    assert sim.v[0, 2] == pytest.approx(1.0 - G * t, rel=1e-12)


@pytest.mark.parametrize("law", ["hertz_mindlin", "hertz_history"])
def test_sphere_slides_then_rolls_on_incline(law):
    """Launched down a 20° incline without spin, the sphere first slides with
    a = g (sin θ − μ cos θ), then rolls without slipping with a = 5/7 g sin θ."""
    theta, mu, v0, r = math.radians(20.0), 0.3, 2.0, 0.05
    s = _box_scenario(
        [f"contact.law='{law}'", f"material.friction={mu}", "material.restitution=0.5", "material.youngs_modulus=1e8"]
    )
    gvec = G * np.array([math.sin(theta), 0.0, -math.cos(theta)])
    sim = Simulation(s, walls=_plane(0.0), gravity=gvec)
    # rest on the plane at the static overlap
    sim.add_particles(ParticleSet(np.array([[-4.5, 0.0, r]]), np.array([2 * r]), 3000.0, np.array([[v0, 0.0, 0.0]])))
    dt = sim.dt
    t, vx, slip = [], [], []
    for _ in range(140):
        sim.advance(int(0.01 / dt))
        t.append(sim.time)
        vx.append(sim.v[0, 0])
        slip.append(sim.v[0, 0] - r * sim.w[0, 1])
    t, vx, slip = map(np.array, (t, vx, slip))
    a_slide = G * (math.sin(theta) - mu * math.cos(theta))
    a_roll = 5.0 / 7.0 * G * math.sin(theta)
    alpha = 5.0 * mu * G * math.cos(theta) / (2.0 * r)
    t_roll = v0 / (alpha * r - a_slide)
    early = (t > 0.02) & (t < 0.8 * t_roll)
    late = t > 1.5 * t_roll
    assert np.polyfit(t[early], vx[early], 1)[0] == pytest.approx(a_slide, rel=0.03)
    assert np.polyfit(t[late], vx[late], 1)[0] == pytest.approx(a_roll, rel=0.01)
    assert np.all(np.abs(slip[late]) < 0.01 * np.abs(vx[late]))
    assert np.all(slip[early] > 0.05)


def _elastic_energy(sim, e_star_pp, e_star_pw):
    """Hertz potential (8/15) E* √R* δ^{5/2} summed over particle pairs and wall contacts (J)."""
    a = np.nonzero(sim.alive)[0]
    x, r = sim.x[a], sim.rad[a]
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2)
    rs = r[:, None] + r[None, :]
    iu = np.triu_indices(len(a), 1)
    delta = np.clip(rs[iu] - d[iu], 0, None)
    reff = (r[:, None] * r[None, :] / rs)[iu]
    u = np.sum(8.0 / 15.0 * e_star_pp * np.sqrt(reff) * delta**2.5)
    for i in range(len(a)):
        for e in range(sim.walls.shape[0]):
            if sim.walls[e, W_ACTIVE] < 0.5:
                continue
            ok, gap, *_ = K.wall_gap(sim.walls, e, x[i, 0], x[i, 1], x[i, 2], r[i])
            if ok and gap < 0:
                u += 8.0 / 15.0 * e_star_pw * math.sqrt(r[i]) * (-gap) ** 2.5
    return u


def test_energy_is_conserved_without_dissipation():
    """e = 1, μ = 0: kinetic + gravitational + elastic energy stays constant in the closed hopper."""
    s = load_scenario("quick", ["material.restitution=1.0", "material.friction=0.0", "particles.count=60"])
    sim = Simulation(s)
    rng = np.random.default_rng(0)
    from hopperflow.engines.native.insertion import make_wave

    sim.add_particles(make_wave(s, 60, 0.2, 1.9, rng))
    sim.v[:] = rng.normal(scale=1.0, size=sim.v.shape)
    e_star = mat.effective_modulus(7.1e7, 0.33, 7.1e7, 0.33)

    def energy():
        return sim.kinetic_energy() + float(np.sum(sim.mass * G * sim.x[:, 2])) + _elastic_energy(sim, e_star, e_star)

    e0 = energy()
    ke0 = sim.kinetic_energy()
    energies = []
    for _ in range(40):
        sim.advance(250)
        energies.append(energy())
    # relative to the initial kinetic energy (the potential energy has an arbitrary datum);
    # with wall contacts missed between list builds (before docs/physics.md) the error was ~11 %
    drift = np.max(np.abs(np.array(energies) - e0)) / ke0
    assert drift < 0.01, drift
    assert sim.rebuilds > 2
