"""One run, one regime (docs/physics.md): the runner's summary.json and ``hopperflow analyze`` classify
the same record with the same call and parameters, and ``hopperflow report`` never overwrites the
analysis.json that ``analyze`` wrote with chosen options."""

import json

import numpy as np
import pytest

from hopperflow.analysis.regime import classify_discharge
from hopperflow.analysis.runs import analyze, analyze_run
from hopperflow.engines.base import EngineOutput
from hopperflow.io.particles import ParticleSet, save_bed
from hopperflow.model.scenario import load_scenario
from hopperflow.workflows.runner import summarize, write_timeseries

DT = 0.05


def _record(tail_s: float, t_end: float = 30.0, rate: float = 0.3, n0: int = 10000, mp: float = 0.0015):
    """Steady Poisson discharge (kg/s) of particles of mass mp that stops ``tail_s`` before the end."""
    rng = np.random.default_rng(7)
    t = np.arange(0, round(t_end / DT) + 1) * DT
    k = rng.poisson(rate * DT / mp, len(t))
    k[0] = 0
    k[t > t_end - tail_s + 1e-9] = 0
    out = np.minimum(np.cumsum(k), n0 - 1000)
    m = out * mp
    q = np.concatenate([[0.0], np.diff(m) / DT])
    return {
        "time_s": t,
        "discharged_mass_kg": m,
        "flow_rate_kg_s": q,
        "particles_in_hopper": (n0 - out).astype(float),
        "kinetic_energy_J": np.zeros(len(t)),
        "max_overlap_ratio": np.zeros(len(t)),
    }


def _run_dir(tmp_path, ts, clog_time):
    s = load_scenario(
        "quick", [f"protocol.clog_time={clog_time}", f"output.sample_interval={DT}", "protocol.run_time=30.0"]
    )
    rng = np.random.default_rng(0)
    n = 400
    pos = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(0.1, 1.0, n)])
    bed = ParticleSet(pos, np.full(n, s.particles.diameter), np.full(n, s.particles.density))
    info = {
        "engine": "native",
        "timestep_s": 1e-4,
        "particles_requested": n,
        "particles_inserted": n,
        "simulated_time_s": float(ts["time_s"][-1]),
        "wall_time_s": 1.0,
        "particle_steps": 1,
        "stop_reason": "run_time",
    }
    out = EngineOutput(ts, bed, bed, info)
    summary = summarize(s, out, classify_discharge)
    tmp_path.mkdir(parents=True, exist_ok=True)
    s.write(tmp_path / "scenario.toml")
    write_timeseries(tmp_path / "timeseries.csv", ts)
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    save_bed(tmp_path / "bed.npz", bed)
    return summary


# tail 0.5 s < clog_time 2 s: ab06e25's summary said steady, its analysis clogged;
# tail 1.95 s (a LAMMPS no-flow stop checked per clog_time segment): summary steady, analysis clogged
@pytest.mark.parametrize("tail, expected", [(0.5, "steady"), (1.95, "clogged")])
def test_summary_and_analysis_agree_on_the_same_record(tmp_path, tail, expected):
    ts = _record(tail)
    summary = _run_dir(tmp_path, ts, clog_time=2.0)
    rec = analyze_run(tmp_path)
    assert summary["regime"] == rec.regime == expected, (summary["reason"], rec.discharge.reason)
    # the parameters are written next to the result, identical in both files
    assert summary["regime_parameters"] == rec.discharge.regime_parameters
    p = summary["regime_parameters"]
    assert p["clog_time_s"] == 2.0 and p["clog_window_s"] == pytest.approx(2.0 - 2 * DT)
    assert p["sample_interval_s"] == DT
    assert rec.summary_regime is None and "summary_regime" not in rec.to_dict()
    # the file written by analyze carries them too
    an = analyze(tmp_path)
    assert an.cases[0].discharge.regime_parameters == p
    assert json.loads((tmp_path / "analysis.json").read_text())["cases"][0]["regime_parameters"] == p


def test_analysis_flags_a_summary_that_disagrees(tmp_path):
    ts = _record(0.5)
    summary = _run_dir(tmp_path, ts, clog_time=2.0)
    summary["regime"] = "clogged"  # as an older version wrote it
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    rec = analyze_run(tmp_path)
    assert rec.regime == "steady" and rec.summary_regime == "clogged"
    assert rec.to_dict()["summary_regime"] == "clogged"
