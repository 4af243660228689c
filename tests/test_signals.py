"""Signals within seconds (docs/analysis.md): the native step loop yields to the signal check every
~0.25 s of wall time inside a sample interval, so SIGINT/SIGTERM stop a run within 2 s in the fill
and in the discharge even when the next sample is minutes of wall time away; the checkpoint
written at that step resumes bit for bit."""

import json
import os
import signal
import threading
import time

import numpy as np
import pytest

from hopperflow.engines.native import driver
from hopperflow.io.rundir import Interrupted, interrupt_guard
from hopperflow.model.scenario import load_scenario
from hopperflow.workflows.api import run_scenario

pytestmark = pytest.mark.slow  # whole (tiny) runs of the engine

TINY = [
    "particles.count=200",
    "hopper.cylinder_radius=0.6",
    "hopper.cone_height=0.4",
    "hopper.outlet_diameter=0.5",
    "hopper.outlet_length=0.1",
    "hopper.cylinder_height=1.0",
    "engine.threads=1",
    "output.vtk=false",
    "output.lammps_dump=false",
    "name='sig'",
]


def scen(*extra):
    return load_scenario("quick", TINY + list(extra))


class SignalAt:
    """Progress sink that sends ``sig`` to this process at the first report in ``phase`` after
    ``skip`` reports of that phase, and records when."""

    def __init__(self, phase, sig=signal.SIGINT, skip=0):
        self.phase, self.sig, self.skip, self.sent = phase, sig, skip, None

    def update(self, **kw):
        if kw.get("phase") == self.phase and self.sent is None:
            if self.skip:
                self.skip -= 1
                return
            self.sent = time.perf_counter()
            os.kill(os.getpid(), self.sig)


def test_steps_in_chunks_are_bit_identical(monkeypatch):
    """One advance per sample or one advance per step: the same trajectory, bit for bit."""
    s = scen("protocol.fill_time=0.15", "protocol.run_time=0.1")
    monkeypatch.setattr(driver, "CHUNK_WALL_S", float("inf"))
    monkeypatch.setattr(driver, "FIRST_CHUNK_STEPS", 10**12)
    a = driver.run(s, None)
    monkeypatch.setattr(driver, "CHUNK_WALL_S", 1e-12)  # every step its own chunk
    monkeypatch.setattr(driver, "FIRST_CHUNK_STEPS", 3)
    b = driver.run(s, None)
    np.testing.assert_array_equal(a.final.positions, b.final.positions)
    np.testing.assert_array_equal(a.bed.positions, b.bed.positions)
    for col in a.timeseries:
        np.testing.assert_array_equal(a.timeseries[col], b.timeseries[col])


def _meta(run_dir):
    with np.load(run_dir / "checkpoint.npz") as z:
        return json.loads(str(z["meta"]))


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_within_2_s_when_the_next_sample_is_minutes_away(tmp_path, sig):
    """Δt = 1e-7 s with 0.05 s samples: 500 000 steps, minutes of wall time, between two samples.
    The signal stops the fill within 2 s, with a checkpoint at that step."""
    s = scen("protocol.timestep=1e-7", "protocol.fill_time=0.1", "protocol.run_time=0.1")
    timer = threading.Timer(1.5, os.kill, (os.getpid(), sig))
    with interrupt_guard():
        t0 = time.perf_counter()
        timer.start()
        with pytest.raises(Interrupted):
            run_scenario(s, tmp_path)
        stopped = time.perf_counter()
    timer.join()
    assert stopped - t0 - 1.5 < 2.0, stopped - t0
    m = _meta(tmp_path)
    assert m["phase"] == "fill" and m["sample_done"] > 0  # inside the first sample interval


def test_signal_in_the_discharge_stops_within_2_s(tmp_path):
    s = scen("protocol.timestep=1e-7", "protocol.fill_time=0.001", "protocol.max_fill_time=0.001")
    s.output.sample_interval = 0.05
    sink = SignalAt("discharge", signal.SIGTERM, skip=1)
    with interrupt_guard():
        with pytest.raises(Interrupted):
            run_scenario(s, tmp_path, progress=sink)
        stopped = time.perf_counter()
    assert sink.sent is not None and stopped - sink.sent < 2.0
    m = _meta(tmp_path)
    assert m["phase"] == "discharge" and m["sample_done"] > 0


def test_interrupted_inside_samples_resumes_bit_for_bit(tmp_path, monkeypatch):
    """Interrupted inside a sample interval of the fill, then inside one of the discharge: the
    resumed run ends with the uninterrupted run's time series and particles."""
    # every step its own chunk after the first 20, whatever this machine's speed: each interrupt
    # lands inside a sample (with chunks sized by wall time a fast machine stepped the whole
    # 5000-step interval in one chunk, and the interrupt fell on the sample's end)
    monkeypatch.setattr(driver, "CHUNK_WALL_S", 1e-9)
    s = scen("protocol.timestep=2e-5", "protocol.fill_time=0.1", "protocol.run_time=0.1", "protocol.max_fill_time=0.1")
    s.output.sample_interval = 0.1  # one sample (5000 steps) per phase: every interrupt lands inside one
    seen = []

    class Stages:
        def update(self, **kw):
            seen.append((kw["stage"], kw["total_time"], kw["total_end"]))

    ref = run_scenario(s, tmp_path / "ref", progress=Stages())
    # status' stage (compiling, filling, settling, discharging) and the run's simulated time of total
    stages = [st for st, _, _ in seen]
    assert stages[0] == "compiling" and "filling" in stages and stages[-1] == "discharging"
    assert seen[-1][1] == pytest.approx(seen[-1][2], abs=1e-3)  # the whole run done: 0.2 of 0.2 s
    run = tmp_path / "run"
    for phase in ("fill", "discharge"):
        with interrupt_guard():
            with pytest.raises(Interrupted):
                run_scenario(s, run, progress=SignalAt(phase, skip=2))
        m = _meta(run)
        assert m["phase"] == phase and m["sample_done"] > 0
    out = run_scenario(s, run)
    assert (run / "timeseries.csv").read_text() == (tmp_path / "ref" / "timeseries.csv").read_text()
    np.testing.assert_array_equal(out.summary["discharged_mass_kg"], ref.summary["discharged_mass_kg"])
    from hopperflow.io.particles import load_bed

    a, b = load_bed(tmp_path / "ref" / "bed.npz"), load_bed(run / "bed.npz")
    np.testing.assert_array_equal(a.positions, b.positions)


@pytest.mark.gpu
def test_gpu_steps_in_chunks_are_bit_identical():
    """The GPU engine runs the same driver: advance(12) = advance(5) + advance(7) on the device
    (numba's CUDA simulator here; benchmarks/gpu_check.sh-style on a GPU with HOPPERFLOW_GPU_DEVICE=1)."""
    pytest.importorskip("numba_cuda")
    from test_gpu import check

    r = check("chunks", "hertz_history", "24")
    assert r["steps"] == 12
