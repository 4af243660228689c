"""The static bed (docs/fields.md, part 2): contact forces sampled from the engine state, the force
balance, hydrostatic and Janssen vertical stress in small settled columns (tests/fields_beds.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fields_beds import D, settled_column
from hopperflow.measure.contacts import sample_contacts
from hopperflow.measure.fields import FieldAccumulator, make_grid
from hopperflow.measure.janssen import bulk_density, janssen_fit, mean_vertical_stress, static_force_balance

R = 0.3  # column radius (m): D_c = 6 d
G = 9.81


def _window(sim, model, samples: int, every: float):
    """Time-averaged fields and force balance over ``samples`` samples ``every`` s apart."""
    cap = model.pack().cap_index
    bot = float(sim.walls[cap, 3])
    top = float(sim.x[:, 2].max())
    acc = FieldAccumulator(make_grid(R + 0.3, bot - 0.3, top + 0.4, D / 2), D)
    bal = []
    c = None
    sub = 10  # the force balance (cheap) ten times as often as the fields
    for _ in range(samples):
        for _ in range(sub):
            sim.step(int(every / sub / sim.dt))
            c = sample_contacts(sim)
            bal.append(static_force_balance(sim.mass, c, cap))
        acc.add(sim.x, sim.v, 2 * sim.rad, sim.mass, c)
    mean = {k: float(np.mean([b[k] for b in bal])) for k in ("weight_N", "walls_z_N", "bottom_z_N")}
    return acc.result(), c, mean, bot, top


@pytest.fixture(scope="module")
def frictional():
    sim, model = settled_column(R, 5.0, 0.5, settle=3.0, lower_floor=0.05)
    return sim, model, _window(sim, model, 4, 0.02)


@pytest.fixture(scope="module")
def frictionless():
    sim, model = settled_column(R, 3.0, 0.0, settle=3.0, restitution=0.1)
    return sim, model, _window(sim, model, 8, 0.05)


def test_sampled_contacts_reproduce_the_engine_forces(frictional):
    """Σ pair + wall forces + m g of each sphere = the engine's force of its last step, once
    the second half kick is undone (the force was evaluated at the half-step velocities)."""
    sim = frictional[0]
    v0, w0 = sim.v.copy(), sim.w.copy()
    try:
        sim.v = sim.v - 0.5 * sim.dt * sim.f / sim.mass[:, None]
        sim.w = sim.w - 0.5 * sim.dt * sim.tq * sim.inv_inertia[:, None]
        c = sample_contacts(sim)
    finally:
        sim.v, sim.w = v0, w0
    f = np.zeros_like(sim.f)
    np.add.at(f, c.pair_i, c.pair_f)
    np.add.at(f, c.pair_j, -c.pair_f)
    np.add.at(f, c.wall_i, c.wall_f)
    f += sim.mass[:, None] * sim.gvec
    weight = float(sim.mass[0] * G)
    assert np.max(np.abs(f - sim.f)) < 1e-9 * weight
    assert len(c.pair_i) > sim.n and len(c.wall_i) > 0
    # the sampling changed nothing in the simulation
    assert np.array_equal(sim.v, v0)


def test_static_force_balance_walls_plus_bottom_is_the_weight(frictional, frictionless):
    for case in (frictional, frictionless):
        sim, _, (f, c, bal, bot, top) = case
        assert bal["weight_N"] == pytest.approx(G * float(sim.mass.sum()))
        assert bal["walls_z_N"] + bal["bottom_z_N"] == pytest.approx(bal["weight_N"], rel=0.01)
    assert frictional[2][2]["walls_z_N"] > 0.3 * frictional[2][2]["weight_N"]  # friction carries a part
    assert abs(frictionless[2][2]["walls_z_N"]) < 1e-9 * frictionless[2][2]["weight_N"]  # none


def test_frictionless_wall_column_is_hydrostatic(frictionless):
    """No wall friction: P(z) = −⟨σ_zz⟩ = ρ_b g (H − z) within 5 % (H the free surface)."""
    sim, _, (f, c, bal, bot, top) = frictionless
    area = math.pi * R * R
    z = f.grid.z
    p = mean_vertical_stress(f, area)
    rho_b = bulk_density(f, area)
    # the mass above each height (from the CG density) is what the bed's stress carries
    sel = (z > bot + 0.3) & (z < top - 0.3)
    rb = float(np.mean(rho_b[sel]))
    h = top + 0.5 * D - 0.5 * D * (1 - 0.6)  # free surface ≈ top sphere's centre + a little
    # H from the mass: ∫ ρ_b dz over the bed = ρ_b (H − bottom)
    h = bot + float(np.sum(rho_b) * f.grid.dz) / rb
    expected = rb * G * (h - z[sel])
    np.testing.assert_allclose(p[sel], expected, rtol=0.05)
    # and the slope is ρ_b g
    slope = np.polyfit(z[sel], p[sel], 1)[0]
    assert -slope == pytest.approx(rb * G, rel=0.05)


def test_frictional_column_saturates_janssen(frictional):
    """With wall friction the vertical stress saturates (Janssen): the fitted λ is within 20 %
    of D_c/(4 μ_w K) with μ_w and K measured at the wall, and the bottom stress is far below
    the hydrostatic one."""
    sim, model, (f, c, bal, bot, top) = frictional
    j = janssen_fit(f, c, radius=R, z_lo=bot + 0.3, z_hi=top - 0.3, cylinder_elements=[0], wall_friction=0.5)
    assert 0 < j["mu_wall"] <= 0.5 + 1e-9 and j["K"] > 0
    assert j["lambda_m"] == pytest.approx(2 * R / (4 * j["mu_wall"] * j["K"]), rel=0.2)
    assert j["lambda_predicted_m"] == pytest.approx(2 * R / (4 * j["mu_wall"] * j["K"]))
    area = math.pi * R * R
    p = mean_vertical_stress(f, area)
    k = int(np.searchsorted(f.grid.z, bot + 0.3))
    hydro = j["rho_b_kg_m3"] * G * (top - f.grid.z[k])
    assert p[k] < 0.6 * hydro
    assert j["fit_rms_Pa"] < 0.2 * j["rho_b_kg_m3"] * G * j["lambda_m"]
