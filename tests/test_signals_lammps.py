"""Signals within seconds on the LAMMPS engine (issue 21 item 4; docs/lammps.md): SIGINT/SIGTERM stop a
LAMMPS run within 2 s of wall time in the driven fill, in the deck's discharge and in the scheduled
deck's fill, even when the next sample is minutes of wall time away (LAMMPS's ``fix hfstop`` looks for
the stop file every ~2e4 particle-steps); the checkpoint written at that step resumes bit for bit
(LAMMPS's restart file: the same atoms in the same order, the contact histories, the segment's
target; the split ``run`` is bit-identical to the unsplit one)."""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import time

import numpy as np
import pytest

pytestmark = [
    pytest.mark.lammps,
    pytest.mark.slow,  # whole (tiny) LAMMPS runs
    pytest.mark.skipif(importlib.util.find_spec("lammps") is None, reason="LAMMPS (lammps[mpi]) not installed"),
]

from hopperflow.engines import lammps  # noqa: E402
from hopperflow.engines.lammps import deck as D  # noqa: E402
from hopperflow.engines.lammps import engine as E  # noqa: E402
from hopperflow.io.particles import read_lammps_dump  # noqa: E402
from hopperflow.io.rundir import Interrupted, interrupt_guard  # noqa: E402
from hopperflow.model.scenario import load_scenario  # noqa: E402
from hopperflow.model.setup import as_setup  # noqa: E402
from hopperflow.present.progress import run_status  # noqa: E402
from hopperflow.workflows.api import run_scenario  # noqa: E402

TINY = [
    "particles.count=200",
    "hopper.cylinder_radius=0.6",
    "hopper.cone_height=0.4",
    "hopper.outlet_diameter=0.5",
    "hopper.outlet_length=0.1",
    "hopper.cylinder_height=1.0",
    "engine.name=lammps",
    "output.vtk=false",
    "output.lammps_dump=false",
    "name='sig'",
]
STOP_S = 2.0  # the bound: wall seconds from the signal to the stopped run


def scen(*extra):
    return load_scenario("quick", TINY + list(extra))


class SignalAt:
    """Progress sink that sends ``sig`` to this process at the ``skip``-th report of ``stage``
    (LAMMPS running, not starting) and records when."""

    def __init__(self, stage, sig=signal.SIGINT, skip=0):
        self.stage, self.sig, self.skip, self.sent = stage, sig, skip, None
        self.reports: list[dict] = []

    def update(self, **kw):
        self.reports.append(kw)
        if kw.get("stage") == self.stage and self.sent is None:
            if self.skip:
                self.skip -= 1
                return
            self.sent = time.perf_counter()
            os.kill(os.getpid(), self.sig)


def _state(run_dir):
    with np.load(run_dir / E.CHECKPOINT) as z:
        return json.loads(str(z["meta"]))["state"]


def _stop(run, sink):
    """Run ``run()`` under the CLI's signal guard until ``sink`` signals; wall s from the signal
    to the Interrupted, and its message."""
    with interrupt_guard():
        with pytest.raises(Interrupted) as err:
            run()
        stopped = time.perf_counter()
    assert sink.sent is not None, "no signal was sent"
    print(f"stopped {stopped - sink.sent:.3f} s after the signal: {err.value}")  # the measured latency (-s)
    return stopped - sink.sent, str(err.value)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_the_driven_fill_within_2_s_when_the_next_sample_is_minutes_away(tmp_path, sig):
    """Δt = 1e-7 s with 0.1 s samples: 1e6 steps, minutes of LAMMPS wall time, to the first sample.
    The signal (at the first progress report, LAMMPS stepping) stops the fill within 2 s, with
    a checkpoint at that step, inside the first sample; ``status`` says where the run was."""
    s = scen("protocol.timestep=1e-7", "protocol.fill_time=0.2", "protocol.run_time=0.2")
    s.output.sample_interval = 0.1
    sink = SignalAt("filling", sig)
    latency, msg = _stop(lambda: run_scenario(s, tmp_path, progress=sink), sink)
    assert latency < STOP_S, f"stopped {latency:.2f} s after the signal"
    st = _state(tmp_path)
    sample = round(0.1 / 1e-7)
    assert st["phase"] == "fill" and 0 < st["step"] < sample  # inside the first sample interval
    assert str(tmp_path / E.CHECKPOINT) in msg and "step" in msg
    # status: the phase, the simulated time of the total, the spheres, a resumable checkpoint
    r = sink.reports[-1]
    assert r["stage"] == "filling" and 0 < r["total_time"] <= st["step"] * 1e-7 + 1e-12
    assert r["total_end"] == pytest.approx(0.4) and r["particles"] == 200
    status = run_status(tmp_path)
    assert status["state"] == "interrupted" and status["resumable"]
    assert status["stage"] == "filling" and status["total_end_s"] == pytest.approx(0.4)


def test_signal_in_the_discharge_stops_within_2_s(tmp_path):
    """The discharge runs inside LAMMPS's own loop (discharge.in): the stop file ends its
    segment's run, the deck writes the checkpoint (phase discharge, the segment counter, m0)."""
    s = scen("protocol.timestep=1e-7", "protocol.fill_time=0.001", "protocol.max_fill_time=0.001")
    s.output.sample_interval = 0.1
    sink = SignalAt("discharging", signal.SIGTERM)
    latency, _ = _stop(lambda: run_scenario(s, tmp_path, progress=sink), sink)
    assert latency < STOP_S, f"stopped {latency:.2f} s after the signal"
    st = _state(tmp_path)
    assert st["phase"] == "discharge" and 0 < st["step"] < round(0.1 / 1e-7)
    assert st["seg"] == 1 and st["m0"] > 0


def test_interrupted_fill_and_discharge_resume_bit_for_bit(tmp_path, monkeypatch):
    """Stopped inside the driven fill, resumed, stopped inside the discharge, resumed: the run
    ends with the uninterrupted run's time series, bed and final particles, bit for bit."""
    monkeypatch.setattr(E, "POLL_S", 0.1)  # progress reports (and so the signals) inside the samples
    args = ("protocol.timestep=5e-6", "protocol.fill_time=0.3", "protocol.max_fill_time=0.3", "protocol.run_time=0.3")
    s = scen(*args)
    s.output.sample_interval = 0.1  # 20 000 steps per sample
    ref = run_scenario(s, tmp_path / "ref")
    run = tmp_path / "run"
    for stage, phase in (("filling", "fill"), ("discharging", "discharge")):
        sink = SignalAt(stage, skip=2)
        latency, _ = _stop(lambda sink=sink: run_scenario(s, run, progress=sink), sink)
        assert latency < STOP_S
        assert _state(run)["phase"] == phase
    out = run_scenario(s, run)
    assert not (run / E.CHECKPOINT).exists()
    assert (run / "timeseries.csv").read_text() == (tmp_path / "ref" / "timeseries.csv").read_text()
    assert (run / "fill_timeseries.csv").read_text() == (tmp_path / "ref" / "fill_timeseries.csv").read_text()
    for name in ("bed.dump", "final.dump"):
        a = read_lammps_dump(tmp_path / "ref" / "lammps" / name).particles
        b = read_lammps_dump(run / "lammps" / name).particles
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.velocities, b.velocities)
    assert out.summary["discharged_mass_kg"] == ref.summary["discharged_mass_kg"]
    assert out.summary["particles_inserted"] == ref.summary["particles_inserted"]
    assert len(list((run / "lammps").glob("log.part*.lammps"))) == 2  # the stopped parts' logs kept


def test_scheduled_deck_stops_and_resumes_bit_for_bit(tmp_path, monkeypatch):
    """The scheduled deck (``lmp -in in.hopper``, what --deck-only writes; a run from a bed runs the
    same way): stopped inside its fill, ``in.resume`` goes on from the restart file with the deck's
    variables (next wave, last wave time, no room, the segment's target) to the same end."""
    monkeypatch.setattr(E, "POLL_S", 0.1)
    s = as_setup(
        scen("protocol.timestep=5e-6", "protocol.fill_time=0.3", "protocol.max_fill_time=0.3", "protocol.run_time=0.1")
    )
    ref = lammps.run(s, tmp_path / "ref", fill="scheduled")
    sink = SignalAt("filling", signal.SIGINT, skip=2)
    latency, _ = _stop(lambda: lammps.run(s, tmp_path / "run", fill="scheduled", progress=sink), sink)
    assert latency < STOP_S
    st = D.read_checkpoint_state(tmp_path / "run" / "lammps" / D.CHECKPOINT_STATE)
    assert st["phase"] == "fill" and {"wk", "tlast", "noroom", "hftgt"} <= set(st)
    out = lammps.run(s, tmp_path / "run", fill="scheduled")
    assert "read_restart checkpoint.restart" in (tmp_path / "run" / "lammps" / D.RESUME_DECK).read_text()
    for col in ref.timeseries:
        np.testing.assert_array_equal(ref.timeseries[col], out.timeseries[col])
    np.testing.assert_array_equal(ref.final.positions, out.final.positions)
    np.testing.assert_array_equal(ref.bed.positions, out.bed.positions)


def test_resume_after_a_killed_resume_stays_bit_for_bit(tmp_path, monkeypatch):
    """A resumed run killed (``kill -9``: no new checkpoint) after it wrote rows past the
    checkpoint, the last one cut short: the next resume drops those rows and ends as the
    uninterrupted run. Mimicked by writing such rows after a stop inside the fill (rows the
    resumed run would otherwise take for repeats of its own and skip)."""
    monkeypatch.setattr(E, "POLL_S", 0.1)
    args = ("protocol.timestep=5e-6", "protocol.fill_time=0.3", "protocol.max_fill_time=0.3", "protocol.run_time=0.3")
    s = scen(*args)
    s.output.sample_interval = 0.1
    ref = run_scenario(s, tmp_path / "ref")
    run = tmp_path / "run"
    sink = SignalAt("filling", skip=2)
    _stop(lambda: run_scenario(s, run, progress=sink), sink)
    st = _state(run)
    assert st["phase"] == "fill" and st["step"] * 5e-6 < 0.1  # before the fill's second row (t = -0.2 s)
    with open(run / "lammps" / "fill_timeseries.txt", "a") as f:  # the killed attempt's rows
        f.write("-0.2 0 200 1.0 0.5 200\n-0.1 0 2")
    out = run_scenario(s, run)
    assert (run / "timeseries.csv").read_text() == (tmp_path / "ref" / "timeseries.csv").read_text()
    assert (run / "fill_timeseries.csv").read_text() == (tmp_path / "ref" / "fill_timeseries.csv").read_text()
    assert out.summary["discharged_mass_kg"] == ref.summary["discharged_mass_kg"]
