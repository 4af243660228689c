"""`hopperflow init [PRESET] FILE.toml`: a complete, commented scenario that reads back unchanged."""

import tomllib

import pytest
from typer.testing import CliRunner

from hopperflow.cli import app
from hopperflow.model.scenario import PRESETS, Scenario, load_scenario
from hopperflow.present.init_scenario import describe


@pytest.mark.parametrize("preset", PRESETS)
def test_init_round_trips(tmp_path, preset):
    f = tmp_path / f"{preset}.toml"
    r = CliRunner().invoke(app, ["init", preset, str(f)])
    assert r.exit_code == 0, r.output
    assert load_scenario(str(f)) == load_scenario(preset)


def test_init_default_preset_and_every_field_documented(tmp_path):
    f = tmp_path / "s.toml"
    assert CliRunner().invoke(app, ["init", str(f)]).exit_code == 0
    text = f.read_text()
    assert load_scenario(str(f)) == load_scenario("quick")
    data = tomllib.loads(text)
    for sec, finfo in Scenario.model_fields.items():
        model = finfo.annotation
        if not hasattr(model, "model_fields"):
            continue
        for name, fi in model.model_fields.items():
            if name == "psd":
                assert "# [particles.psd]" in text
                continue
            assert describe(sec, name, fi), f"{sec}.{name} has no description"
            line = f"{name} = " if data.get(sec, {}).get(name) is not None else f"# {name} = "
            assert line in text, f"{sec}.{name}"
            idx = text.index(line, text.index(f"[{sec}]"))
            comment = text[:idx].rstrip("\n").rsplit("\n", 1)[-1]
            assert "default:" in comment and "type:" in comment, (sec, name, comment)
    assert "allowed: > -1, < 0.5" in text  # ranges come from the model's constraints


def test_init_refuses_to_overwrite_and_bad_preset(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("x")
    r = CliRunner().invoke(app, ["init", str(f)])
    assert r.exit_code == 2 and "exists" in r.output
    r = CliRunner().invoke(app, ["init", "nope", str(tmp_path / "t.toml")])
    assert r.exit_code == 2 and "unknown preset 'nope'" in r.output
