"""Progress off a terminal (plain lines on a fake clock), progress.json, and `hopperflow status`
on a running, a finished and a killed run, and on a study."""

import io
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

from typer.testing import CliRunner

from hopperflow.cli import app
from hopperflow.present.progress import ProgressOutput, RunProgress, StudyProgress, run_status, study_status

ROOT = Path(__file__).resolve().parents[1]


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_plain_lines_every_30_s_and_at_each_phase_change(tmp_path):
    clock, out = FakeClock(), io.StringIO()  # a StringIO is not a terminal: plain lines
    with RunProgress("demo", out_dir=tmp_path, output=ProgressOutput(out, clock), run_time=10.0) as p:
        assert p.mode == "plain"
        for k in range(7):  # fill: an update every 10 wall s
            clock.t = 10.0 * k
            p.update(phase="fill", time=0.1 * k, end=1.0, particles=500, rate=2e6, discharged=0.0)
        for k in range(1, 8):  # discharge
            clock.t = 70.0 + 10.0 * k
            p.update(phase="discharge", time=0.5 * k, end=10.0, particles=500 - 20 * k, rate=2.5e6, discharged=2.0 * k)
    lines = out.getvalue().splitlines()
    # fill lines at 0 (phase start), 30, 60; discharge at 80 (phase change), 110, 140; the end
    assert len(lines) == 7, lines
    assert lines[0].startswith("[demo] fill t = 0.00 / 1.00 s")
    assert "discharge t = 0.50 / 10.00 s" in lines[3]
    last = lines[-1]
    assert last.startswith("finished: [demo] discharge t = 3.50 / 10.00 s")
    for field in ("360 left", "14.0 kg out", "Q = 4.00 kg/s", "2.50e6 p-steps/s", "wall 0:02:20", "ETA"):
        assert field in last, (field, last)
    # the ETA: 0.5 simulated s per 10 wall s in the discharge, 6.5 s to go → 130 s
    assert "ETA 0:02:10" in lines[5], lines[5]
    st = json.loads((tmp_path / "progress.json").read_text())
    assert st["state"] == "finished" and st["pid"] == os.getpid()
    assert st["phase"] == "discharge" and st["particles_left"] == 360
    assert abs(st["flow_rate_kg_s"] - 4.0) < 1e-12 and abs(st["discharged_mass_kg"] - 14.0) < 1e-12
    assert not list(tmp_path.glob(".*tmp"))  # the atomic write leaves no temporary behind


def test_interrupt_and_failure_are_recorded(tmp_path):
    for exc, state in ((KeyboardInterrupt, "interrupted"), (RuntimeError, "failed")):
        d = tmp_path / state
        try:
            with RunProgress("x", out_dir=d, output=ProgressOutput(io.StringIO())) as p:
                p.update(phase="fill", time=0.1, end=1.0, particles=3, rate=1.0)
                raise exc("boom")
        except exc:
            pass
        assert json.loads((d / "progress.json").read_text())["state"] == state
        assert run_status(d)["state"] == state


def test_study_plain_lines(tmp_path):
    clock, out = FakeClock(), io.StringIO()
    with StudyProgress("mini", tmp_path, output=ProgressOutput(out, clock), n_cases=2) as p:
        task = p.add_task("study mini", total=10.0, completed=0.0, cases="0/2 cases")
        clock.t = 5.0
        p.update(task, completed=1.0, description="Dd5 (fill t=0.10/1.00 s)")
        clock.t = 10.0
        p.update(task, completed=2.0, description="Dd5 (fill t=0.20/1.00 s)")  # < 30 s: no line
        clock.t = 20.0
        p.update(task, completed=5.0, cases="1/2 cases", description="running Dd7")
    lines = out.getvalue().splitlines()
    assert len(lines) == 4, lines
    assert "1/2 cases" in lines[2] and "running Dd7" in lines[2] and "50 %" in lines[2]
    assert "ETA 0:00:20" in lines[2]
    st = json.loads((tmp_path / "progress.json").read_text())
    assert st["kind"] == "study" and st["state"] == "finished" and st["cases_done"] == 1


_HOLDER = """
import sys, time
from hopperflow.present.progress import RunProgress
with RunProgress("held", out_dir=sys.argv[1], mode="off") as p:
    p.update(phase="discharge", time=0.5, end=2.0, particles=10, rate=1e5, discharged=1.0)
    print("ready", flush=True)
    time.sleep(120)
"""


def _status(path):
    r = CliRunner().invoke(app, ["status", str(path)])
    return r.exit_code, " ".join(r.output.split())  # a long path wraps


def test_status_running_finished_killed(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "scenario.toml").write_text('name = "held"\n')
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    proc = subprocess.Popen([sys.executable, "-c", _HOLDER, str(run)], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout.readline().strip() == "ready"
        code, text = _status(run)
        assert code == 0 and f"running (pid {proc.pid})" in text, text
        assert "t = 0.500 / 2.00 s" in text and "particles left: 10" in text
        os.kill(proc.pid, signal.SIGKILL)  # killed: no chance to record anything
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    code, text = _status(run)
    assert code == 1 and ": interrupted" in text and "is gone" in text, text
    (run / "summary.json").write_text(
        json.dumps({"regime": "steady", "steady_flow_rate_kg_s": 1.5, "wall_time_s": 12.0})
    )
    # a finished run has a whole time series too (docs/ranges.md: status reads what analyze reads)
    (run / "timeseries.csv").write_text("time_s,discharged_mass_kg,particles_in_hopper\n0.05,0.1,9\n")
    code, text = _status(run)
    assert code == 0 and ": finished" in text and "steady Q: 1.50 kg/s" in text, text
    # a study of the two: one finished case, one that never started
    study = tmp_path / "study"
    (study / "cases").mkdir(parents=True)
    run.rename(study / "cases" / "a")
    (study / "manifest.json").write_text(json.dumps({"cases": [{"name": "a"}, {"name": "b"}]}))
    st = study_status(study)
    assert st["counts"] == {"finished": 1, "not started": 1} and st["state"] == "interrupted"
    r = CliRunner().invoke(app, ["status", str(study), "--json"])
    assert json.loads(r.output)["cases"][0]["state"] == "finished"
    r = CliRunner().invoke(app, ["status", str(study)])
    assert all(len(ln) <= 80 for ln in r.output.splitlines())


def test_status_of_a_missing_dir_is_a_clear_error(tmp_path):
    code, text = _status(tmp_path / "nope")
    assert code == 2 and "no such directory" in text


def test_runner_writes_progress_json_without_a_display(tmp_path):
    """run_scenario records progress.json even when the caller passes no progress (study cases)."""
    from hopperflow.present.progress import track_run

    rec = []

    class Inner:
        def update(self, **kw):
            rec.append(kw)

    with track_run(Inner(), tmp_path) as p:
        p.update(phase="fill", time=0.1, end=1.0, particles=5, rate=10.0)
        st = json.loads((tmp_path / "progress.json").read_text())
        assert st["state"] == "running" and st["phase"] == "fill"
    assert rec and json.loads((tmp_path / "progress.json").read_text())["state"] == "finished"


def test_terminal_mode_draws_a_bar(tmp_path):
    out = io.StringIO()
    with RunProgress("bar", out_dir=tmp_path, output=ProgressOutput(out), mode="bar") as p:
        p.update(phase="discharge", time=1.0, end=2.0, particles=7, rate=3.0, discharged=0.5)
    assert "discharge" in out.getvalue() and "in hopper" in out.getvalue()
    assert json.loads((tmp_path / "progress.json").read_text())["state"] == "finished"
