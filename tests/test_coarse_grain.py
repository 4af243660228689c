"""Coarse-graining (particles.coarse_grain = α, model/coarse.py): the scaled parameters against
their closed forms — sizes × α, counts × α³, mass kept, the granular Bond number kept — and the
refusals (α < 1, too few simulated diameters across the orifice, parameters without a rule)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hopperflow.io.particles import ParticleSet
from hopperflow.model import materials as mat
from hopperflow.model.coarse import coarse_grain_summary
from hopperflow.model.contact.bond import bond_numbers
from hopperflow.model.contact.model import choice_of
from hopperflow.model.psd import diameter_bounds, mean_particle_volume, number_mean_diameter, sample_diameters
from hopperflow.model.scenario import ScenarioError, load_scenario

# a hopper wide enough for α up to 2 at D / (α d) = 7 (quick: D = 0.7 m, d = 0.1 m)
WIDE = ["hopper.outlet_diameter=1.4", "hopper.cylinder_radius=3.0"]
JKR = ["contact.normal=jkr", "contact.surface_energy=2.0", "contact.damping=velocity"]
SJKR = ["contact.cohesion=sjkr", "contact.cohesion_energy_density=5.0e4"]


def _scenario(alpha, extra=()):
    sets = [*WIDE, *extra]
    if alpha is not None:
        sets.append(f"particles.coarse_grain={alpha}")
    return load_scenario("quick", sets)


@pytest.mark.parametrize("alpha", [1.5, 2.0])
def test_sizes_scale_by_alpha_and_volumes_by_alpha_cubed(alpha):
    real, cg = _scenario(None), _scenario(alpha)
    d = real.particles.diameter
    assert number_mean_diameter(cg.particles) == pytest.approx(alpha * d, rel=1e-12)
    assert number_mean_diameter(cg.particles, real=True) == pytest.approx(d, rel=1e-12)
    assert diameter_bounds(cg.particles) == pytest.approx((alpha * d, alpha * d), rel=1e-12)
    assert mean_particle_volume(cg.particles) == pytest.approx(alpha**3 * math.pi / 6 * d**3, rel=1e-12)
    drawn = sample_diameters(cg.particles, 10, np.random.default_rng(1))
    assert drawn == pytest.approx(np.full(10, alpha * d), rel=1e-12)


def test_a_psd_is_drawn_alpha_times_larger_from_the_same_random_numbers():
    psd = [
        "particles.psd.kind=lognormal",
        "particles.psd.median=0.09",
        "particles.psd.gsd=1.2",
        "particles.psd.scale=1.0",
    ]
    real, cg = _scenario(None, psd), _scenario(1.5, psd)
    a = sample_diameters(real.particles, 1000, np.random.default_rng(7))
    b = sample_diameters(cg.particles, 1000, np.random.default_rng(7))
    assert b == pytest.approx(1.5 * a, rel=1e-12)


@pytest.mark.parametrize("alpha", [1.5, 2.0])
def test_the_jkr_surface_energy_scales_as_alpha_squared_and_keeps_the_bond_number(alpha):
    real, cg = _scenario(None, JKR), _scenario(alpha, JKR)
    gamma = 2.0
    assert choice_of(real.contact, real.material).resolved()["surface_energy"] == gamma
    assert choice_of(cg.contact, cg.material).resolved()["surface_energy"] == pytest.approx(alpha**2 * gamma)
    # closed form: Bo = 3 π γ R* / (m g), R* = d/4, m = ρ π d³/6, with the real γ and d
    d, rho = real.particles.diameter, real.particles.density
    bo_real = 3 * math.pi * gamma * d / 4 / (rho * math.pi / 6 * d**3 * mat.GRAVITY)
    assert bond_numbers(real)["bond_number_median"] == pytest.approx(bo_real, rel=1e-12)
    assert bond_numbers(cg)["bond_number_median"] == pytest.approx(bo_real, rel=1e-12)
    # the pull-off force of the simulated pair is α³ the real one (the force per mass is kept)
    assert bond_numbers(cg)["pull_off_force_median_N"] == pytest.approx(
        alpha**3 * bond_numbers(real)["pull_off_force_median_N"]
    )


@pytest.mark.parametrize("alpha", [1.5, 2.0])
def test_the_sjkr_cohesion_energy_density_scales_as_alpha_to_one_third_and_keeps_the_bond_number(alpha):
    real, cg = _scenario(None, SJKR), _scenario(alpha, SJKR)
    k = 5.0e4
    assert choice_of(cg.contact, cg.material).resolved()["cohesion_energy_density"] == pytest.approx(
        alpha ** (1 / 3) * k
    )
    # closed form: Bo = k π 2R* δ_w / (m g), δ_w from (4/3) E* √R* δ_w^{3/2} = m g (real d, real k)
    d, rho = real.particles.diameter, real.particles.density
    e_star = mat.effective_modulus(real.material.youngs_modulus, real.material.poisson_ratio)
    w = rho * math.pi / 6 * d**3 * mat.GRAVITY
    delta = (w / (4 / 3 * e_star * math.sqrt(d / 4))) ** (2 / 3)
    bo_real = k * math.pi * 2 * (d / 4) * delta / w
    assert bond_numbers(real)["bond_number_median"] == pytest.approx(bo_real, rel=1e-12)
    assert bond_numbers(cg)["bond_number_median"] == pytest.approx(bo_real, rel=1e-9)


def test_wall_cohesion_values_are_scaled_too():
    cg = _scenario(2.0, [*JKR, "material.wall_surface_energy=1.0"])
    assert choice_of(cg.contact, cg.material).resolved(wall=True)["surface_energy"] == pytest.approx(4.0)


def test_the_summary_counts_alpha_cubed_real_spheres_of_the_real_size():
    alpha = 2.0
    cg = _scenario(alpha)
    n, d_sim = 37, alpha * cg.particles.diameter
    bed = ParticleSet(
        positions=np.zeros((n, 3)),
        velocities=np.zeros((n, 3)),
        omegas=np.zeros((n, 3)),
        diameters=np.full(n, d_sim),
        densities=np.full(n, cg.particles.density),
    )
    out = coarse_grain_summary(cg, bed)
    assert out["coarse_grain"] == alpha
    assert out["particles_simulated"] == n
    assert out["particles_real"] == pytest.approx(alpha**3 * n)
    assert out["particle_diameter_simulated_m"] == pytest.approx(d_sim)
    assert out["particle_diameter_real_m"] == pytest.approx(cg.particles.diameter)
    # the mass the real spheres stand for is the simulated bed's mass
    m_real = out["particles_real"] * mat.sphere_mass(out["particle_diameter_real_m"], cg.particles.density)
    assert m_real == pytest.approx(n * mat.sphere_mass(d_sim, cg.particles.density), rel=1e-12)


def test_no_coarse_graining_keeps_the_scenario_file_unchanged():
    s = _scenario(None)
    assert "coarse_grain" not in s.to_toml()
    assert _scenario(1.0).particles.coarse_grain == 1.0


@pytest.mark.parametrize("alpha", [0.5, 0.999, 0.0, -2.0])
def test_alpha_below_one_is_refused_naming_the_field(alpha):
    with pytest.raises(ScenarioError, match=r"particles\.coarse_grain.*1 <= particles\.coarse_grain"):
        _scenario(alpha)


def test_fewer_than_five_simulated_diameters_across_the_orifice_are_refused():
    # D = 1.4 m, d = 0.1 m: α = 2.8 is exactly 5 diameters, α = 3 is 4.67
    assert _scenario(2.8).particles.coarse_grain == 2.8
    with pytest.raises(
        ScenarioError, match=r"coarse_grain = 3 leaves 4\.67 simulated diameters.*hopper\.outlet_diameter = 1\.4"
    ):
        _scenario(3.0)


def test_init_and_run_refuse_a_coarse_grain_that_leaves_too_few_diameters(tmp_path):
    from typer.testing import CliRunner

    from hopperflow.cli import app
    from hopperflow.present.init_scenario import scenario_toml

    f = tmp_path / "s.toml"
    f.write_text("[particles]\ncoarse_grain = 3.0\n[hopper]\noutlet_diameter = 1.4\ncylinder_radius = 3.0\n")
    with pytest.raises(ScenarioError, match=r"particles\.coarse_grain = 3 leaves"):
        scenario_toml(str(f))
    r = CliRunner().invoke(app, ["run", str(f), "--out", str(tmp_path / "run")])
    assert r.exit_code == 2, r.output
    assert "particles.coarse_grain = 3 leaves" in r.output
    assert not (tmp_path / "run").exists()


def test_a_parameter_without_a_scaling_rule_is_refused():
    with pytest.raises(ScenarioError, match=r"coarse_grain = 1\.5 with contact\.normal = 'hooke'"):
        _scenario(1.5, ["contact.normal=hooke", "contact.normal_stiffness=1e5", "contact.damping=velocity"])
    # the same parameter at α = 1 is accepted
    _scenario(None, ["contact.normal=hooke", "contact.normal_stiffness=1e5", "contact.damping=velocity"])


def test_the_native_engine_receives_the_scaled_cohesion():
    """The engine's packed particle–particle and particle–wall constants (jkr: [E*, γ, ...]) carry α² γ."""
    from hopperflow.engines.native.simulation import LawSetup

    real, cg = _scenario(None, JKR), _scenario(2.0, JKR)
    a, b = LawSetup.from_scenario(real), LawSetup.from_scenario(cg)
    assert a.pp[1] == pytest.approx(2.0) and b.pp[1] == pytest.approx(4.0 * 2.0)
    assert b.pw[1] == pytest.approx(4.0 * a.pw[1])
    assert b.pp[0] == a.pp[0]  # E* unchanged
    sj_real, sj_cg = _scenario(None, SJKR), _scenario(2.0, SJKR)
    k0, k1 = LawSetup.from_scenario(sj_real).pp[12], LawSetup.from_scenario(sj_cg).pp[12]
    assert k0 == pytest.approx(5.0e4) and k1 == pytest.approx(2.0 ** (1 / 3) * 5.0e4)


def test_setting_coarse_grain_on_a_made_scenario_scales_sizes_and_cohesion_together():
    s = _scenario(None, JKR)
    s.particles.coarse_grain = 2.0
    assert number_mean_diameter(s.particles) == pytest.approx(2.0 * s.particles.diameter)
    assert choice_of(s.contact, s.material).resolved()["surface_energy"] == pytest.approx(4.0 * 2.0)
