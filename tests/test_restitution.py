"""material.restitution means what it says for hertz_history too (docs/physics.md): γ_n is calibrated so
that a head-on impact at the reference speed rebounds with the input e, for particle–particle and
particle–wall; ``collide`` calibrates at its own impact; summary.json and the LAMMPS deck carry
the same constants. Tolerances: the calibration solves the continuous impact to rtol 1e-10;
``collide`` integrates it with velocity Verlet at Δt = t_c/400, whose damping force uses the
half-step velocity — measured deviation ≤ 4e-4 for e ∈ {0.2, 0.5, 0.9}, 0.05–20 m/s, so 2e-3
(5× that) fails on any real mis-calibration (the old recipe was off by 0.46)."""

import math

import pytest

from hopperflow.engines.collide import CollisionSpec, simulate_collision
from hopperflow.model import materials as mat
from hopperflow.model.contact.calibration import (
    effective_restitution,
    reference_impacts,
    scenario_law_parameters,
)
from hopperflow.model.scenario import load_scenario

E, NU, RHO, R = 7.1e7, 0.33, 3000.0, 0.05


@pytest.mark.parametrize("target", ["wall", "sphere"])
@pytest.mark.parametrize("e", [0.2, 0.5, 0.9])
@pytest.mark.parametrize("speed", [0.05, 1.0, 20.0])
def test_collide_hertz_history_rebounds_with_the_input_restitution(target, e, speed):
    res = simulate_collision(CollisionSpec(target=target, law="hertz_history", restitution=e, speed=speed))
    assert res["restitution_normal"] == pytest.approx(e, abs=2e-3)


def test_collide_cli_hertz_history_restitution():
    import json

    from typer.testing import CliRunner

    from hopperflow.cli import app

    r = CliRunner().invoke(app, ["collide", "--law", "hertz_history", "--target", "sphere", "--restitution", "0.5"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.output)["restitution_normal"] == pytest.approx(0.5, abs=2e-3)  # ab06e25: 0.956


def test_dimensionless_calibration_inverts():
    for e in (0.1, 0.5, 0.95):
        c = mat.hertz_history_damping_number(e)
        assert mat.hertz_history_restitution_of(c) == pytest.approx(e, abs=1e-9)
    assert mat.hertz_history_restitution_of(0.0) == 1.0
    # e depends on the impact only through c ∝ γ_n R*^(1/5) m*^(3/5) v^(1/5) k_n^(-3/5)
    kn = mat.hertz_history_stiffness(E, NU)[0]
    g = mat.hertz_history_gamma_n(kn, 0.5, 1.0, 0.01, 2.0)
    assert mat.hertz_history_effective_restitution(kn, g * 2**-0.2, 1.0, 0.01, 4.0) == pytest.approx(0.5, abs=1e-9)


def _measured(s, wall: bool, gamma_n: float) -> float:
    """Restitution of a head-on impact at the scenario's reference speed, measured with collide."""
    ref = reference_impacts(s)
    v = ref["speed_m_s"]
    res = simulate_collision(
        CollisionSpec(
            target="wall" if wall else "sphere",
            law="hertz_history",
            radius=0.5 * ref["diameter_m"],
            density=s.particles.density,
            youngs_modulus=s.material.youngs_modulus,
            poisson_ratio=s.material.poisson_ratio,
            restitution=s.material.restitution,
            friction=0.0,
            speed=v if wall else 0.5 * v,
            gamma_n=gamma_n,
        )
    )
    return res["restitution_normal"]


@pytest.mark.parametrize("over", [[], ["material.restitution=0.3", "material.wall_restitution=0.8"]])
def test_scenario_gamma_n_gives_the_input_e_at_the_reference_speed(over):
    s = load_scenario("quick", ["contact.law=hertz_history", *over])
    assert s.contact.law == "hertz_history"
    pp, pw = scenario_law_parameters(s)
    e_w = s.material.wall_restitution or s.material.restitution
    assert _measured(s, False, pp.gamma_n) == pytest.approx(s.material.restitution, abs=2e-3)
    assert _measured(s, True, pw.gamma_n) == pytest.approx(e_w, abs=2e-3)
    eff = effective_restitution(s)
    assert eff["particle_particle"] == pytest.approx(s.material.restitution, abs=1e-8)
    assert eff["particle_wall"] == pytest.approx(e_w, abs=1e-8)
    assert eff["gamma_n_source"] == "calibrated"
    assert pp.gamma_t == pytest.approx(0.5 * pp.gamma_n) and pw.gamma_t == pytest.approx(0.5 * pw.gamma_n)


def test_explicit_gamma_n_overrides_and_its_restitution_is_reported():
    s = load_scenario("quick", ["contact.law=hertz_history", "contact.gamma_n=5.0"])
    pp, pw = scenario_law_parameters(s)
    assert pp.gamma_n == pw.gamma_n == 5.0
    eff = effective_restitution(s)
    assert eff["gamma_n_source"] == "contact.gamma_n"
    assert eff["particle_particle"] == pytest.approx(_measured(s, False, 5.0), abs=2e-3)
    assert eff["particle_wall"] == pytest.approx(_measured(s, True, 5.0), abs=2e-3)
    assert eff["particle_wall"] < eff["particle_particle"] < 1.0  # the wall contact (m* = m) damps more


def test_summary_json_carries_the_effective_restitution(tmp_path):
    import json

    from hopperflow.workflows.api import run_scenario

    s = load_scenario(
        "quick",
        [
            "contact.law=hertz_history",
            "particles.count=60",
            "protocol.fill_time=0.3",
            "protocol.run_time=0.2",
            "engine.threads=1",
            "output.vtk=false",
            "output.lammps_dump=false",
            "material.wall_restitution=0.7",
        ],
    )
    run_scenario(s, tmp_path)
    eff = json.loads((tmp_path / "summary.json").read_text())["effective_restitution"]
    assert eff["particle_particle"] == pytest.approx(0.5, abs=1e-8)
    assert eff["particle_wall"] == pytest.approx(0.7, abs=1e-8)
    assert eff["reference_speed_m_s"] == pytest.approx(
        json.loads((tmp_path / "timestep.json").read_text())["reference_speed"]
    )


def test_native_and_lammps_deck_use_the_calibrated_gamma_n(tmp_path):
    from hopperflow.engines.lammps import write_deck
    from hopperflow.engines.native.simulation import law_constants

    s = load_scenario("quick", ["contact.law=hertz_history", "engine.name=lammps", "material.wall_restitution=0.7"])
    ref = reference_impacts(s)
    kn = mat.hertz_history_stiffness(s.material.youngs_modulus, s.material.poisson_ratio)[0]
    v = ref["speed_m_s"]
    g_pp = mat.hertz_history_gamma_n(kn, 0.5, *ref["particle_particle"], v)
    g_pw = mat.hertz_history_gamma_n(kn, 0.7, *ref["particle_wall"], v)
    assert not math.isclose(g_pp, g_pw, rel_tol=0.05)
    pp, pw = law_constants(s)
    assert pp[3] == pytest.approx(g_pp, rel=1e-9) and pw[3] == pytest.approx(g_pw, rel=1e-9)
    text = write_deck(s, tmp_path).read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("pair_style gran/hertz/history"))
    assert float(line.split()[4]) == pytest.approx(g_pp, rel=1e-9)  # kn kt γn γt μ dampflag
    assert float(line.split()[5]) == pytest.approx(0.5 * g_pp, rel=1e-9)
    wall = next(ln for ln in text.splitlines() if "wall/gran/region granular hertz" in ln)
    w = wall.split()
    assert float(w[w.index("hertz") + 2]) == pytest.approx(g_pw, rel=1e-9)  # hertz k_n γ_n


def test_polydisperse_reference_is_the_mean_sphere_and_the_range_is_reported():
    from hopperflow.model.psd import diameter_bounds, number_mean_diameter
    from hopperflow.model.scenario import PSD

    s = load_scenario("quick", ["contact.law=hertz_history"])
    s.particles.psd = PSD(kind="lognormal", median=0.1, gsd=1.3, min_diameter=0.06, max_diameter=0.16)
    ref = reference_impacts(s)
    assert ref["diameter_m"] == pytest.approx(number_mean_diameter(s.particles))
    eff = effective_restitution(s)
    assert eff["particle_particle"] == pytest.approx(0.5, abs=1e-8)
    lo_e, hi_e = eff["particle_particle_range"]  # [largest sphere, smallest sphere]
    assert lo_e < 0.5 < hi_e < 1.0
    dmin, _ = diameter_bounds(s.particles)
    pp, _ = scenario_law_parameters(s)
    m = mat.sphere_mass(dmin, s.particles.density)
    assert hi_e == pytest.approx(
        mat.hertz_history_effective_restitution(pp.kn, pp.gamma_n, m / 2, dmin / 4, ref["speed_m_s"]), rel=1e-12
    )
