"""Regime detection on synthetic discharges and on two short real runs of the native engine."""

import numpy as np
import pytest

from hopperflow.analysis.regime import classify_run

DT = 0.05
T = np.arange(1, 2001) * DT  # 100 s of record
MP = 1.0  # kg per particle


def discharge(rate, n0, seed=1):
    """Poisson discharge of particles of mass MP at rate(t) (kg/s), limited by the inventory n0."""
    rng = np.random.default_rng(seed)
    k = rng.poisson(np.clip(rate(T), 0, None) * DT / MP)
    out = np.minimum(np.cumsum(k), n0)
    return T, out * MP, n0 - out


def test_steady_with_transient_peak():
    rate = lambda t: 100 * (1 + 0.6 * np.exp(-t / 0.5))
    r = classify_run(*discharge(rate, 50_000), sample_interval=DT)
    assert r.regime == "steady", r.reason
    assert abs(r.steady_flow_rate_kg_s - 100) < 3 * r.steady_flow_rate_err_kg_s + 0.5
    assert 0 < r.steady_flow_rate_err_kg_s < 3
    assert r.peak_flow_rate_kg_s > 120 and r.peak_time_s < 1.0
    assert r.decay_time_s is None


def test_steady_then_empties_is_steady():
    # plateau for 60 s then the last 3000 kg run out exponentially (bed in the cone)
    rate = lambda t: 200 * np.where(t < 60, 1.0, np.exp(-(t - 60) / 5))
    r = classify_run(*discharge(rate, 13_000), sample_interval=DT)
    assert r.regime == "steady", r.reason
    assert r.steady_flow_rate_kg_s == pytest.approx(200, rel=0.03)


@pytest.mark.parametrize("tau", [4.0, 10.0, 25.0])
def test_exponential_decay_time_recovered(tau):
    n0 = 20_000
    rate = lambda t: n0 * MP / tau * np.exp(-t / tau)
    r = classify_run(*discharge(rate, n0, seed=3), sample_interval=DT)
    assert r.regime == "decaying", r.reason
    assert r.steady_flow_rate_kg_s is None
    assert r.decay_time_s == pytest.approx(tau, rel=0.1)
    assert r.decay_time_err_s is not None and r.decay_time_err_s < 0.1 * tau


def test_clogged_flow_stops_with_particles_left():
    rate = lambda t: 150 * (t < 30)
    r = classify_run(*discharge(rate, 30_000), sample_interval=DT)
    assert r.regime == "clogged"
    assert r.flow_stopped and r.particles_left > 20_000
    assert "left" in r.reason


def test_nothing_discharged_is_clogged():
    n = np.full(len(T), 5000)
    r = classify_run(T, np.zeros(len(T)), n, sample_interval=DT)
    assert r.regime == "clogged" and r.discharged_mass_kg == 0


def test_emptied_hopper_is_not_clogged():
    rate = lambda t: 300 * (t < 40)
    r = classify_run(*discharge(rate, 9000), sample_interval=DT)  # runs out at 30 s
    assert r.regime == "steady" and r.particles_left == 0


def test_to_dict_json_ready():
    rate = lambda t: 100 + 0 * t
    d = classify_run(*discharge(rate, 50_000), sample_interval=DT).to_dict()
    import json

    json.dumps(d)
    for key in (
        "regime",
        "steady_flow_rate_kg_s",
        "steady_flow_rate_err_kg_s",
        "peak_flow_rate_kg_s",
        "peak_time_s",
        "decay_time_s",
    ):
        assert key in d


# --------------------------------------------------------------------------- a short real run

REAL = [
    "particles.count=400",
    "hopper.cylinder_radius=0.6",
    "hopper.cone_height=0.4",
    "hopper.outlet_diameter=0.5",
    "hopper.outlet_length=0.1",
    "hopper.cylinder_height=1.0",
    "protocol.fill_time=0.8",
    "protocol.run_time=3.0",
    "protocol.clog_time=0.4",
    "output.sample_interval=0.05",
    "engine.threads=1",
    "output.vtk=false",
    "output.lammps_dump=false",
]


@pytest.fixture(scope="module")
def real_runs(tmp_path_factory):
    """Two short native discharges of the same tiny hopper: D/d = 5 (flows out) and D/d = 2.2
    (spheres of 0.227 m arch over the 0.5 m outlet)."""
    from hopperflow.model.scenario import load_scenario
    from hopperflow.workflows.api import run_scenario

    out = {}
    for name, extra in (
        ("flows", ["particles.diameter=0.1"]),
        ("arches", ["particles.diameter=0.227", "particles.count=150"]),
    ):
        d = tmp_path_factory.mktemp(name)
        out[name] = (d, run_scenario(load_scenario("quick", REAL + extra), d).summary)
    return out


def test_real_run_regimes(real_runs):
    """The classifier on real records: the wide outlet discharges (steady or decaying, never a clog),
    the narrow one arches (clogged with spheres left); summary.json and analyze agree, parameters
    included."""
    from hopperflow.analysis.runs import analyze_run, read_timeseries

    d, sm = real_runs["flows"]
    assert sm["regime"] in ("steady", "decaying"), sm["reason"]
    assert sm["discharged_mass_kg"] > 0.5 * sm["bed_mass_kg"]
    ts = read_timeseries(d / "timeseries.csv")
    assert ts["particles_in_hopper"][-1] < 0.5 * ts["particles_in_hopper"][0]
    d2, sm2 = real_runs["arches"]
    assert sm2["stop_reason"] == "no_flow" and sm2["regime"] == "clogged", sm2["reason"]
    assert sm2["particles_left"] > 0.05 * sm2["particles_initial"]
    for dd, s in ((d, sm), (d2, sm2)):
        rec = analyze_run(dd)
        assert rec.regime == s["regime"] and rec.discharge.regime_parameters == s["regime_parameters"]
        assert s["regime_parameters"]["clog_time_s"] == 0.4
