"""Contact models composed of sub-models — each sub-model's compiled scalar function
against its NumPy twin, the composition against the twins' composition, and the closed forms
(JKR and DMT pull-off, SJKR force, SDS rolling deceleration and stop distance, EPSD on an
incline, marshall twisting), plus the refusals of bad input."""

import math

import numba
import numpy as np
import pytest

from hopperflow.engines.collide import CollisionSpec, simulate_collision
from hopperflow.model.contact import submodels as S
from hopperflow.model.contact.model import N_HIST, ModelChoice, compile_model, reference_model
from hopperflow.model.contact.reference import Contacts

G = 9.81
E, NU = 1.0e7, 0.33


def _njit(f):
    return numba.njit(error_model="numpy")(f)


def _rng_contacts(rng, m=64):
    n = rng.normal(size=(m, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    delta = rng.uniform(1e-7, 2e-5, m)
    r_eff = rng.uniform(1e-3, 5e-3, m)
    m_eff = rng.uniform(1e-5, 1e-3, m)
    v = rng.normal(scale=0.05, size=(m, 3))
    w = rng.normal(scale=20.0, size=(m, 3))
    h = np.zeros((m, N_HIST))
    s = rng.normal(scale=1e-6, size=(m, 3))
    h[:, 0:3] = s - np.sum(s * n, axis=1, keepdims=True) * n
    h[:, 3] = rng.uniform(1e-5, 1e-4, m)
    h[:, 4:7] = rng.normal(scale=1e-7, size=(m, 3))
    h[:, 7] = rng.normal(scale=1e-3, size=m)
    return n, delta, r_eff, m_eff, v, w, h


@pytest.mark.parametrize("name", ["hooke", "hertz", "hertz/material", "dmt", "jkr"])
def test_normal_submodel_matches_its_numpy_twin(name):
    sm = S.get_submodel("normal", name)
    f = _njit(sm.scalar)
    rng = np.random.default_rng(1)
    delta = np.concatenate([rng.uniform(-5e-7, 3e-5, 40)]) if name == "jkr" else rng.uniform(0, 3e-5, 40)
    r = rng.uniform(1e-3, 5e-3, 40)
    c0, c1 = (5e6, 0.05) if name in ("dmt", "jkr") else (5e6, 0.0)
    got = np.array([f(c0, c1, d, rr) for d, rr in zip(delta, r)])
    ref = np.column_stack(sm.reference(c0, c1, delta, r))
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-15)


def test_jkr_contact_radius_solves_its_overlap_relation():
    sm = S.get_submodel("normal", "jkr")
    Es, gam, R = 5e6, 0.05, 2e-3
    for d in (-0.9 * abs(sm.separation(Es, gam, R)), 0.0, 1e-7, 1e-5):
        fne, a, _, fpo = sm.scalar(Es, gam, d, R)
        assert a * a / R - math.sqrt(4 * math.pi * gam * a / Es) == pytest.approx(d, abs=1e-15)
        assert fpo == pytest.approx(3 * math.pi * gam * R)


@pytest.mark.parametrize(
    "choice",
    [
        ModelChoice(),
        ModelChoice(
            "hooke",
            "velocity",
            "linear_history",
            "sds",
            "sds",
            "sjkr",
            values=dict(
                normal_stiffness=2e3,
                normal_damping=0.01,
                tangential_stiffness=1e3,
                rolling_stiffness=500.0,
                rolling_friction=0.1,
                twisting_stiffness=1e-6,
                twisting_friction=1e-4,
                cohesion_energy_density=1e4,
            ),
        ),
        ModelChoice(
            "hertz",
            "mass_velocity",
            "linear_nohistory",
            "epsd",
            "marshall",
            values=dict(normal_stiffness=5e6, normal_damping=30.0, rolling_friction=0.2),
        ),
        ModelChoice(
            "dmt",
            "viscoelastic",
            "mindlin_rescale",
            "none",
            "marshall",
            values=dict(surface_energy=0.05, normal_damping=1e4),
        ),
        ModelChoice(
            "jkr",
            "coeff_restitution",
            "mindlin",
            "sds",
            "none",
            values=dict(surface_energy=0.02, rolling_stiffness=100.0, rolling_friction=0.05),
        ),
        ModelChoice(
            "hertz/material", "tsuji", "mindlin", "none", "none", "sjkr", values=dict(cohesion_energy_density=2e4)
        ),
    ],
    ids=lambda c: "+".join(c.key()),
)
def test_composed_model_matches_the_composition_of_the_twins(choice):
    choice.validate()
    cm = choice.coefficients(E / (2 * (1 - NU**2)), E / (4 * (2 - NU) * (1 + NU)), 0.6, 0.4)
    f = compile_model(choice)

    @numba.njit
    def run(cm, n, delta, r, m, v, w, h, dt):
        out = np.zeros((len(delta), 10))
        for k in range(len(delta)):
            res = f(
                cm,
                n[k, 0],
                n[k, 1],
                n[k, 2],
                delta[k],
                r[k],
                m[k],
                v[k, 0],
                v[k, 1],
                v[k, 2],
                w[k, 0],
                w[k, 1],
                w[k, 2],
                h[k],
                dt,
            )
            for q in range(10):
                out[k, q] = res[q]
        return out

    rng = np.random.default_rng(7)
    n, delta, r, m, v, w, h = _rng_contacts(rng)
    dt = 1e-6
    h_native = h.copy()
    out = run(cm, n, delta, r, m, v, w, h_native, dt)
    F, Ft, tau, fn, h_ref = reference_model(choice, cm, Contacts(n, delta, r, m, v, h, w), dt)
    scale = np.abs(fn).max()
    np.testing.assert_allclose(out[:, 0:3], F, rtol=1e-9, atol=1e-12 * scale)
    np.testing.assert_allclose(out[:, 3:6], Ft, rtol=1e-9, atol=1e-12 * scale)
    np.testing.assert_allclose(out[:, 6:9], tau, rtol=1e-9, atol=1e-12 * scale * r.max())
    np.testing.assert_allclose(out[:, 9], fn, rtol=1e-9, atol=1e-12 * scale)
    np.testing.assert_allclose(h_native[:, :8], h_ref[:, :8], rtol=1e-9, atol=1e-18)
    assert choice.history_length() == sum(S.get_submodel(k, getattr(choice, k)).history for k in S.KINDS)


# --------------------------------------------------------------------------- closed forms


def _impact(target, normal, gamma=0.05):
    s = CollisionSpec(
        target=target,
        normal=normal,
        damping="coeff_restitution",
        restitution=1.0,
        surface_energy=gamma,
        radius=0.005,
        youngs_modulus=E,
        poisson_ratio=NU,
        speed=0.5,
    )
    return s, simulate_collision(s)


@pytest.mark.parametrize("target", ["sphere", "wall"])
def test_jkr_most_tensile_force_is_the_pull_off_force(target):
    s, r = _impact(target, "jkr")
    r_eff = 0.5 * s.radius if target == "sphere" else s.radius
    assert not r["stuck"] and r["separated"]
    assert r["min_normal_force_N"] == pytest.approx(-3 * math.pi * s.surface_energy * r_eff, rel=0.01)
    assert r["restitution_normal"] > 0.99  # undamped: only the JKR hysteresis is lost


@pytest.mark.parametrize("target", ["sphere", "wall"])
def test_dmt_most_tensile_force_is_the_pull_off_force(target):
    s, r = _impact(target, "dmt")
    r_eff = 0.5 * s.radius if target == "sphere" else s.radius
    assert r["min_normal_force_N"] == pytest.approx(-4 * math.pi * s.surface_energy * r_eff, rel=0.01)


def test_a_slow_jkr_impact_sticks():
    s = CollisionSpec(
        target="wall",
        normal="jkr",
        damping="coeff_restitution",
        restitution=0.3,
        surface_energy=0.5,
        radius=0.005,
        youngs_modulus=E,
        speed=0.005,
        duration=None,
    )
    r = simulate_collision(s)
    assert r["stuck"] and not r["separated"]


def _normal_force(f, cm, delta, r_eff):
    """F_n of the compiled model ``f`` at rest at overlap δ against a wall (n = +z)."""

    @numba.njit
    def call(cm, h):
        return f(cm, 0.0, 0.0, 1.0, delta, r_eff, 1e-4, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, h, 1e-6)[9]

    return call(cm, np.zeros(N_HIST))


def test_sjkr_force_is_k_coh_times_the_overlap_area():
    k_coh, R, delta = 3.0e4, 2e-3, 4e-6
    for normal, values in (("hooke", dict(normal_stiffness=1e3)), ("hertz/material", {})):
        wet = ModelChoice(
            normal, "coeff_restitution", "mindlin", cohesion="sjkr", values=dict(values, cohesion_energy_density=k_coh)
        ).validate()
        dry = ModelChoice(normal, "coeff_restitution", "mindlin", values=dict(values)).validate()
        n, z = np.array([[0.0, 0.0, 1.0]]), np.zeros((1, 3))
        fn = []
        for ch in (wet, dry):
            cm = ch.coefficients(5e6, 2e6, 0.5, 0.5)
            fn.append(_normal_force(compile_model(ch), cm, delta, R))
            assert reference_model(ch, cm, Contacts(n, np.array([delta]), R, 1e-4, z, np.zeros((1, N_HIST)), z), 1e-6)[
                3
            ][0] == pytest.approx(fn[-1], rel=1e-12)
        area = math.pi * 2.0 * R * delta  # the overlap circle, π a_o², a_o² = 2R*δ
        assert fn[1] - fn[0] == pytest.approx(k_coh * area, rel=1e-9)


def test_sds_rolling_decelerates_at_five_sevenths_mu_r_g_and_stops_at_the_closed_form_distance():
    V, mur = 0.2, 0.05
    s = CollisionSpec(
        target="wall",
        rolling="sds",
        rolling_friction=mur,
        rolling_stiffness=1e3,
        roll=True,
        speed=V,
        radius=0.005,
        youngs_modulus=E,
        restitution=0.5,
        friction=0.5,
    )
    r = simulate_collision(s)
    assert r["stopped"]
    assert r["rolling_deceleration_m_s2"] == pytest.approx(5.0 / 7.0 * mur * G, rel=0.02)
    assert r["stop_distance_m"] == pytest.approx(7.0 * V * V / (10.0 * mur * G), rel=0.03)


def test_without_rolling_resistance_the_sphere_keeps_rolling():
    s = CollisionSpec(target="wall", roll=True, speed=0.2, radius=0.005, youngs_modulus=E, duration=0.05)
    r = simulate_collision(s)
    assert not r["stopped"] and r["final_velocity_m_s"][0] == pytest.approx(0.2, rel=1e-3)


@pytest.mark.parametrize("ratio", [0.7, 1.4])
def test_epsd_on_an_incline_stays_below_mu_r_and_rolls_above(ratio):
    mur, T = 0.05, 0.2
    theta = math.atan(ratio * mur)
    # γ_r about half the critical damping of the rolling spring (k_r ≈ 3.6e-4 N m/rad here)
    s = CollisionSpec(
        target="wall",
        rolling="epsd",
        rolling_friction=mur,
        rolling_damping=5e-6,
        incline_deg=math.degrees(theta),
        radius=0.005,
        youngs_modulus=E,
        restitution=0.5,
        friction=0.5,
        duration=T,
    )
    r = simulate_collision(s)
    vx = r["final_velocity_m_s"][0]
    free = 5.0 / 7.0 * G * math.sin(theta) * T  # rolling with no resistance: speed after T
    if ratio < 1:  # only the elastic rotation of the rolling spring, no drift
        assert abs(vx) < 0.02 * free and r["distance_m"] < 0.02 * 0.5 * free * T
    else:
        assert vx > 0.5 * 5.0 / 7.0 * G * (math.sin(theta) - mur * math.cos(theta)) * T


def test_marshall_twisting_stops_a_spinning_sphere():
    base = dict(
        target="wall",
        twist=True,
        spin=10.0,
        radius=0.005,
        youngs_modulus=E,
        restitution=0.5,
        friction=0.5,
        duration=0.6,
    )
    spun = simulate_collision(CollisionSpec(**base, twisting="marshall"))
    free = simulate_collision(CollisionSpec(**base))
    # at the slip limit the twisting torque is μ_tw m g with μ_tw = (2/3) a μ, a the Hertz radius
    # of the resting sphere (3 m g R / (4 E*))^(1/3): ω falls linearly, to 0 at I ω0 / (μ_tw m g)
    R = base["radius"]
    m = 3000.0 * 4.0 / 3.0 * math.pi * R**3
    e_star = 1.0 / (2 * (1 - NU**2) / E)  # sphere and wall of the same material
    a = (3 * m * G * R / (4 * e_star)) ** (1 / 3)
    t_stop = 0.4 * m * R * R * 10.0 / (2.0 / 3.0 * a * 0.5 * m * G)
    assert spun["spin_stop_time_s"] == pytest.approx(t_stop, rel=0.03)
    assert abs(spun["final_spin_rad_s"]) < 0.05 * 10.0  # what is left is the twist spring's ringing
    assert free["final_spin_rad_s"] == pytest.approx(10.0, rel=1e-6) and free["spin_stop_time_s"] is None


# --------------------------------------------------------------------------- bad input


def test_an_unknown_submodel_lists_the_allowed_names():
    with pytest.raises(ValueError, match=r"contact.rolling = 'spring'.*'none', 'sds', 'epsd'"):
        ModelChoice(rolling="spring").validate()


def test_jkr_with_sjkr_is_refused_with_the_reason():
    with pytest.raises(ValueError, match=r"contact.cohesion = 'sjkr' with contact.normal = 'jkr'.*adhesive"):
        ModelChoice("jkr", cohesion="sjkr", values=dict(surface_energy=0.1, cohesion_energy_density=1e3)).validate()


def test_a_parameter_without_its_submodel_is_refused():
    with pytest.raises(ValueError, match=r"contact.rolling_friction = 0.1 is set but no chosen sub-model uses it.*sds"):
        ModelChoice(values=dict(rolling_friction=0.1)).validate()


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -0.1])
@pytest.mark.parametrize(
    "field,choice", [("surface_energy", dict(normal="dmt")), ("rolling_friction", dict(rolling="epsd"))]
)
def test_nan_inf_and_negative_values_are_refused_naming_the_field(bad, field, choice):
    with pytest.raises(ValueError, match=rf"contact.{field} = .* out of range"):
        ModelChoice(**choice, values={field: bad}).validate()
    with pytest.raises(ValueError, match=rf"--{field.replace('_', '-')} = "):
        CollisionSpec(**{k: v for k, v in choice.items()}, **{field: bad}).validate()


def test_a_missing_required_parameter_is_named():
    with pytest.raises(ValueError, match=r"contact.surface_energy is required by contact.normal = 'jkr'"):
        ModelChoice("jkr").validate()


# --------------------------------------------------------------------------- collide CLI


def _cli(*args):
    from typer.testing import CliRunner

    from hopperflow.cli import app

    return CliRunner().invoke(app, ["collide", *args])


def test_collide_roll_reports_the_deceleration_and_stop_distance():
    import json

    V, mur = 0.2, 0.05
    r = _cli(
        "--target",
        "wall",
        "--roll",
        "--speed",
        str(V),
        "--rolling",
        "sds",
        "--rolling-friction",
        str(mur),
        "--rolling-stiffness",
        "1000",
        "--radius",
        "0.005",
        "--youngs-modulus",
        "1e7",
    )
    assert r.exit_code == 0, r.output
    out = json.loads(r.output)
    assert out["rolling_deceleration_m_s2"] == pytest.approx(5 / 7 * mur * G, rel=0.02)
    assert out["stop_distance_m"] == pytest.approx(7 * V * V / (10 * mur * G), rel=0.03)


def test_collide_impact_reports_min_force_and_stuck():
    import json

    r = _cli("--target", "wall", "--radius", "0.005", "--youngs-modulus", "1e7", "--speed", "0.5")
    out = json.loads(r.output)
    assert r.exit_code == 0 and out["min_normal_force_N"] <= 0.0 < out["max_normal_force_N"] and out["stuck"] is False


@pytest.mark.parametrize(
    "args,message",
    [
        (["--rolling", "spring"], "--rolling = 'spring': expected one of 'none', 'sds', 'epsd'"),
        (["--normal", "jkr", "--surface-energy", "-1"], "--surface-energy = -1.0 is out of range"),
        (["--rolling", "epsd", "--rolling-friction", "inf"], "--rolling-friction = inf is out of range"),
        (
            ["--normal", "jkr", "--cohesion", "sjkr", "--surface-energy", "0.1", "--cohesion-energy-density", "10"],
            "--cohesion = 'sjkr' with --normal = 'jkr'",
        ),
        (["--rolling-friction", "0.1"], "--rolling-friction = 0.1 is set but no chosen sub-model uses it"),
        (
            ["--engine", "lammps", "--rolling", "epsd", "--rolling-friction", "0.1"],
            "contact.rolling = 'epsd': LAMMPS has no such sub-model",
        ),
        (
            ["--engine", "lammps", "--cohesion", "sjkr", "--cohesion-energy-density", "10"],
            "contact.cohesion = 'sjkr': LAMMPS has no such sub-model",
        ),
    ],
)
def test_collide_refuses_bad_submodel_input_with_exit_2(args, message):
    r = _cli(*args)
    assert r.exit_code == 2 and message in r.output, r.output


def test_a_preset_bed_history_loads_into_a_composed_model_and_back():
    from hopperflow.engines.native.simulation import history_rows

    h3 = np.array([[1e-6, -2e-6, 0.0], [0.0, 0.0, 0.0]])
    h9 = history_rows(h3, N_HIST)
    assert h9.shape == (2, N_HIST) and np.array_equal(h9[:, :3], h3) and list(h9[:, 8]) == [1.0, 0.0]
    assert np.array_equal(history_rows(h9, 3), h3)
    w3 = np.zeros((4, 7, 3))
    assert history_rows(w3, N_HIST).shape == (4, 7, N_HIST)


def test_the_lammps_deck_writes_the_composed_model_for_pairs_and_walls(tmp_path):
    from hopperflow.engines.lammps.deck import write_deck
    from hopperflow.model.scenario import load_scenario

    s = load_scenario(
        "quick",
        [
            "contact.normal=dmt",
            "contact.surface_energy=0.1",
            "contact.damping=velocity",
            "contact.rolling=sds",
            "contact.rolling_stiffness=100",
            "contact.rolling_friction=0.1",
            "material.wall_rolling_friction=0.3",
        ],
    )
    write_deck(s, tmp_path)
    deck = (tmp_path / "in.hopper").read_text().splitlines()
    pair = next(ln for ln in deck if ln.startswith("pair_coeff"))
    walls = next(ln for ln in deck if ln.startswith("fix walls"))
    assert pair.startswith("pair_coeff * * dmt ") and "damping velocity" in pair and "rolling sds 100.0 0.0 0.1" in pair
    assert "wall/gran/region granular dmt " in walls and "rolling sds 100.0 0.0 0.3" in walls  # the wall's mu_r
    s = load_scenario("quick", ["contact.rolling=epsd", "contact.rolling_friction=0.1"])
    with pytest.raises(ValueError, match="contact.rolling = 'epsd': LAMMPS has no such sub-model"):
        write_deck(s, tmp_path / "x")
