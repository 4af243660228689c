"""Contact laws against closed forms (Hertz), the input restitution, and the NumPy twin."""

import math

import numpy as np
import pytest

from hopperflow.engines.collide import CollisionSpec, simulate_collision
from hopperflow.model import materials as mat
from hopperflow.model.contact.laws import contact_force
from hopperflow.model.contact.reference import Contacts, reference_contact_force

E, NU, RHO, R = 7.1e7, 0.33, 3000.0, 0.05


@pytest.mark.parametrize("target", ["wall", "sphere"])
@pytest.mark.parametrize("speed", [0.3, 3.0])
def test_elastic_hertz_impact_matches_closed_form(target, speed):
    res = simulate_collision(
        CollisionSpec(
            target=target,
            radius=R,
            density=RHO,
            youngs_modulus=E,
            poisson_ratio=NU,
            restitution=1.0,
            friction=0.0,
            speed=speed,
        )
    )
    m = mat.sphere_mass(2 * R, RHO)
    if target == "wall":
        m_eff, r_eff, v = m, R, speed
        e_star = mat.effective_modulus(E, NU, E, NU)
    else:
        m_eff, r_eff, v = m / 2, R / 2, 2 * speed
        e_star = mat.effective_modulus(E, NU, E, NU)
    assert res["max_overlap_m"] == pytest.approx(mat.hertz_max_overlap(m_eff, r_eff, e_star, v), rel=2e-3)
    assert res["max_normal_force_N"] == pytest.approx(mat.hertz_max_force(m_eff, r_eff, e_star, v), rel=3e-3)
    assert res["contact_duration_s"] == pytest.approx(mat.hertz_contact_time(m_eff, r_eff, e_star, v), rel=3e-3)
    assert res["restitution_normal"] == pytest.approx(1.0, abs=1e-3)


def test_rigid_wall_uses_particle_compliance_only():
    res = simulate_collision(CollisionSpec(target="wall", rigid_wall=True, restitution=1.0, speed=1.0))
    m = mat.sphere_mass(2 * R, RHO)
    e_star = E / (1 - NU**2)
    assert res["max_normal_force_N"] == pytest.approx(mat.hertz_max_force(m, R, e_star, 1.0), rel=3e-3)


@pytest.mark.parametrize("e", [0.2, 0.5, 0.9])
@pytest.mark.parametrize("speed", [0.05, 1.0, 20.0])
def test_hertz_mindlin_restitution_equals_input(e, speed):
    res = simulate_collision(CollisionSpec(target="wall", restitution=e, friction=0.5, speed=speed))
    assert res["restitution_normal"] == pytest.approx(e, abs=0.005)


def test_hertz_history_normal_force_equals_hertz_for_paper_stiffness():
    """k_n = 4G/(3(1-ν)) makes the gran/hertz/history elastic force the Hertz force (4/3)E*√Rδ^1.5."""
    kn, _ = mat.hertz_history_stiffness(E, NU)
    e_star = mat.effective_modulus(E, NU, E, NU)
    assert 0.75 * kn == pytest.approx(e_star, rel=1e-12)


def test_hertz_history_funnel_damping_is_far_from_the_restitution():
    """The LAMMPS-funnel γ_n (kept as materials.funnel_gamma_n, no longer used) is exact for a linear
    spring of stiffness k_n only. In gran/hertz/history both the spring and the dashpot are scaled
    by a = sqrt(δR*), so collisions are much less damped than the input e (0.956 for e = 0.5:
    docs/physics.md); the calibrated default rebounds with the input (tests/test_restitution.py)."""
    kn, _ = mat.hertz_history_stiffness(E, NU)
    funnel = mat.funnel_gamma_n(kn, 0.5, mat.sphere_mass(2 * R, RHO))
    res = simulate_collision(
        CollisionSpec(target="sphere", law="hertz_history", restitution=0.5, speed=1.0, gamma_n=funnel)
    )
    assert res["restitution_normal"] == pytest.approx(0.956, abs=2e-3)
    default = simulate_collision(CollisionSpec(target="sphere", law="hertz_history", restitution=0.5, speed=1.0))
    assert default["restitution_normal"] == pytest.approx(0.5, abs=2e-3)
    # explicit γ_n: a larger one damps more
    res2 = simulate_collision(
        CollisionSpec(target="sphere", law="hertz_history", restitution=0.5, speed=1.0, gamma_n=20 * funnel)
    )
    assert res2["restitution_normal"] < res["restitution_normal"]


def test_hertz_history_kt_zero_is_refused_with_the_range():
    """kt = 0: gran/hertz/history's Coulomb rescale divides by kt (LAMMPS: 0/0 in the stored
    displacement; ab06e25's kernel zeroed the tangential force instead of capping it at μ|F_n|),
    so it is refused with the allowed range, in a scenario, in collide and in the library."""
    from hopperflow.model.scenario import ScenarioError, load_scenario

    with pytest.raises(ScenarioError, match=r"contact\.kt = 0.*kt > 0 Pa"):
        load_scenario("quick", ["contact.law=hertz_history", "contact.kt=0"])
    with pytest.raises(ScenarioError, match=r"contact\.kt = -1"):
        load_scenario("quick", ["contact.law=hertz_history", "contact.kt=-1"])
    assert load_scenario("quick", ["contact.law=hertz_history", "contact.kt=1e6"]).contact.kt == 1e6
    with pytest.raises(ValueError, match=r"--kt = 0.0 .* > 0 Pa"):
        simulate_collision(CollisionSpec(law="hertz_history", kt=0.0))
    with pytest.raises(ValueError, match="kt > 0"):
        mat.law_parameters(
            "hertz_history",
            mat.MaterialPair(E, NU, 0.5, 0.5, E, NU),
            constants=mat.HertzHistoryConstants(kt=0.0, gamma_n=1.0),
        )


def test_oblique_sticking_impact_conserves_angular_momentum_about_contact():
    """With μ large the tangential impulse spins the sphere; angular momentum about the contact
    point is conserved in an impact on a fixed wall: m v_t R + I ω is the same before and after."""
    res = simulate_collision(CollisionSpec(target="wall", restitution=0.8, friction=10.0, speed=1.0, angle_deg=30))
    m = mat.sphere_mass(2 * R, RHO)
    inertia = 0.4 * m * R * R
    L0 = m * res["incident_tangential_velocity_m_s"] * R
    L1 = m * res["rebound_tangential_velocity_m_s"] * R + inertia * res["rebound_angular_velocity_rad_s"]
    assert L1 == pytest.approx(L0, rel=2e-3)
    assert res["rebound_tangential_velocity_m_s"] < res["incident_tangential_velocity_m_s"]


def test_sliding_impact_obeys_coulomb_impulse():
    """Sliding throughout (μ small): the tangential impulse is μ times the normal impulse."""
    mu = 0.05
    res = simulate_collision(CollisionSpec(target="wall", restitution=1.0, friction=mu, speed=1.0, angle_deg=60))
    dvt = res["incident_tangential_velocity_m_s"] - res["rebound_tangential_velocity_m_s"]
    dvn = res["incident_normal_velocity_m_s"] + res["rebound_normal_velocity_m_s"]
    assert dvt == pytest.approx(mu * dvn, rel=2e-2)


def _random_contacts(rng, m=200):
    n = rng.normal(size=(m, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    delta = rng.uniform(1e-5, 2e-3, m)
    v = rng.normal(size=(m, 3))
    hist = rng.normal(scale=1e-4, size=(m, 3))
    hist -= np.sum(hist * n, axis=1, keepdims=True) * n
    return n, delta, v, hist


@pytest.mark.parametrize("law", ["hertz_history", "hertz_mindlin"])
@pytest.mark.parametrize("mu", [0.05, 76.0])
def test_compiled_law_matches_numpy_reference(law, mu):
    rng = np.random.default_rng(3)
    n, delta, v, hist = _random_contacts(rng)
    kn, _ = mat.hertz_history_stiffness(E, NU)
    lp = mat.law_parameters(
        law,
        mat.MaterialPair(E, NU, 0.5, mu, E, NU),
        constants=mat.HertzHistoryConstants(gamma_n=mat.funnel_gamma_n(kn, 0.5, 1.5)),
    )
    p = lp.pack()
    params = dict(
        kn=lp.kn,
        kt=lp.kt,
        gamma_n=lp.gamma_n,
        gamma_t=lp.gamma_t,
        e_star=lp.e_star,
        g_star=lp.g_star,
        beta=lp.beta,
        mu=mu,
    )
    f_ref, ft_ref, s_ref, fn_ref = reference_contact_force(law, params, Contacts(n, delta, 0.025, 0.8, v, hist), 1e-4)
    for k in range(len(delta)):
        out = contact_force(
            int(p[0]), p[1], p[2], p[3], p[4], p[5], p[6], p[7], *n[k], delta[k], 0.025, 0.8, *v[k], *hist[k], 1e-4
        )
        np.testing.assert_allclose(out[0:3], f_ref[k], rtol=1e-9, atol=1e-9 * abs(fn_ref[k]))
        np.testing.assert_allclose(out[3:6], ft_ref[k], rtol=1e-9, atol=1e-9 * abs(fn_ref[k]))
        np.testing.assert_allclose(out[6:9], s_ref[k], rtol=1e-8, atol=1e-15)
    # the Coulomb branch is exercised for small mu
    slid = np.linalg.norm(ft_ref, axis=1) >= mu * np.abs(fn_ref) * (1 - 1e-9)
    if mu < 1:
        assert slid.mean() > 0.5


def test_paper_gamma_formula_is_reported_not_used(tmp_path):
    """The paper's printed γ_n formula (units kg^½ Pa^½, docs/spec.md §3.1) is kept for reference, but the
    γ_n that the engines get for the paper preset — native kernels and LAMMPS deck — is the
    calibrated one, not the paper's value."""
    from hopperflow.engines.lammps import write_deck
    from hopperflow.engines.native.simulation import law_constants
    from hopperflow.model.contact.calibration import (
        reference_impacts,
        scenario_law_parameters,
    )
    from hopperflow.model.scenario import load_scenario

    s = load_scenario("paper", ["engine.name=lammps"])
    assert s.contact.law == "hertz_history" and s.contact.gamma_n is None
    pp, pw = scenario_law_parameters(s)
    ref = reference_impacts(s)
    e = s.material.restitution
    for p, key in ((pp, "particle_particle"), (pw, "particle_wall")):
        m_eff, r_eff = ref[key]
        paper = mat.paper_gamma_n(p.kn, e, m_eff)
        assert paper > 0 and not math.isclose(p.gamma_n, paper, rel_tol=1e-3)
        assert p.gamma_n == pytest.approx(mat.hertz_history_gamma_n(p.kn, e, m_eff, r_eff, ref["speed_m_s"]), rel=1e-12)
    kp, kw = law_constants(s)
    assert kp[3] == pp.gamma_n and kw[3] == pw.gamma_n
    text = write_deck(s, tmp_path).read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("pair_style gran/hertz/history"))
    assert float(line.split()[4]) == pytest.approx(pp.gamma_n, rel=1e-11)
