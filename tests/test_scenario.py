"""Scenario model: presets, overrides, TOML round trip, and every bad-input case (exit 2)."""

import pytest
from typer.testing import CliRunner

from hopperflow.cli import app
from hopperflow.model.scenario import PRESETS, ScenarioError, from_dict, load_scenario
from hopperflow.model.timestep import choose_timestep

runner = CliRunner()


@pytest.mark.parametrize("name", PRESETS)
def test_presets_load_and_round_trip(name, tmp_path):
    s = load_scenario(name)
    p = tmp_path / "s.toml"
    s.write(p)
    assert load_scenario(str(p)) == s


def test_paper_preset_is_the_papers_numbers():
    s = load_scenario("paper")
    assert s.particles.count == 400_000
    assert s.hopper.outlet_diameter / s.particles.diameter == pytest.approx(10)
    assert s.protocol.timestep == 1e-6 and s.protocol.fill_time == 10 and s.protocol.run_time == 100
    assert s.material.friction == 76 and s.contact.law == "hertz_history"
    assert (s.hopper.cylinder_radius, s.hopper.cylinder_height, s.hopper.cone_height, s.hopper.outlet_length) == (
        5.0,
        15.0,
        6.0,
        4.0,
    )


def test_overrides_reach_any_field():
    s = load_scenario(
        "quick", ["particles.count=123", "contact.law=hertz_history", "protocol.timestep=1e-5", "material.friction=0.3"]
    )
    assert (s.particles.count, s.contact.law, s.protocol.timestep, s.material.friction) == (
        123,
        "hertz_history",
        1e-5,
        0.3,
    )


BAD = [
    ("hopper.cylinder_radius=-1", "hopper.cylinder_radius"),
    ("particles.diameter=0", "particles.diameter"),
    ("hopper.outlet_diameter=3", "hopper.outlet_diameter"),
    ("hopper.outlet_diameter=0.05", "hopper.outlet_diameter"),
    ("material.restitution=1.5", "material.restitution"),
    ("protocol.insertion_packing=0.7", "protocol.insertion_packing"),
    ("material.poisson_ratio=0.5", "material.poisson_ratio"),
    ("material.poisson_ratio=-1.2", "material.poisson_ratio"),
    ("hopper.colour=1", "hopper.colour"),
    ("protocol.timestep=0.01", "protocol.timestep"),
    ("contact.law=hooke", "contact.law"),
    ("contact.kt=0", "contact.kt"),
]


@pytest.mark.parametrize("override,field", BAD)
def test_bad_input_is_refused_with_field_value_and_range(override, field):
    res = runner.invoke(app, ["run", "quick", "--set", override, "--out", "/nonexistent/never"])
    assert res.exit_code == 2, res.output
    assert field in res.output
    assert override.split("=")[1] in res.output
    assert "Traceback" not in res.output


def test_unstable_timestep_message_gives_safe_value():
    with pytest.raises(ScenarioError) as e:
        choose_timestep(load_scenario("quick", ["protocol.timestep=0.01"]))
    assert "stable limit" in str(e.value) and "auto" in str(e.value)
    forced = choose_timestep(load_scenario("quick", ["protocol.timestep=0.01", "protocol.force_timestep=true"]))
    assert forced.dt == 0.01


def test_unknown_file_and_bad_toml(tmp_path):
    res = runner.invoke(app, ["run", str(tmp_path / "missing.toml")])
    assert res.exit_code == 2 and "neither a preset" in res.output
    bad = tmp_path / "bad.toml"
    bad.write_text("[hopper\n")
    res = runner.invoke(app, ["run", str(bad)])
    assert res.exit_code == 2 and "not valid TOML" in res.output


def test_from_dict_names_nested_field():
    with pytest.raises(ScenarioError, match="particles.count"):
        from_dict({"particles": {"count": 0}})


def test_collide_cli_prints_json_and_refuses_bad_values():
    import json

    res = runner.invoke(app, ["collide", "--target", "sphere", "--speed", "2", "--restitution", "0.7"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    for key in (
        "contact_duration_s",
        "max_normal_force_N",
        "max_overlap_m",
        "restitution_normal",
        "rebound_normal_velocity_m_s",
        "rebound_tangential_velocity_m_s",
        "rebound_angular_velocity_rad_s",
        "rebound_angle_deg",
    ):
        assert key in out
    assert out["restitution_normal"] == pytest.approx(0.7, abs=0.01)
    res = runner.invoke(app, ["collide", "--poisson-ratio", "0.6"])
    assert res.exit_code == 2 and "poisson-ratio" in res.output
    res = runner.invoke(app, ["collide", "--rigid-wall", "--wall-youngs-modulus", "1e9"])
    assert res.exit_code == 2
