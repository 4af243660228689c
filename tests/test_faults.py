"""Reliability: run directories, runs that did not happen, faults and signals, hostile input.

One test per numbered item of the issue (test_item01 … test_item13). Behaviour about processes,
signals and files is tested with real subprocesses of the command line.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = {
    **os.environ,
    "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""),
    "COLUMNS": "200",
    "NUMBA_NUM_THREADS": "1",
}
TINY = {
    "particles.count": 300,
    "protocol.fill_time": 0.5,
    "protocol.run_time": 0.3,
    "engine.threads": 1,
    "output.vtk": "false",
    "output.lammps_dump": "false",
}
# a run that lasts several seconds (a long settle), checkpointing often
LONG = {**TINY, "protocol.fill_time": 3.0, "output.checkpoint_interval": 0.05}


def sets(d: dict, **more) -> list[str]:
    out = []
    for k, v in {**d, **more}.items():
        out += ["--set", f"{k}={v}"]
    return out


def hf(*args, cwd=None, timeout=300, module="hopperflow.cli"):
    return subprocess.run(
        [sys.executable, "-m", module, *map(str, args)],
        cwd=cwd,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def hf_bg(*args, cwd=None, module="hopperflow.cli", pipes=True):
    """A command in the background; ``pipes=False`` when its children might outlive it (they would
    hold the pipes open)."""
    out = subprocess.PIPE if pipes else subprocess.DEVNULL
    return subprocess.Popen(
        [sys.executable, "-m", module, *map(str, args)], cwd=cwd, env=ENV, stdout=out, stderr=out, text=True
    )


def wait_for(path: Path, proc=None, timeout=120.0) -> None:
    t0 = time.time()
    while not path.exists():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(
                f"process ended (rc {proc.returncode}) before {path} appeared: "
                f"{proc.stderr.read() if proc.stderr else ''}"
            )
        if time.time() - t0 > timeout:
            raise AssertionError(f"{path} did not appear in {timeout} s")
        time.sleep(0.05)


def one_line(stderr: str) -> str:
    """The error output is one line and no traceback; returns it."""
    assert "Traceback" not in stderr, stderr
    lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, stderr
    return lines[0]


def snapshot(d: Path) -> dict:
    return {
        str(p.relative_to(d)): (p.stat().st_mtime_ns, p.read_bytes())
        for p in sorted(d.rglob("*"))
        if p.is_file() and p.name != ".lock"
    }


def run_tiny(out, *extra, cwd=None, **over):
    return hf("run", "quick", "--out", out, "-q", *sets(TINY, **over), *extra, cwd=cwd)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    d = tmp_path_factory.mktemp("finished") / "A"
    r = run_tiny(d)
    assert r.returncode == 0, r.stderr
    return d


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory):
    """A run stopped by SIGTERM after its first checkpoint: (directory, returncode, stderr)."""
    d = tmp_path_factory.mktemp("interrupted") / "B"
    p = hf_bg("run", "quick", "--out", d, "-q", *sets(LONG))
    wait_for(d / "checkpoint.npz", p)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    return d, p.returncode, err


def copy_run(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


# --------------------------------------------------------------------------- run directories


def test_item01_different_scenario_refused_and_fresh_replaces(finished, tmp_path):
    d = copy_run(finished, tmp_path / "A")
    before = snapshot(d)
    r = run_tiny(d, **{"particles.diameter": 0.08})
    assert r.returncode == 2, r.stdout + r.stderr
    line = one_line(r.stderr)
    assert "particles.diameter" in line and "--fresh" in line
    assert snapshot(d) == before
    (d / "stale-extra.dump").write_text("x")  # a file the old run left
    from hopperflow.io.rundir import note_files  # (docs/ranges.md: --fresh removes what the run's record lists)

    note_files(d, ["stale-extra.dump"])
    r = run_tiny(d, "--fresh", **{"particles.diameter": 0.08})
    assert r.returncode == 0, r.stderr
    assert json.loads((d / "summary.json").read_text())["particle_diameter_m"] == pytest.approx(0.08)
    assert not (d / "stale-extra.dump").exists()
    # the same scenario again: the finished run is reported, nothing rewritten
    before = snapshot(d)
    assert run_tiny(d, **{"particles.diameter": 0.08}).returncode == 0
    assert snapshot(d) == before


@pytest.mark.slow
def test_item02_second_writer_refused_with_holder_pid(tmp_path):
    d = tmp_path / "L"
    p = hf_bg("run", "quick", "--out", d, "-q", *sets(LONG, **{"protocol.fill_time": 30.0}))
    try:
        wait_for(d / "checkpoint.npz", p)
        t0 = time.time()
        r = hf("run", "quick", "--out", d, "-q", *sets(LONG, **{"protocol.fill_time": 30.0}), timeout=60)
        assert r.returncode == 2, r.stderr
        assert f"process {p.pid}" in one_line(r.stderr)
        assert time.time() - t0 < 30
    finally:
        p.kill()
        p.communicate()
    # the lock dies with its holder: a rerun takes the directory over
    q = hf_bg("run", "quick", "--out", d, "-q", *sets(LONG, **{"protocol.fill_time": 30.0}))
    try:
        time.sleep(0.5)
        t0 = time.time()
        while time.time() - t0 < 60 and (d / ".lock").read_text().strip() != str(q.pid):
            time.sleep(0.1)
        assert (d / ".lock").read_text().strip() == str(q.pid)
    finally:
        q.kill()
        q.communicate()
    # a study directory is locked too
    study = tmp_path / "st.toml"
    study.write_text(
        STUDY.format(name="st", ratios="[5]", extra="").replace(
            '"protocol.fill_time" = 0.4', '"protocol.fill_time" = 30.0, "output.checkpoint_interval" = 0.05'
        )
    )
    out = tmp_path / "st"
    p = hf_bg("study", study, "--out", out, "--no-progress", module="hopperflow.cli.study")
    try:
        wait_for(out / "cases" / "Dd5" / "checkpoint.npz", p)
        r = hf("study", study, "--out", out, "--no-progress", module="hopperflow.cli.study", timeout=60)
        assert r.returncode == 2 and f"process {p.pid}" in r.stderr, r.stderr
    finally:
        p.kill()
        p.communicate()


def test_item03_refused_resume_writes_nothing_and_stale_errors_go(interrupted, tmp_path):
    d = copy_run(interrupted[0], tmp_path / "B")
    before = snapshot(d)
    r = hf("run", "quick", "--out", d, "-q", *sets(LONG, **{"material.friction": 0.7}))
    assert r.returncode == 2, r.stderr
    assert "material.friction" in one_line(r.stderr)
    assert snapshot(d) == before  # no scenario.toml, timestep.json, outputs or error files written
    for f in ("error.txt", "summary_failed.json"):
        (d / f).write_text("{}\n")  # left by an earlier failure
    r = hf("run", "quick", "--out", d, "-q", *sets(LONG))
    assert r.returncode == 0, r.stderr
    assert not (d / "error.txt").exists() and not (d / "summary_failed.json").exists()
    assert not (d / "checkpoint.npz").exists()


def test_item04_changed_output_setting_refused_on_resume(interrupted, tmp_path):
    d = copy_run(interrupted[0], tmp_path / "B")
    r = hf("run", "quick", "--out", d, "-q", *sets(LONG, **{"output.sample_interval": 0.2}))
    assert r.returncode == 2, r.stderr
    assert "output.sample_interval" in one_line(r.stderr)
    assert (d / "checkpoint.npz").exists() and not (d / "summary.json").exists()
    # what does not change the record (wall-clock checkpoint interval, threads) may change
    r = hf("run", "quick", "--out", d, "-q", *sets(LONG, **{"output.checkpoint_interval": 30.0}))
    assert r.returncode == 0, r.stderr
    t = [float(ln.split(",")[0]) for ln in (d / "timeseries.csv").read_text().splitlines()[1:]]
    gaps = [b - a for a, b in zip(t, t[1:])]
    assert len(gaps) > 2 and max(gaps) < 0.051  # every row 0.05 s apart (in whole steps), none 0.2 s


STUDY = """
name = "{name}"
base = "quick"
set = {{ "particles.count" = 200, "protocol.fill_time" = 0.4, "protocol.run_time" = 0.3, "engine.threads" = 1, "output.vtk" = false, "output.lammps_dump" = false }}
diameter_ratios = {ratios}
{extra}
"""


def test_item05_unsafe_names_refused(tmp_path):
    for bad in ("../../escape", ".", "a/b", ""):
        f = tmp_path / "s.toml"
        f.write_text(STUDY.format(name="s", ratios="[]", extra=f'[[case]]\nname = "{bad}"\nset = {{}}\n'))
        r = hf("study", f, "--dry-run", module="hopperflow.cli.study")
        assert r.returncode == 2, (bad, r.stdout, r.stderr)
        assert ("case name" in r.stderr and "safe name" in r.stderr) or (bad == "" and "name" in r.stderr)
    f.write_text(STUDY.format(name="../up", ratios="[5]", extra=""))
    assert hf("study", f, "--dry-run", module="hopperflow.cli.study").returncode == 2
    cwd = tmp_path / "a" / "b"
    cwd.mkdir(parents=True)
    for bad in ('""', '"../.."', '"x/../../y"', '"."'):
        r = hf("run", "quick", "-q", *sets(TINY, name=bad), cwd=cwd)
        assert r.returncode == 2, (bad, r.stderr)
        assert "name" in one_line(r.stderr)
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a", "b", "s.toml"]


# --------------------------------------------------------------------------- runs that did not happen


def test_item06_non_finite_refused_and_empty_runs_fail(tmp_path):
    for field, value in (
        ("particles.density", "inf"),
        ("material.friction", "nan"),
        ("hopper.cylinder_height", "1e400"),
        ("protocol.run_time", "-inf"),
        ("particles.initial_velocity", "[0.0, 0.0, nan]"),
    ):
        r = run_tiny(tmp_path / "X", **{field: value})
        assert r.returncode == 2, (field, r.stderr)
        assert field.split(".")[-1] in one_line(r.stderr) and "finite" in r.stderr
    assert not (tmp_path / "X").exists()
    r = run_tiny(tmp_path / "X", **{"protocol.fill_time": 0})
    assert r.returncode == 2 and "protocol.fill_time" in one_line(r.stderr), r.stderr
    r = run_tiny(tmp_path / "X", **{"particles.psd": '{kind = "lognormal", median = 0.1, gsd = 10.0}'})
    assert r.returncode == 2 and "particles.psd" in one_line(r.stderr), r.stderr
    assert not (tmp_path / "X" / "summary.json").exists()
    # in a study such a case is failed, never done
    f = tmp_path / "s.toml"
    f.write_text(
        STUDY.format(name="s", ratios="[]", extra='[[case]]\nname = "nofill"\nset = { "protocol.fill_time" = 0.0 }\n')
    )
    r = hf("study", f, "--out", tmp_path / "s", "--no-progress", module="hopperflow.cli.study")
    assert r.returncode == 1, r.stdout + r.stderr
    assert "nofill" in r.stdout and "fill_time" in r.stdout
    from hopperflow.workflows.study import case_status

    assert case_status(tmp_path / "s", "nofill") != "done"


def test_item07_from_bed_sizes_step_and_refuses_beds_outside(tmp_path):
    import numpy as np

    from hopperflow.model.scenario import load_scenario
    from hopperflow.model.timestep import choose_timestep

    g = np.arange(-2, 3) * 0.15
    X, Y, Z = np.meshgrid(g, g, 0.3 + np.arange(3) * 0.15, indexing="ij")
    rows = np.column_stack([X.ravel(), Y.ravel(), Z.ravel(), np.full(X.size, 0.1)])
    bed = tmp_path / "bed.csv"
    np.savetxt(bed, rows, delimiter=",", header="x,y,z,diameter", comments="")
    d = tmp_path / "R"
    r = hf(
        "run",
        "quick",
        "--out",
        d,
        "-q",
        "--from",
        bed,
        *sets(TINY, **{"particles.diameter": 0.5, "protocol.run_time": 0.05}),
    )
    assert r.returncode == 0, r.stderr
    dt = json.loads((d / "timestep.json").read_text())["dt"]
    assert dt == pytest.approx(choose_timestep(load_scenario("quick", ["particles.diameter=0.1"])).dt)
    assert json.loads((d / "summary.json").read_text())["timestep_s"] == pytest.approx(dt)
    for bad_row in ([3.0, 0.0, 0.5, 0.1], [0.0, 0.0, float("inf"), 0.1], [0.0, 0.0, -5.0, 0.1]):
        np.savetxt(bed, np.vstack([rows, bad_row]), delimiter=",", header="x,y,z,diameter", comments="")
        r = hf("run", "quick", "--out", tmp_path / "Q", "-q", "--from", bed, *sets(TINY))
        assert r.returncode == 2, r.stderr
        line = one_line(r.stderr)
        assert f"1 of {len(rows) + 1}" in line and f"row {len(rows) + 1}" in line, line
    assert not (tmp_path / "Q").exists()


# --------------------------------------------------------------------------- faults and signals


def test_item08_interrupt_exits_130_with_advice(interrupted, tmp_path):
    d, rc, err = interrupted  # SIGTERM
    assert rc == 130, err
    assert "interrupted; rerun the same command to resume" in one_line(err)
    assert (d / "checkpoint.npz").exists()
    e = tmp_path / "C"
    p = hf_bg("run", "quick", "--out", e, "-q", *sets(LONG))
    wait_for(e / "checkpoint.npz", p)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130 and "interrupted; rerun the same command" in one_line(err), err
    r = hf("run", "quick", "--out", e, "-q", *sets(LONG))
    assert r.returncode == 0, r.stderr
    assert not (e / "checkpoint.npz").exists()


def _children(pid: int) -> list[int]:
    out = []
    for st in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = st.read_text().rsplit(")", 1)[1].split()
            cmd = (st.parent / "cmdline").read_bytes()
        except OSError:
            continue
        if int(fields[1]) == pid and b"spawn_main" in cmd:
            out.append(int(st.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_item09_study_workers_die_with_parent(tmp_path):
    f = tmp_path / "w.toml"
    f.write_text(
        STUDY.format(name="w", ratios="[5, 7]", extra="").replace(
            '"protocol.fill_time" = 0.4', '"protocol.fill_time" = 30.0, "output.checkpoint_interval" = 0.05'
        )
    )
    out = tmp_path / "w"
    p = hf_bg("study", f, "--out", out, "--jobs", "2", "--no-progress", module="hopperflow.cli.study", pipes=False)
    workers = []
    try:
        for c in ("Dd5", "Dd7"):
            wait_for(out / "cases" / c / "checkpoint.npz", p, timeout=180)
        workers = _children(p.pid)
        assert len(workers) == 2
        p.kill()  # kill -9: the parent cannot stop its workers
        p.wait()
        t0 = time.time()
        while time.time() - t0 < 15 and any(_alive(w) for w in workers):
            time.sleep(0.2)
        assert not any(_alive(w) for w in workers)
    finally:
        for w in workers:  # never leave them running (they would on the old code)
            if _alive(w):
                os.kill(w, signal.SIGKILL)
        if p.poll() is None:
            p.kill()


@pytest.fixture(scope="module")
def study_done(tmp_path_factory):
    base = tmp_path_factory.mktemp("study")
    f = base / "s.toml"
    f.write_text(STUDY.format(name="s", ratios="[5, 7]", extra=""))
    r = hf("study", f, "--out", base / "s", "--no-progress", module="hopperflow.cli.study")
    assert r.returncode == 0, r.stdout + r.stderr
    return f, base / "s"


def test_item10_corrupt_files_one_line_and_redone(study_done, interrupted, tmp_path):
    f, src = study_done
    s = copy_run(src, tmp_path / "s")
    (s / "cases" / "Dd5" / "summary.json").write_text('{"regime": "stea')
    r = hf("analyze", s, module="hopperflow.cli.study")
    assert r.returncode == 0, r.stdout + r.stderr
    res = json.loads((s / "analysis.json").read_text())
    assert [c["label"] for c in res["cases"]] == ["Dd7"]
    assert res["missing"][0]["label"] == "Dd5" and "summary.json" in res["missing"][0]["status"]
    r = hf("study", f, "--out", s, "--no-progress", module="hopperflow.cli.study")
    assert r.returncode == 0 and "1 already done, 1 run now" in r.stdout, r.stdout + r.stderr
    assert json.loads((s / "cases" / "Dd5" / "summary.json").read_text())["regime"]
    # a time series cut mid-line, a header-only one, a damaged manifest
    run = s / "cases" / "Dd7"
    ts = (run / "timeseries.csv").read_text()
    (run / "timeseries.csv").write_text(ts[: len(ts) // 2 + 3])
    r = hf("analyze", run, module="hopperflow.cli.study")
    assert r.returncode == 2 and "timeseries.csv" in one_line(r.stderr), r.stderr
    (run / "timeseries.csv").write_text(ts.splitlines()[0] + "\n")
    r = hf("analyze", run, module="hopperflow.cli.study")
    assert r.returncode == 2 and "no data" in one_line(r.stderr) and "clogged" not in r.stderr + r.stdout
    (s / "manifest.json").write_text((s / "manifest.json").read_text()[:100])
    for cmd in ("analyze", "study"):
        r = (
            hf(cmd, s, module="hopperflow.cli.study")
            if cmd == "analyze"
            else hf("study", f, "--out", s, "--no-progress", module="hopperflow.cli.study")
        )
        assert r.returncode == 2 and "manifest.json" in one_line(r.stderr), r.stderr
    # a damaged checkpoint: exit 2, the file and --fresh named
    b = copy_run(interrupted[0], tmp_path / "B")
    data = (b / "checkpoint.npz").read_bytes()
    (b / "checkpoint.npz").write_bytes(data[: len(data) // 3])
    r = hf("run", "quick", "--out", b, "-q", *sets(LONG))
    assert r.returncode == 2, r.stderr
    line = one_line(r.stderr)
    assert "checkpoint.npz" in line and "--fresh" in line
    # an empty or truncated .npz bed
    for content in (b"", data[:200]):
        (tmp_path / "bed.npz").write_bytes(content)
        r = hf("run", "quick", "--out", tmp_path / "E", "-q", "--from", tmp_path / "bed.npz", *sets(TINY))
        assert r.returncode == 2 and "bed.npz" in one_line(r.stderr) and "Aborted" not in r.stderr, r.stderr


def test_item11_filesystem_faults_one_line_exit_1(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    for out in (f, f / "sub"):
        r = run_tiny(out)
        assert r.returncode == 1, r.stderr
        line = one_line(r.stderr)
        assert str(f) in line and ("File exists" in line or "Not a directory" in line), line
    st = tmp_path / "s.toml"
    st.write_text(STUDY.format(name="s", ratios="[5]", extra=""))
    r = hf("study", st, "--out", f, "--no-progress", module="hopperflow.cli.study")
    assert r.returncode == 1 and str(f) in one_line(r.stderr), r.stderr
    if os.geteuid() != 0:  # root writes through a read-only mode
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        try:
            r = run_tiny(ro / "run")
            assert r.returncode == 1 and "Permission denied" in one_line(r.stderr), r.stderr
        finally:
            ro.chmod(0o755)


# --------------------------------------------------------------------------- collide and messages


def test_item12_collide_validates(tmp_path):
    for args, word in (
        (["--timestep", "1"], "--timestep"),
        (["--timestep", "1e-15"], "--timestep"),
        (["--spin", "nan"], "--spin"),
        (["--youngs-modulus", "inf"], "--youngs-modulus"),
        (["--law", "hertz_history", "--gamma-n", "-5"], "--gamma-n"),
        (["--history", tmp_path / "missing" / "h.csv"], "--history"),
    ):
        r = hf("collide", *args, timeout=120)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert word in one_line(r.stderr)
    r = hf("collide", "--timestep", "1")
    assert "0.00057" in r.stderr  # the stable step t_c/10 is named
    r = hf("collide", "--history", tmp_path / "h.csv")
    assert r.returncode == 0 and json.loads(r.stdout)["restitution_normal"] == pytest.approx(0.5, abs=0.02)


def test_item13_messages(tmp_path):
    from hopperflow.analysis.experiment import MeasuredFlowError, read_measured_flow
    from hopperflow.engines.base import SimulationError
    from hopperflow.engines.native.simulation import Simulation
    from hopperflow.io.particles import ParticleSet
    from hopperflow.model.scenario import load_scenario

    f = tmp_path / "s.toml"
    f.write_text(STUDY.format(name="s", ratios="[]", extra='[[psd]]\nfile = "psd_20-75um.csv"\n'))
    r = hf("study", f, "--dry-run", module="hopperflow.cli.study")
    assert r.returncode == 2 and "[[psd]]" in r.stderr, r.stderr
    f.write_text(STUDY.format(name="s", ratios="[]", extra="[[case]]\nset = {}\n"))
    r = hf("study", f, "--dry-run", module="hopperflow.cli.study")
    assert r.returncode == 2 and "[[case]]" in r.stderr, r.stderr
    # the blow-up advice points the right way
    sim = Simulation(load_scenario("quick", ["engine.threads=1"]))
    sim.add_particles(ParticleSet([[0.0, 0.0, 1.0]], [0.1], 3000.0, [[0.0, 0.0, 1e4]]))
    with pytest.raises(SimulationError, match="larger protocol.steps_per_contact"):
        sim.advance(100)
    # a non-zip .npz is not "pickled data"
    (tmp_path / "bed.npz").write_text("x,y,z,diameter\n0,0,0.5,0.1\n")
    r = hf("run", "quick", "--out", tmp_path / "E", "-q", "--from", tmp_path / "bed.npz", *sets(TINY))
    assert r.returncode == 2 and "not an .npz archive" in one_line(r.stderr) and "pickle" not in r.stderr
    # a LAMMPS data file whose columns are not atom style sphere's
    (tmp_path / "bed.data").write_text(
        "# atomic\n\n2 atoms\n1 atom types\n\n-1 1 xlo xhi\n-1 1 ylo yhi\n"
        "-1 1 zlo zhi\n\nAtoms\n\n1 1 0.0 0.0 0.5 0 0 0\n2 1 0.2 0.0 0.5 0 0 0\n"
    )
    r = hf("run", "quick", "--out", tmp_path / "E", "-q", "--from", tmp_path / "bed.data", *sets(TINY))
    assert r.returncode == 2 and "columns" in one_line(r.stderr) and "line 12" in r.stderr, r.stderr
    # a flow time of zero mass
    (tmp_path / "m.csv").write_text("label,mean,std,unit\na,10,1,s/0g\n")
    with pytest.raises(MeasuredFlowError, match="unit"):
        read_measured_flow(tmp_path / "m.csv")
    assert not (tmp_path / "E").exists()
