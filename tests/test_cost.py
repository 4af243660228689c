"""Cost up front (docs/analysis.md): `run --dry-run` prints Δt, particle-steps and the wall time and
exits; the speed comes from this machine's cache once a run has finished here (and says where it
comes from); above 1 h a warning names the biggest cost driver; `status` shows the stage, the
simulated time of total and the ETA from the start."""

import json

import pytest
from typer.testing import CliRunner

from hopperflow.cli import app
from hopperflow.model.scenario import load_scenario
from hopperflow.workflows import cost
from hopperflow.workflows.study import THROUGHPUT_PARTICLE_STEPS_PER_S


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HOPPERFLOW_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache" / "speeds.json"


def test_dry_run_prints_the_cost_and_exits(tmp_path):
    out = tmp_path / "run"
    r = CliRunner().invoke(app, ["run", "quick", "--out", str(out), "--dry-run", "--threads", "1"])
    assert r.exit_code == 0, r.output
    c = cost.run_cost(load_scenario("quick", ["engine.threads=1"]))
    assert f"Δt = {c.timestep_s:.3g} s (auto)" in r.output
    assert f"{c.particle_steps:.3g} particle-steps" in r.output and "NOT measured on this machine" in r.output
    assert not out.exists()  # nothing run, nothing written
    # 3000 spheres of 1.57 kg through D = 0.7 m: Beverloo empties them in T_e = M/Q; the count falls
    # linearly from N to 0 over T_e and the run stops there (stop_when_empty)
    from hopperflow.analysis.beverloo import beverloo_flow_rate

    t_e = 3000 * 3000.0 * 3.14159265 / 6 * 0.1**3 / float(beverloo_flow_rate(0.7, 0.1, 1800.0, 0.58, 1.5))
    assert t_e < 8.0 and c.simulated_time_s == pytest.approx(2.0 + t_e)
    assert c.particle_steps == pytest.approx(3000 * (2.0 + t_e / 2) / c.timestep_s)
    assert c.wall_time_s == pytest.approx(c.particle_steps / THROUGHPUT_PARTICLE_STEPS_PER_S["native"])


def test_measured_speed_is_cached_per_machine_engine_and_threads(cache):
    s = load_scenario("quick", ["engine.threads=1"])
    cost.record_speed("native", 1, 3000, 1.2e6)
    cost.record_speed("native", 1, 2800, 1.6e6)
    cost.record_speed("native", 1, 400_000, 9.0e6)  # far from 3000 spheres: not used
    cost.record_speed("native", 4, 3000, 5.0e6)  # other thread count: not used
    c = cost.run_cost(s)
    assert c.speed_measured_here and c.speed_particle_steps_per_s == pytest.approx(1.4e6)
    assert "measured on this machine" in c.speed_source and "2 finished native run(s)" in c.speed_source
    assert c.wall_time_s == pytest.approx(c.particle_steps / 1.4e6)
    assert json.loads(cache.read_text())  # a plain JSON file
    # far from every cached count: the nearest one
    assert cost.measured_speed("native", 1, 10**6)[0] == pytest.approx(9.0e6)
    assert cost.measured_speed("lammps", 1, 3000) is None


def test_warning_above_an_hour_names_the_time_step():
    """A real-size funnel: 50 µm spheres of a stiff material, Δt ~ 1e-8 s."""
    s = load_scenario(
        "quick",
        [
            "particles.diameter=5e-5",
            "particles.count=2000",
            "material.youngs_modulus=7e10",
            "hopper.cylinder_radius=0.002",
            "hopper.cylinder_height=0.004",
            "hopper.cone_height=0.002",
            "hopper.outlet_diameter=0.001",
            "hopper.outlet_length=0.0005",
            "hopper.box_margin=0.0005",
        ],
    )
    c = cost.run_cost(s)
    assert c.timestep_s < 1e-7 and c.wall_time_s > 3600
    assert c.warning.startswith("WARNING: this run needs about")
    assert "biggest cost driver is the time step" in c.warning and "d = 5e-05 m" in c.warning
    assert "E = 7e+10 Pa" in c.warning
    assert c.warning in cost.cost_text(c)


def test_warning_above_an_hour_names_the_count():
    s = load_scenario("quick", ["particles.count=3000000", "hopper.cylinder_radius=20", "hopper.cylinder_height=20"])
    c = cost.run_cost(s)
    assert c.particles_estimate > c.steps and c.wall_time_s > 3600
    assert "biggest cost driver is the sphere count" in c.warning


def test_no_warning_below_an_hour():
    assert cost.run_cost(load_scenario("quick")).warning == ""


def test_status_shows_stage_total_and_eta(tmp_path):
    from hopperflow.present.progress import run_status
    from hopperflow.present.tables import status_text

    d = tmp_path / "r"
    d.mkdir()
    st = {
        "kind": "run",
        "state": "running",
        "phase": "fill",
        "stage": "settling",
        "time_s": 2.5,
        "end_s": 2.0,
        "total_time_s": 2.5,
        "total_end_s": 10.0,
        "particles_left": 3000,
        "wall_s": 60.0,
        "eta_s": 240.0,
    }
    (d / "progress.json").write_text(json.dumps(st))
    rs = run_status(d)
    rs.update(state="running", pid=1, message="")  # as while the run holds its lock
    text = status_text(rs)
    assert "phase settling: t = 2.50 / 2.00 s (run: 2.50 of 10.0 s simulated)" in text
    assert "ETA 0:04:00" in text and "particles left: 3000" in text


def test_study_dry_run_uses_this_machines_speed(tmp_path):
    """study --dry-run assumed the table's 9.5e6 particle-steps/s whatever the run; once a run
    has finished here it uses the measured speed, and says so."""
    from hopperflow.present.tables import dry_run_text
    from hopperflow.workflows.study import dry_run_data, load_study

    f = tmp_path / "s.toml"
    f.write_text('name = "s"\nbase = "quick"\nset = { "engine.threads" = 1 }\ndiameter_ratios = [5, 7]\n')
    before = dry_run_data(load_study(f), speed=cost.speed_for)
    assert before["cases"][0]["wall_time_s"]["native"] == pytest.approx(
        before["cases"][0]["particle_steps"] / THROUGHPUT_PARTICLE_STEPS_PER_S["native"]
    )
    cost.record_speed("native", 1, before["cases"][0]["particles_estimate"], 1.0e6)
    after = dry_run_data(load_study(f), speed=cost.speed_for)
    row = after["cases"][0]
    assert row["wall_time_s"]["native"] == pytest.approx(row["particle_steps"] / 1.0e6)
    assert after["throughput_particle_steps_per_s"]["native"] == pytest.approx(1.0e6)
    assert "measured on this machine" in dry_run_text(after, 200)
    r = CliRunner().invoke(app, ["study", str(f), "--dry-run"])  # the command passes it
    assert r.exit_code == 0 and "measured on this machine" in r.output, r.output


def test_speed_between_cached_counts_from_the_per_step_fit():
    """Small runs are slower per particle-step (a fixed cost per step): with runs of 300 and 1000
    spheres cached, a 3000-sphere run gets wall/step = t0 + N c from them, not 300's speed."""
    t0, c = 2e-4, 2e-7  # s per step, s per sphere-step
    for n in (300, 1000):
        cost.record_speed("native", 1, n, n / (t0 + n * c))
    v, src = cost.measured_speed("native", 1, 10_000)
    assert v == pytest.approx(10_000 / (t0 + 10_000 * c), rel=1e-6)
    assert "t0 + N c fitted to 2 finished native run(s) of 300–1000 spheres" in src
    assert "EXTRAPOLATED to 10000 spheres" in src and "hopperflow calibrate --counts 10000" in src


def test_within_three_times_the_largest_run_is_no_extrapolation():
    for n in (300, 1000):
        cost.record_speed("native", 1, n, 1e6)
    assert "EXTRAPOLATED" not in cost.measured_speed("native", 1, 2900)[1]


def test_calibrate_records_a_measured_speed_that_the_estimate_then_uses(cache):
    """`hopperflow calibrate` runs the quick preset at each count and records its speed; a run of a
    nearby count is then estimated from it ("... 1 calibration(s) of 200 spheres")."""
    r = CliRunner().invoke(app, ["calibrate", "--counts", "200", "--threads", "1"])
    assert r.exit_code == 0, r.output
    assert "200 spheres" in r.output and "particle-steps/s" in r.output
    rec = json.loads(cache.read_text())
    (key,) = rec
    assert key.endswith("/native/threads=1")
    (row,) = rec[key]
    assert row["source"] == "calibrate" and row["particles"] == 200 and row["speed"] > 0
    v, src = cost.measured_speed("native", 1, 300)
    assert v == row["speed"] and "0 finished run(s), 1 calibration(s) of 200 spheres" in src


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--counts", "5"], "counts = [5]: each must be an integer from 100 to 200000"),
        (["--counts", "1000,x"], "--counts = '1000,x': give integers"),
    ],
)
def test_calibrate_refuses_bad_input(args, says, cache):
    r = CliRunner().invoke(app, ["calibrate", *args])
    assert r.exit_code == 2 and says in r.output
    assert not cache.exists()
