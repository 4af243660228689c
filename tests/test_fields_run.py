"""Fields in a run (docs/fields.md, part 3): the [output] fields settings, their validation and the
files of a small native run."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from hopperflow.model.scenario import ScenarioError, load_scenario

SMALL = [
    "particles.count=400",
    "protocol.fill_time=1.0",
    "protocol.run_time=1.0",
    "hopper.cylinder_radius=0.5",
    "hopper.cylinder_height=1.5",
    "hopper.outlet_diameter=0.5",
    "output.fields=true",
    "output.fields_window=0.5",
    # the force balance is that of a static bed: the fill goes on until it has settled (after the
    # nominal 1 s the bed still moves, and walls + bottom read 1.5 % over the weight with two
    # threads, whose summation order gives another trajectory than one thread's)
    "protocol.settle_kinetic_energy=1e-5",
]


@pytest.mark.parametrize(
    "override, match",
    [
        ("output.fields_width=0.005", r"output.fields_width = 0.005 m: must be in \[0.01, 2\] m"),
        ("output.fields_width=2.5", r"output.fields_width = 2.5 m: must be in \[0.01, 2\] m"),
        ("output.fields_windows=[[0.5, 9.0]]", r"output.fields_windows\[0\] = \[0.5, 9\] s: .*run_time = 8 s"),
        ("output.fields_windows=[[0.6, 0.5]]", r"output.fields_windows\[0\]"),
    ],
)
def test_bad_field_settings_are_refused(override, match):
    with pytest.raises(ScenarioError, match=match):
        load_scenario("quick", ["output.fields=true", override])


def test_a_grid_of_more_than_ten_million_cells_is_refused():
    with pytest.raises(ScenarioError, match=r"output.fields_width = 0.011 m gives a grid of \d+ cells.*10000000"):
        load_scenario("paper", ["output.fields=true", "output.fields_kernel=lucy", "output.fields_width=0.011"])


def test_default_scenarios_are_unchanged():
    s = load_scenario("quick")
    assert "fields" not in s.to_dict()["output"]  # fingerprints of existing runs stay the same


@pytest.fixture(scope="module")
def fields_run(tmp_path_factory):
    from hopperflow.workflows.api import run_scenario

    out = tmp_path_factory.mktemp("fields") / "run"
    return out, run_scenario(load_scenario("quick", SMALL), out, resume=False)


def test_a_run_writes_fields_wall_stress_and_the_static_bed(fields_run):
    out, r = fields_run
    summary = json.loads((out / "summary.json").read_text())
    bal = summary["static_force_balance"]
    assert set(bal) >= {"weight_N", "walls_z_N", "bottom_z_N"} and bal["bottom_in_walls"] is False
    assert bal["walls_z_N"] + bal["bottom_z_N"] == pytest.approx(bal["weight_N"], rel=0.01)
    assert bal["walls_z_N"] > 0 and bal["bottom_z_N"] > 0
    assert "janssen" in summary  # here the bed does not reach the cylinder: the reason is given
    assert "error" in summary["janssen"] or "lambda_m" in summary["janssen"]
    for name in ("fill_end", "discharge_0_0.5", "discharge_0.5_1"):
        z = np.load(out / "fields" / f"{name}.npz")
        for k in ("r", "z", "phi", "vr", "vz", "sigma_rr", "sigma_zz", "sigma_rz", "sigma_tt", "temperature"):
            assert k in z.files
        assert z["phi"].shape == (len(z["r"]), len(z["z"]))
        assert (out / "fields" / f"{name}.vtu").stat().st_size > 0
        with open(out / f"wall_stress_{name}.csv") as fh:
            rows = list(csv.DictReader(fh))
        assert list(rows[0]) == ["s_m", "r_m", "z_m", "sigma_n_Pa", "tau_Pa"]
    # the static bed's CG mass is the bed's mass
    z = np.load(out / "fields" / "fill_end.npz")
    g = z["r"][1] - z["r"][0]
    area = 2 * np.pi * z["r"] * g
    area[0] = np.pi * (g / 2) ** 2
    cg_mass = float(np.sum(z["rho"] * area[:, None] * g))
    assert cg_mass == pytest.approx(bal["weight_N"] / 9.81, rel=0.01)
    assert float(z["sigma_zz"].min()) < 0  # compressed
    import meshio

    assert "phi" in meshio.read(out / "fields" / "fill_end.vtu").point_data
    # the discharge: grains fall through the outlet
    zd = np.load(out / "fields" / "discharge_0_0.5.npz")
    assert float(zd["vz"].min()) < -0.1
    ts = r.summary  # the time series gets the two columns
    assert ts["regime"]
    with open(out / "timeseries.csv") as fh:
        head = fh.readline().strip().split(",")
    assert head[-2:] == ["wall_force_z_N", "p_outlet_Pa"]
    data = np.genfromtxt(out / "timeseries.csv", delimiter=",", names=True)
    assert np.all(data["wall_force_z_N"] <= 0.0) and np.all(np.isfinite(data["p_outlet_Pa"]))
    assert data["p_outlet_Pa"][0] > 0
    # the figures: drawn by `hopperflow analyze RUN` (not by the run), every one with its file
    assert not list((out / "fields").glob("*.png"))
    from typer.testing import CliRunner

    from hopperflow.cli import app

    res = CliRunner().invoke(app, ["analyze", str(out)])
    assert res.exit_code == 0, res.output
    assert "field figures:" in res.output
    for png in ("map_fill_end", "map_discharge_0_0.5", "wall_stress", "outlet_pressure", "janssen"):
        assert (out / "fields" / f"{png}.png").stat().st_size > 1000, png
    # analyze: the case gets p_out/p_sat, and so does the criterion row
    from hopperflow.analysis import analyze

    an = analyze(out)
    case = an.results.cases[0]
    assert case.outlet_pressure_fraction is not None and case.outlet_pressure_fraction >= 0
    assert "outlet_pressure_fraction" in case.to_dict()
    from hopperflow.analysis.criterion import bed_height_criterion

    row = bed_height_criterion([case]).rows[0]
    assert row.outlet_pressure_fraction == case.outlet_pressure_fraction


def test_the_report_of_a_run_shows_the_fields(fields_run, tmp_path):
    """The report: an "Inside the flow" section with the field figures."""
    from hopperflow.present.report import write_report

    rp = write_report(fields_run[0], out_dir=tmp_path / "report")
    md = rp[1].read_text()
    assert "## Inside the flow" in md and "map_fill_end.png" in md and "janssen.png" in md


def test_fields_do_not_change_the_trajectory(tmp_path):
    """Sampling reads the state only: the time series with fields on is the one without, bit
    for bit, in every column both have."""
    from hopperflow.workflows.api import run_scenario

    base = [o for o in SMALL if not o.startswith("output.fields")]
    a = run_scenario(load_scenario("quick", base), tmp_path / "off", resume=False)
    b = run_scenario(load_scenario("quick", SMALL), tmp_path / "on", resume=False)
    ta, tb = a.output.timeseries, b.output.timeseries
    for k in ta:
        np.testing.assert_array_equal(np.asarray(ta[k]), np.asarray(tb[k]), err_msg=k)
    np.testing.assert_array_equal(a.output.final.positions, b.output.final.positions)


def test_orifice_fit_recovers_v0():
    from hopperflow.measure.fields_run import fit_orifice_profile

    r = np.linspace(0.0, 0.3, 31)
    v0, rms = fit_orifice_profile(r, -1.7 * np.sqrt(1 - (r / 0.3) ** 2), 0.3)
    assert v0 == pytest.approx(1.7, rel=1e-12) and rms < 1e-12
    v0, rms = fit_orifice_profile(r, -1.7 * np.ones_like(r), 0.3)  # a plug is not that profile
    assert v0 > 1.7 and rms > 0.05


def test_cg_mass_flux_of_a_plug_flow_is_rho_v_a():
    """A cubic lattice (spacing a) falling at speed u through the outlet plane: the CG mass
    flux ∫ ρ V_z dA across the plane is −(m/a³) u (N_columns a²), exactly up to the kernel
    quadrature."""
    from types import SimpleNamespace

    from hopperflow.measure.fields_run import FieldRecorder

    s = load_scenario("quick", SMALL)
    a, u = 0.1, 1.3
    ii, jj, kk = np.mgrid[-3:4, -3:4, -12:4]
    x = np.column_stack([ii.ravel(), jj.ravel(), kk.ravel()]) * a + [0.0, 0.0, -s.hopper.cone_height]
    cols = len(np.unique(ii.ravel() * 100 + jj.ravel()))
    n = len(x)
    m = 3000 * np.pi / 6 * (0.09) ** 3
    sim = SimpleNamespace(
        x=x, v=np.tile([0.0, 0.0, -u], (n, 1)), rad=np.full(n, 0.045), mass=np.full(n, m), alive=np.ones(n, np.uint8)
    )
    rec = FieldRecorder(s, None)
    rec._orifice_sample(sim, 0.0)
    flux = rec.orifice[0][4]
    assert flux == pytest.approx(-(m / a**3) * u * cols * a * a, rel=0.01)


@pytest.mark.slow
def test_orifice_identity_cg_flux_is_the_measured_flow_rate(tmp_path):
    """∫ ρ φ v_z dA across the outlet plane over the steady plateau, plus the pipe's change of
    stored mass, = the measured Q within 3 % (a steady discharge of 1200 spheres, fields at
    every row; measured 1.006 on the merged tree, whose plateau starts at the opening)."""
    from hopperflow.workflows.api import run_scenario

    s = load_scenario(
        "quick",
        [o for o in SMALL if o.split("=")[0] not in ("particles.count", "protocol.run_time")]
        + ["particles.count=1200", "protocol.run_time=2.0", "output.fields_interval=0.05"],
    )
    r = run_scenario(s, tmp_path / "run", resume=False)
    assert r.summary["regime"] == "steady"
    o = r.summary["orifice"]
    assert o["samples"] >= 20
    # mass conservation between the outlet plane and the pipe exit, where Q is counted: the plane's
    # CG flux plus what the pipe gave up over the window (the full pipe drains first at the opening)
    assert o["cg_mass_flux_kg_s"] + o["pipe_storage_kg_s"] == pytest.approx(o["measured_flow_rate_kg_s"], rel=0.03)
    assert 0.3 < o["v0_over_sqrt_gD"] < 3.0
    rows = (tmp_path / "run" / "orifice.csv").read_text().splitlines()
    assert rows[0] == "r_m,vz_m_s,phi" and len(rows) > 3


def _plug_fields(core_only: bool):
    """A lattice filling a silo of radius 1 m falling at 1 m/s (mass flow), or only its core
    r < 0.4 m falling while the rest rests (funnel flow)."""
    from hopperflow.measure.fields import GridBounds, fields_of

    a = 0.1
    ii, jj, kk = np.mgrid[-10:11, -10:11, 0:8]
    x = np.column_stack([ii.ravel(), jj.ravel(), kk.ravel()]) * a + [0.0, 0.0, 0.05]
    r = np.hypot(x[:, 0], x[:, 1])
    x = x[r < 0.95]
    r = r[r < 0.95]
    v = np.zeros_like(x)
    v[:, 2] = np.where(r < 0.4, -1.0, 0.0) if core_only else -1.0
    n = len(x)
    return fields_of(
        x,
        v,
        np.full(n, a),
        np.full(n, 3000 * np.pi / 6 * a**3),
        width=a,
        grid=GridBounds(r_max=1.3, z_range=(-0.3, 1.1)),
    )


def test_flow_pattern_mass_and_funnel():
    from hopperflow.measure.fields_run import flow_pattern
    from hopperflow.model.walls import silo_walls

    outline = silo_walls(1.0, 1.0, 0.2).outline
    m = flow_pattern(_plug_fields(False), outline, band=0.3, z_min=0.0)
    f = flow_pattern(_plug_fields(True), outline, band=0.3, z_min=0.0)
    assert m["pattern"] == "mass_flow" and m["stagnant_fraction"] < 0.05
    assert f["pattern"] == "funnel_flow" and f["stagnant_fraction"] > 0.6


def test_outlet_saturation_fraction_closed_form():
    """p̄_outlet / p_sat with p_sat = ρ_b g D / (4 μ_w K): a constant p_outlet = p_sat over the
    plateau gives 1 (with the fit's μ_w K), and Jaky's K without a fit."""
    from types import SimpleNamespace

    from hopperflow.analysis.saturation import outlet_saturation

    reg = SimpleNamespace(regime="steady", plateau_start_s=1.0, plateau_end_s=3.0, flow_end_s=4.0)
    summary = {"outlet_diameter_m": 0.5, "density_kg_m3": 3000.0, "packing_fraction": 0.6}
    summary["janssen"] = {"mu_wall": 0.3, "K": 0.8}
    p_sat = 1800.0 * 9.81 * 0.5 / (4 * 0.3 * 0.8)
    t = np.linspace(0.0, 5.0, 51)
    p = np.where((t >= 1.0) & (t <= 3.0), p_sat, 10 * p_sat)  # outside the plateau: ignored
    out = outlet_saturation({"time_s": t, "p_outlet_Pa": p}, summary, {}, reg)
    assert out["fraction"] == pytest.approx(1.0) and out["outlet_saturated"]
    del summary["janssen"]
    mat = {"material": {"friction": 0.5, "wall_friction": 0.4}}
    out = outlet_saturation({"time_s": t, "p_outlet_Pa": p}, summary, mat, reg)
    k = 1 - np.sin(np.arctan(0.5))
    assert out["p_sat_Pa"] == pytest.approx(1800.0 * 9.81 * 0.5 / (4 * 0.4 * k))
    assert outlet_saturation({"time_s": t}, summary, mat, reg) is None  # a run without fields


def test_a_resumed_run_keeps_the_static_bed_results(tmp_path):
    """Interrupted in the discharge (a checkpoint), then resumed: the summary still has the
    static bed's force balance measured before the interruption, and the fields."""
    from hopperflow.io import rundir
    from hopperflow.workflows.api import run_scenario

    s = load_scenario("quick", SMALL)

    class StopInDischarge:
        def update(self, **kw):
            if kw.get("phase") == "discharge" and kw.get("time", 0.0) > 0.3:
                rundir._state["flag"] = True

    try:
        with pytest.raises(rundir.Interrupted):
            run_scenario(s, tmp_path / "run", resume=False, progress=StopInDischarge())
    finally:
        rundir._state["flag"] = False
    assert (tmp_path / "run" / "checkpoint.npz").exists()
    r = run_scenario(s, tmp_path / "run")
    bal = r.summary["static_force_balance"]
    assert bal["walls_z_N"] + bal["bottom_z_N"] == pytest.approx(bal["weight_N"], rel=0.01)
    assert (tmp_path / "run" / "fields" / "fill_end.npz").exists()
    assert (tmp_path / "run" / "fields" / "discharge_0.5_1.npz").exists()
