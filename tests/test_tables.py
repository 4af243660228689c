"""Tables that read at 80 columns, piped or not: the study dry run and analyze; --wide, --json."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hopperflow.cli import app
from hopperflow.present.tables import Table, duration, sig

ROOT = Path(__file__).resolve().parents[1]


def test_sig_and_duration():
    assert [sig(x) for x in (4e5, 1.1e6, 53.6, 0.1, 1e-6, 4.4e-5, 12.5, 5.0, 0, None, 16200.0, 0.99999, 400.0)] == [
        "4.00e5",
        "1.10e6",
        "53.6",
        "0.100",
        "1.00e-6",
        "4.40e-5",
        "12.5",
        "5.00",
        "0",
        "-",
        "1.62e4",
        "1.00",
        "400",
    ]
    assert sig(300) == "300" and sig(16200) == "16200" and sig(400000) == "4.00e5"  # counts
    assert duration(53.6 * 86400) == "53.6 d" and duration(90) == "1.50 min" and duration(2.0) == "2.00 s"


def test_dry_run_fits_80_columns_piped(tmp_path):
    """Piped (a subprocess, not a terminal): every line <= 80 columns, nothing cut, every case
    and every engine's wall time present. An empty speed cache (not this machine's user cache,
    which a finished run fills): the table's speeds, so the figures below are fixed."""
    r = subprocess.run(
        [sys.executable, "-m", "hopperflow.cli", "study", "paper", "--dry-run"],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(ROOT / "src"), "COLUMNS": "80", "HOPPERFLOW_CACHE_DIR": str(tmp_path / "cache")},
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert max(len(ln) for ln in lines) <= 80, max(lines, key=len)
    assert "…" not in r.stdout
    for name in ("Dd5", "Dd20", "psd-32-75um-s3", "total"):
        assert sum(ln.startswith(name + " ") for ln in lines) == 2, name  # in both parts
    assert "4.00e5" in r.stdout and "1.10e8" in r.stdout and "53.6 d" in r.stdout
    for head in ("native wall", "gpu wall", "lammps wall", "dt [s]", "p-steps"):
        assert head in r.stdout


def test_dry_run_wide_and_json():
    run = CliRunner()
    r = run.invoke(app, ["study", "paper", "--dry-run", "--wide"])
    assert r.exit_code == 0 and max(len(ln) for ln in r.output.splitlines()) > 80
    r = run.invoke(app, ["study", "paper", "--dry-run", "--json"])
    d = json.loads(r.output)
    assert len(d["cases"]) == 13 and d["cases"][0]["particles_requested"] == 400000
    assert set(d["total"]["wall_time_s"]) == {"native", "gpu", "lammps"}


def test_table_splits_and_repeats_the_key_column():
    t = Table("t", ["name"] + [f"column{i}" for i in range(12)])
    t.add("row", *[f"{i}.00e5" for i in range(12)])
    text = t.render(80)
    assert max(len(ln) for ln in text.splitlines()) <= 80
    assert text.count("row ") >= 2 and "column11" in text


def test_analyze_tables_fit_and_json(tmp_path):
    from test_report import fake_case

    rng = np.random.default_rng(0)
    cases = []
    for ratio, steady in [(5, True), (8, True), (10, True), (20, False)]:
        s = fake_case(tmp_path / "cases" / f"Dd{ratio}", ratio, steady, rng)
        cases.append({"name": f"Dd{ratio}", "kind": "series", "diameter_ratio": ratio, "scenario": s.to_dict()})
    (tmp_path / "manifest.json").write_text(json.dumps({"name": "synthetic", "cases": cases}))
    r = CliRunner().invoke(app, ["analyze", str(tmp_path)])
    assert r.exit_code == 0, r.output
    body = [ln for ln in r.output.splitlines() if not ln.startswith("wrote ")]
    assert max(len(ln) for ln in body) <= 80, max(body, key=len)
    assert "Dd10" in r.output and "Beverloo" in r.output
    # a summary.json written by hand (or another tool) with a NaN in it
    sm = tmp_path / "cases" / "Dd8" / "summary.json"
    sm.write_text(json.dumps({**json.loads(sm.read_text()), "wall_time_s": float("nan")}))
    r = CliRunner().invoke(app, ["analyze", str(tmp_path), "--json"])
    # strict JSON, as analysis.json: no NaN / Infinity tokens (a clogged case has undefined values)
    data = json.loads(r.output, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c} in --json output"))
    assert data["kind"] == "study"
    assert data == json.loads((tmp_path / "analysis.json").read_text())


def test_dry_run_says_what_an_unsettled_fill_may_add():
    """The fill goes on past fill_time up to protocol.max_fill_time (default 3 × fill_time) while
    the bed has not settled: the dry run gives that extension's particle-steps, N_est × (cap −
    fill_time) / Δt per case, and says it."""
    from hopperflow.model.scenario import load_scenario
    from hopperflow.workflows.study import estimate_cost

    r = CliRunner().invoke(app, ["study", "paper-mini", "--dry-run", "--json"])
    d = json.loads(r.output)
    case = d["cases"][0]
    s = load_scenario("paper-mini")
    cost = estimate_cost(s.to_dict(), "x")
    cap_steps = math.ceil((s.protocol.fill_cap - s.protocol.fill_time) / cost.timestep_s)
    assert cost.fill_extension_particle_steps == cost.particles_estimate * cap_steps > 0
    assert case["fill_extension_particle_steps"] > 0
    assert d["total"]["fill_extension_particle_steps"] == pytest.approx(
        sum(c["fill_extension_particle_steps"] for c in d["cases"])
    )
    r = CliRunner().invoke(app, ["study", "paper-mini", "--dry-run"])
    assert "max_fill_time" in r.output and "more particle-steps" in r.output
