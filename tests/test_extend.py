"""The four "how to add" recipes of docs/INTERFACES.md, each done here by a toy that touches no
library module: a contact law (linear spring–dashpot), a wall shape (a flat-bottomed silo built
from elements), a measurement (mean particle speed) and an engine. Plus the layering rules:
the core never imports the layers above, plotting selects no backend, the Python API writes
nothing without an output directory."""

import importlib.util
import math
import os
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

import hopperflow as hf
from hopperflow.engines.base import EngineOutput
from hopperflow.engines.lammps.walls import wall_regions
from hopperflow.engines.native import kernels as K
from hopperflow.engines.native.simulation import LawSetup, Simulation
from hopperflow.engines.registry import available_engines, register_engine, unregister_engine
from hopperflow.io.particles import ParticleSet
from hopperflow.measure.registry import Measurement, register_measurement, unregister_measurement
from hopperflow.model.contact.registry import ContactLaw, get_law, register_law, unregister_law
from hopperflow.model.scenario import Material, ScenarioError, load_scenario
from hopperflow.model.timestep import choose_timestep
from hopperflow.model.walls import Disc, Rim, Segment, WallModel, hopper_walls, silo_walls

SRC = Path(__file__).resolve().parents[1] / "src" / "hopperflow"
TINY = [
    "particles.count=300",
    "hopper.cylinder_radius=0.6",
    "hopper.cone_height=0.4",
    "hopper.outlet_diameter=0.5",
    "hopper.outlet_length=0.1",
    "hopper.cylinder_height=1.0",
    "protocol.fill_time=0.6",
    "protocol.run_time=0.6",
    "output.sample_interval=0.05",
    "name='tiny'",
]


# --------------------------------------------------------------------------- a contact law


def _linear_force(law, p1, p2, p3, p4, p5, p6, mu, nx, ny, nz, delta, r_eff, m_eff, vx, vy, vz, sx, sy, sz, dt):
    """Linear spring–dashpot, frictionless: F_n = k_n δ − γ_n m* v_n (k_n = p1 N/m, γ_n = p2 1/s)."""
    vn = vx * nx + vy * ny + vz * nz
    fn = p1 * delta - p2 * m_eff * vn
    return fn * nx, fn * ny, fn * nz, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, fn


def _linear_reference(params, n, delta, r_eff, m_eff, vrel, hist, dt):
    vn = np.sum(vrel * n, axis=1)
    fn = params["kn"] * delta - params["gamma_n"] * m_eff * vn
    z = np.zeros_like(n)
    return fn[:, None] * n, z, z, fn


def _linear_law(kn=2.0e4, gamma_n=40.0) -> ContactLaw:
    return ContactLaw(
        name="linear_spring_dashpot",
        kernel_id=7,
        description="linear spring-dashpot (toy)",
        parameters=lambda pair, reference_mass=1.0, contact=None: dict(kn=kn, gamma_n=gamma_n, mu=pair.friction),
        pack=lambda p: np.array([7.0, p["kn"], p["gamma_n"], 0.0, 0.0, 0.0, 0.0, p["mu"]]),
        reference=_linear_reference,
        effective_modulus=lambda pair, contact=None: kn,  # only the order of magnitude matters for dt
        scalar=numba.njit(inline="always", error_model="numpy", fastmath=True)(_linear_force),
    )


@pytest.mark.slow  # compiles the kernels for the new law (about half a minute)
def test_add_a_contact_law_linear_spring_dashpot():
    law = register_law(_linear_law())
    try:
        # the scenario accepts the new name; an unknown one is still refused with the list
        s = load_scenario("quick", ["contact.law='linear_spring_dashpot'"])
        assert s.contact.law == "linear_spring_dashpot"
        with pytest.raises(ScenarioError, match="linear_spring_dashpot"):
            load_scenario("quick", ["contact.law='hooke'"])
        # reference twin = compiled scalar
        p = law.pack(law.parameters(Material().particle_pair()))
        n = np.array([[0.0, 0.0, 1.0]])
        f_ref = law.reference(
            dict(kn=p[1], gamma_n=p[2]),
            n,
            np.array([1e-3]),
            0.05,
            0.5,
            np.array([[0.0, 0.0, -1.0]]),
            np.zeros((1, 3)),
            1e-5,
        )[0]
        out = law.scalar(7, *p[1:8], 0.0, 0.0, 1.0, 1e-3, 0.05, 0.5, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1e-5)
        np.testing.assert_allclose(out[:3], f_ref[0], rtol=1e-12)
        # a head-on collision in the native kernels reproduces the analytic restitution
        setup = LawSetup.from_material("linear_spring_dashpot", Material())
        r, rho, v0 = 0.05, 3000.0, 0.5
        m = rho * math.pi / 6 * (2 * r) ** 3
        m_eff = 0.5 * m
        w0 = math.sqrt(setup.pp[1] / m_eff)
        zeta = setup.pp[2] / (2 * w0)
        e_exact = math.exp(-math.pi * zeta / math.sqrt(1 - zeta * zeta))
        dt = 2 * math.pi / w0 / 400
        box = np.array([[-1.0, 1.0], [-1.0, 1.0], [-1.0, 1.0]])
        p2 = ParticleSet(
            np.array([[-0.06, 0, 0], [0.06, 0, 0]]), np.full(2, 2 * r), rho, np.array([[v0, 0, 0], [-v0, 0, 0]])
        )
        sim = Simulation(p2, WallModel(()), setup, dt, box=box, gravity=np.zeros(3))
        assert sim.kernels is not K  # kernels compiled for the law's own scalar function
        sim.step(int(0.3 / dt))
        e = (sim.v[1, 0] - sim.v[0, 0]) / (2 * v0)
        assert e == pytest.approx(e_exact, rel=5e-3)
    finally:
        unregister_law(law.name)
    with pytest.raises(ValueError, match="hertz_mindlin"):
        get_law("linear_spring_dashpot")


@pytest.mark.slow  # compiles collide's integrator for the new law
@pytest.mark.parametrize("target", ["sphere", "wall"])
def test_collide_uses_a_registered_law_in_both_contacts(target):
    """collide with the toy law: the two-sphere contact goes through the shared pair kinematics
    (model/contact/pair.py), which must call the law's own scalar too, not the built-in dispatcher:
    the head-on rebound is the linear spring-dashpot's exp(−π ζ / sqrt(1 − ζ²))."""
    from hopperflow.engines.collide import CollisionSpec, simulate_collision

    kn, gamma_n = 2.0e4, 40.0
    law = register_law(_linear_law(kn, gamma_n))
    try:
        r, rho = 0.05, 3000.0
        m = rho * math.pi / 6 * (2 * r) ** 3
        m_eff = 0.5 * m if target == "sphere" else m
        w0 = math.sqrt(kn / m_eff)
        zeta = gamma_n / (2 * w0)
        e_exact = math.exp(-math.pi * zeta / math.sqrt(1 - zeta * zeta))
        res = simulate_collision(
            CollisionSpec(
                target=target, law=law.name, radius=r, density=rho, speed=1.0, timestep=2 * math.pi / w0 / 400
            )
        )
        assert res["separated"]
        assert res["restitution_normal"] == pytest.approx(e_exact, rel=5e-3)
        assert res["max_tangential_force_N"] == 0.0  # the toy is frictionless
    finally:
        unregister_law(law.name)


# --------------------------------------------------------------------------- a wall shape


def toy_silo(radius: float, height: float, outlet_diameter: float) -> WallModel:
    """A flat-bottomed silo, composed directly from elements (the recipe's builder)."""
    r0 = 0.5 * outlet_diameter
    return WallModel(
        (
            Segment("flat_bottom", r0, 0.0, radius, 0.0),
            Segment("cylinder", radius, 0.0, radius, height),
            Rim("outlet_edge", r0, 0.0, (0.0, 0.0), (1.0, 0.0)),
            Disc("bottom_cap", 0.0, r0, 1.0, removable=True),
            Disc("top_cover", height, radius, -1.0),
        ),
        ((r0, 0.0), (radius, 0.0), (radius, height)),
    )


def test_add_a_wall_shape_flat_bottomed_silo():
    model = toy_silo(0.5, 1.0, 0.3)
    assert model == silo_walls(0.5, 1.0, 0.3)  # the library's builder makes the same model
    ws = model.pack()
    assert ws.names[ws.cap_index] == "bottom_cap"
    # NumPy gap() of every element = the kernels' wall_gap on the packed rows
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.uniform(-0.5, 0.5, 300), rng.uniform(-0.5, 0.5, 300), rng.uniform(-0.1, 1.1, 300)])
    r = 0.05
    for e, el in enumerate(model.elements):
        valid, gap, normal = el.gap(pts[:, 0], pts[:, 1], pts[:, 2], r)
        for k in range(len(pts)):
            ok, g, nx, ny, nz = K.wall_gap(ws.elements, e, *pts[k], r)
            assert ok == valid[k]
            if ok:
                assert g == pytest.approx(gap[k], abs=1e-12)
                np.testing.assert_allclose([nx, ny, nz], normal[k], atol=1e-12)
    # the LAMMPS translation
    assert wall_regions(model) == [
        "region w_cyl cylinder z 0 0 0.5 0 1 side in units box open 1",
        "region w_cone cone z 0 0 0.15 0.5 -5e-07 0 side in units box open 1 open 2",
        "region hopper union 2 w_cyl w_cone",
    ]
    # a scenario-free simulation in it: the bed rests on the floor, then drains through the orifice
    s = load_scenario("quick")
    setup = LawSetup.from_scenario(s)
    dt = choose_timestep(s).dt
    g = np.mgrid[-0.3:0.3:0.11, -0.3:0.3:0.11, 0.1:0.6:0.11].reshape(3, -1).T
    g = g[np.hypot(g[:, 0], g[:, 1]) < 0.4]
    sim = Simulation(ParticleSet(g, np.full(len(g), 0.1), 3000.0), model, setup, dt, margin=0.1)
    for _ in range(6):
        sim.step(int(0.05 / dt))
        sim.full_rebuild()
    assert sim.n == len(g) and sim.x[:, 2].min() > 0.0  # held by the cap and the floor
    sim.wallset.set_cap(False)
    for _ in range(10):
        sim.step(int(0.05 / dt))
        sim.full_rebuild()
    assert 0 < int(sim.in_hopper().sum()) < len(g)  # some left through the orifice
    rho = np.hypot(sim.x[:, 0], sim.x[:, 1])
    assert np.all(rho < 0.5 + 0.01)


def test_hopper_walls_are_the_packed_layout():
    s = load_scenario("paper")
    m = hopper_walls(s.hopper)
    assert m.names == ["outlet_pipe", "cone", "cylinder", "pipe_exit_edge", "outlet_edge", "bottom_cap", "top_cover"]
    assert m.radius_at(-5.0) == pytest.approx(0.5 + (4.5 / 6.0) * 0.0 + (1.0 / 6.0) * 4.5)


# --------------------------------------------------------------------------- a measurement


def _mean_speed(sim) -> float:
    a = sim.in_hopper()
    return float(np.mean(np.linalg.norm(sim.v[a], axis=1))) if a.any() else 0.0


# the same on the LAMMPS side: an equal-style formula over what its setup lines define
# (region "above" = z >= z_exit is the deck's own; see hopperflow.measure.registry)
def _mean_speed_measurement() -> Measurement:
    return Measurement(
        "mean_speed_m_s",
        "m/s",
        "mean speed of the particles in the hopper",
        _mean_speed,
        "c_hf_mspd",
        lammps_setup=(
            "variable hf_spd atom sqrt(vx^2+vy^2+vz^2)",
            "compute hf_mspd all reduce/region above ave v_hf_spd",
        ),
    )


HAS_LAMMPS = importlib.util.find_spec("lammps") is not None


def _mean_speed_of(p: ParticleSet, z_exit: float) -> float:
    a = p.positions[:, 2] >= z_exit
    return float(np.mean(np.linalg.norm(p.velocities[a], axis=1)))


@pytest.mark.slow
def test_add_a_measurement_mean_speed_and_the_python_api(tmp_path, monkeypatch):
    register_measurement(_mean_speed_measurement())
    try:
        monkeypatch.chdir(tmp_path)
        r = hf.run(hf.load_scenario("quick", TINY))  # in memory: writes nothing
        assert list(tmp_path.iterdir()) == []
        assert r.summary["regime"] in ("steady", "decaying", "clogged", "empty", "too_short") or r.regime
        ts = r.timeseries
        assert "mean_speed_m_s" in ts and np.all(np.isfinite(ts["mean_speed_m_s"]))
        assert ts["mean_speed_m_s"].max() > 0.1  # the discharge moves
        assert len(r.bed) == 300
        # with an output directory: the standard files, with the new column after the built-in ones
        out = tmp_path / "run"
        r2 = hf.run(hf.load_scenario("quick", TINY), out_dir=out)
        header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
        assert header[-1] == "mean_speed_m_s" and header[0] == "time_s"
        np.testing.assert_array_equal(r2.timeseries["discharged_mass_kg"], ts["discharged_mass_kg"])
        if HAS_LAMMPS:  # the LAMMPS engine computes it too (its formula), roughly as native
            rl = hf.run(hf.load_scenario("quick", TINY + ["engine.name=lammps"]))
            nat, lam = ts["mean_speed_m_s"], rl.timeseries["mean_speed_m_s"]
            assert abs(np.mean(lam) - np.mean(nat)) < 0.3 * np.mean(nat), (np.mean(lam), np.mean(nat))
    finally:
        unregister_measurement("mean_speed_m_s")


@pytest.mark.lammps
@pytest.mark.skipif(not HAS_LAMMPS, reason="LAMMPS (lammps[mpi]) not installed")
def test_a_measurement_gets_its_lammps_column(tmp_path):
    """The toy measurement's LAMMPS formula becomes a column of the LAMMPS engine's time series
    (fill and discharge); a measurement without one is left out of them (a few seconds)."""
    register_measurement(_mean_speed_measurement())
    register_measurement(Measurement("native_only_1", "1", "a native-only toy", lambda sim: 1.0))
    try:
        s = hf.load_scenario("quick", TINY + ["engine.name=lammps"])
        r = hf.run(s, out_dir=tmp_path / "run")
        ts, fill = r.timeseries, r.fill_timeseries
        assert "native_only_1" not in ts and "native_only_1" not in fill
        v = ts["mean_speed_m_s"]
        assert len(v) == len(ts["time_s"]) > 5 and np.all(np.isfinite(v)) and v.max() > 0.1
        # the first row is the bed at the opening: the native formula on LAMMPS's bed dump
        assert v[0] == pytest.approx(_mean_speed_of(r.bed, s.hopper.z_exit), rel=1e-9, abs=1e-12)
        assert np.all(np.isfinite(fill["mean_speed_m_s"])) and fill["mean_speed_m_s"].max() > 0.1  # the waves fall
        header = (tmp_path / "run" / "timeseries.csv").read_text().splitlines()[0].split(",")
        assert header[-1] == "mean_speed_m_s" and "native_only_1" not in header
    finally:
        unregister_measurement("mean_speed_m_s")
        unregister_measurement("native_only_1")


def test_measurement_lammps_formula_in_the_deck(tmp_path):
    """Registered LAMMPS measurements: their setup lines and ``variable m_NAME`` in the deck,
    ``${m_NAME}`` and NAME appended to both ``fix print`` rows; read back by the title's names."""
    from hopperflow.engines.lammps.deck import write_deck
    from hopperflow.engines.lammps.engine import read_timeseries

    s = load_scenario("quick", TINY)
    plain = write_deck(s, tmp_path / "plain").path.read_text()
    register_measurement(_mean_speed_measurement())
    register_measurement(Measurement("native_only_1", "1", "a native-only toy", lambda sim: 1.0))
    try:
        text = write_deck(s, tmp_path / "deck").path.read_text()
    finally:
        unregister_measurement("mean_speed_m_s")
        unregister_measurement("native_only_1")
    assert "native_only_1" not in text
    for line in (*_mean_speed_measurement().lammps_setup, "variable m_mean_speed_m_s equal c_hf_mspd"):
        assert line in text.splitlines()
    prints = [x for x in text.splitlines() if x.startswith(("fix fts all print", "fix ts all print"))]
    assert len(prints) == 2
    for x in prints:
        assert '${nall} ${m_mean_speed_m_s}" file' in x and 'ovl atoms mean_speed_m_s"' in x
    # without it the deck is the built-in one
    assert "m_mean_speed" not in plain and 'ovl atoms"' in plain
    f = tmp_path / "ts.txt"
    f.write_text(
        "# time discharged_mass in_hopper ke ovl atoms mean_speed_m_s\n0 0 10 1 0 10 0.5\n0.1 1 9 2 0 10 0.7\n"
    )
    got = read_timeseries(f)
    np.testing.assert_array_equal(got["mean_speed_m_s"], [0.5, 0.7])
    assert list(got)[-1] == "mean_speed_m_s" and got["flow_rate_kg_s"][1] == pytest.approx(10.0)
    with pytest.raises(ValueError, match="letters, digits"):
        register_measurement(Measurement("bad-name", "1", "x", lammps="atoms"))
        try:
            write_deck(s, tmp_path / "bad")
        finally:
            unregister_measurement("bad-name")


# --------------------------------------------------------------------------- an engine


class ToyEngine:
    """Drains the requested particles at a constant rate (no physics)."""

    def run(self, scenario, out_dir, *, bed=None, progress=None) -> EngineOutput:
        n = scenario.particles.count
        d = scenario.particles.diameter
        m1 = scenario.particles.density * math.pi / 6 * d**3
        t = np.arange(0.0, scenario.protocol.run_time + 1e-9, scenario.output.sample_interval)
        left = np.maximum(n - np.floor(t / t[-1] * n * 0.8), 0)
        mass = (n - left) * m1
        q = np.concatenate([[0.0], np.diff(mass) / np.diff(t)])
        ts = dict(
            time_s=t,
            discharged_mass_kg=mass,
            flow_rate_kg_s=q,
            particles_in_hopper=left,
            kinetic_energy_J=np.zeros_like(t),
            max_overlap_ratio=np.zeros_like(t),
        )
        rng = np.random.default_rng(0)
        h = scenario.hopper
        pos = np.column_stack([rng.uniform(-0.2, 0.2, n), rng.uniform(-0.2, 0.2, n), rng.uniform(0, 0.5, n)])
        p = ParticleSet(pos, np.full(n, d), scenario.particles.density)
        info = dict(
            engine="toy",
            law=scenario.contact.law,
            timestep_s=1e-4,
            particles_requested=n,
            particles_inserted=n,
            simulated_time_s=float(t[-1]),
            wall_time_s=0.01,
            particle_steps=n,
            stop_reason="run_time",
            z_exit=h.z_exit,
        )
        return EngineOutput(ts, p, p.select(np.arange(n) < left[-1]), info)


def test_add_an_engine(tmp_path):
    register_engine("toy", ToyEngine(), "constant-rate toy")
    try:
        assert "toy" in available_engines()
        s = hf.load_scenario("quick", ["engine.name='toy'", "particles.count=200", "protocol.run_time=2.0"])
        r = hf.run(s)
        assert r.summary["engine"] == "toy" and r.summary["regime"]
        res = hf.run(s, out_dir=tmp_path / "run")
        assert (tmp_path / "run" / "summary.json").is_file() and res.summary["particles_inserted"] == 200
    finally:
        unregister_engine("toy")
    # an unregistered engine: refused by the run, naming the field, before anything is written
    s = load_scenario("quick", ["engine.name='toy'"])
    with pytest.raises(ScenarioError, match="engine.name"):
        hf.run(s, out_dir=tmp_path / "refused")
    assert not (tmp_path / "refused").exists()


def test_gpu_is_not_offered_until_it_exists():
    from hopperflow.engines import gpu

    assert ("gpu" in available_engines()) == callable(getattr(gpu, "run", None))


# --------------------------------------------------------------------------- layering


# the layer rule of the whole package: tests/test_layers.py


def test_cli_imports_the_study_commands_plainly():
    src = (SRC / "cli" / "commands.py").read_text()
    assert "except ImportError" not in src and "from . import study as cli_study" in src


def test_plotting_selects_no_backend():
    code = (
        "import sys, hopperflow.present.plots as p; assert 'matplotlib.pyplot' not in sys.modules; "
        "import matplotlib; print(matplotlib.rcParams._get_backend_or_none())"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(SRC.parent), "PATH": "/usr/bin:/bin"},
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() in ("None", "")  # nothing forced


def test_protocol_phases_and_stop_rules():
    from hopperflow.model.protocol import Discharge, Fill, Release, phases, reporters

    s = load_scenario("quick", ["protocol.clog_time=0.5", "protocol.run_time=3.0"])
    fill, rel, dis = phases(s)
    assert isinstance(fill, Fill) and isinstance(rel, Release) and isinstance(dis, Discharge)
    assert fill.duration == s.protocol.fill_time and phases(s, from_bed=True)[0].duration == 0.0
    assert dis.run_time == 3.0 and [r.reason for r in dis.stop_rules] == ["empty", "no_flow"]
    assert dis.stop_reason(1.0, 0, 0.9) == "empty"
    assert dis.stop_reason(1.0, 5, 0.4) == "no_flow"
    assert dis.stop_reason(1.0, 5, 0.6) == ""
    assert {r.name: r.clock for r in reporters(s)}["checkpoint"] == "wall"
    assert fill.cap == s.protocol.fill_cap and phases(s, from_bed=True)[0].cap == 0.0
    assert {r.name: r for r in reporters(s)}["timeseries"].every_steps(1e-3) == round(s.output.sample_interval / 1e-3)


def test_the_native_driver_runs_the_protocol_phases_it_is_given():
    """The native driver takes its fill and discharge from the Fill and Discharge phases (not
    from the scenario's fields): a shorter nominal fill with no extension and a discharge with a
    shorter run time and no stop rules are what it runs."""
    from dataclasses import replace

    from hopperflow.engines.native import driver
    from hopperflow.model.protocol import Discharge

    s = load_scenario("quick", TINY + ["protocol.run_time=2.0", "protocol.clog_time=0.1"])
    r = driver._Run(s, None, None, None)
    r.fill = replace(r.fill, duration=0.2, cap=0.2)
    r.fill_duration = 0.2
    r.discharge = Discharge(0.3, ())
    out = r.run()
    dt = out.info["timestep_s"]
    assert out.info["fill_time_s"] == pytest.approx(0.2, abs=dt)  # to the step
    assert out.info["simulated_time_s"] == pytest.approx(0.3, abs=dt)
    assert out.info["stop_reason"] == "run_time"
    assert out.fill_timeseries["time_s"][0] == pytest.approx(-0.2, abs=dt)


def _discharge_lines(text: str) -> list[str]:
    lines = text.splitlines()
    return lines[lines.index("unfix cap") :]


def test_lammps_deck_stop_rules_come_from_the_discharge_phase(tmp_path):
    """The deck's discharge loop is the Discharge phase's: its run_time, and each stop rule
    written by its translation (deck.STOP_RULES), not read from scenario.protocol."""
    from hopperflow.engines.lammps.deck import write_deck
    from hopperflow.model.protocol import Discharge, StopRule, phases

    s = load_scenario("quick", TINY + ["protocol.clog_time=0.2"])  # empty + no_flow in the scenario
    dt = choose_timestep(s).dt
    fill, rel, dis = phases(s)
    assert [r.reason for r in dis.stop_rules] == ["empty", "no_flow"]
    # a Discharge with no rules: one run of run_time, no stop-rule halt, check or jump
    none = _discharge_lines(write_deck(s, tmp_path / "a", protocol=(fill, rel, Discharge(0.3, ()))).path.read_text())
    steps = max(1, round(0.3 / dt))
    # (every run goes in chunks, deck.chunk_steps: ``include chunk_discharge.in`` runs to hftgt)
    assert f"variable hftgt equal {steps}" in none and "include chunk_discharge.in" in none
    assert not [x for x in none if "jump" in x or "fix empty" in x or "print empty" in x or "print no_flow" in x]
    assert [x for x in none if " halt " in x] == [x for x in none if x.startswith("fix overlap all halt")]  # health
    # the scenario's own phases: the no_flow segment loop of clog_time, and the empty halt
    text = _discharge_lines(write_deck(s, tmp_path / "b").path.read_text())
    seg = round(0.2 / dt)
    assert any(x.startswith("fix empty all halt") for x in text)
    assert (
        f"variable hftgt equal $((step+{seg})*((step+{seg})<{round(0.6 / dt)})+{round(0.6 / dt)}*((step+{seg})>={round(0.6 / dt)}):%.0f)"
        in text
    )
    assert any("print no_flow file stop_reason.txt" in x for x in text) and "jump SELF segment" in text
    # a no_flow rule of another window than protocol.clog_time: the phase's window rules
    other = Discharge(0.6, (StopRule("no_flow", 0.1),))
    text = _discharge_lines(write_deck(s, tmp_path / "c", protocol=(fill, rel, other)).path.read_text())
    assert any(f"(step+{round(0.1 / dt)})" in x for x in text) and not any("fix empty" in x for x in text)
    # a rule the deck cannot write: a clear error naming it
    with pytest.raises(ValueError, match="stop rule 'bogus'.*known: empty, no_flow"):
        write_deck(s, tmp_path / "d", protocol=(fill, rel, Discharge(0.6, (StopRule("bogus"),))))


# --------------------------------------------------------------------------- plugins

PLUGIN = """
from dataclasses import replace
from hopperflow.model.contact.registry import get_law, register_law
from hopperflow.measure.registry import Measurement, register_measurement

register_law(replace(get_law("hertz_mindlin"), name="plugin_law", description="from a plugin"))
register_measurement(Measurement("plugin_speed_m_s", "m/s", "from a plugin", lambda sim: 0.0))
"""


def _plugin_dist(root: Path, name: str, value: str) -> None:
    """An installed distribution (its dist-info on sys.path) naming ``value`` in the group."""
    info = root / f"{name}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[hopperflow.plugins]\n{name} = {value}\n")


def test_a_plugin_package_adds_a_law_that_the_cli_and_the_scenario_accept(tmp_path):
    """An installed package naming a module in the ``hopperflow.plugins`` entry points adds its
    law (a --law choice of the CLI, a valid contact.law) and its measurement (a column), without
    editing hopperflow; a broken plugin is one warning line and hopperflow goes on."""
    (tmp_path / "toyplug.py").write_text(PLUGIN)
    _plugin_dist(tmp_path, "toyplug", "toyplug")
    _plugin_dist(tmp_path, "brokenplug", "no_such_module_here")
    env = {"PYTHONPATH": f"{tmp_path}{os.pathsep}{SRC.parent}", "PATH": "/usr/bin:/bin", "COLUMNS": "200"}
    code = (
        "from hopperflow.model.scenario import load_scenario; from hopperflow.measure.registry import timeseries_columns; "
        "s = load_scenario('quick', [\"contact.law='plugin_law'\"]); print(s.contact.law); "
        "print('plugin_speed_m_s' in timeseries_columns())"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["plugin_law", "True"]
    warn = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(warn) == 1 and "brokenplug" in warn[0] and "skipped" in warn[0], r.stderr
    r = subprocess.run(
        [sys.executable, "-m", "hopperflow.cli", "collide", "--help"], capture_output=True, text=True, env=env
    )
    assert r.returncode == 0, r.stderr
    assert "plugin_law" in r.stdout
