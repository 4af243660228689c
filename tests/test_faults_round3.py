"""Reliability, third round. One test (or a few) per defect class of the issue
(test_class01 … test_class11); each fails on the code before the fix (the reason is in its
docstring). Runs are tiny (300 spheres, 0.8 s simulated); most checks are refusals that happen
before any step, called in-process."""

import errno
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hopperflow.io import rundir
from hopperflow.io.particles import ParticleFileError, ParticleSet
from hopperflow.io.rundir import RunDirError
from hopperflow.model.scenario import ScenarioError, load_scenario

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


def sets(d: dict, **more) -> list[str]:
    out = []
    for k, v in {**d, **more}.items():
        out += ["--set", f"{k}={v}"]
    return out


def overrides(**more) -> list[str]:
    return [f"{k}={v}" for k, v in {**TINY, **more}.items()]


def hf(*args, cwd=None, env=None, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "hopperflow.cli", *map(str, args)],
        cwd=cwd,
        env=env or ENV,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def one_line(stderr: str) -> str:
    assert "Traceback" not in stderr, stderr
    lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, stderr
    return lines[0]


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    d = tmp_path_factory.mktemp("finished") / "A"
    r = hf("run", "quick", "--out", d, "-q", *sets(TINY))
    assert r.returncode == 0, r.stderr
    return d


def copy_run(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".lock"))
    return dst


def names(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir() if p.name != ".lock")


def tiny(**more):
    return load_scenario("quick", overrides(**more))


def api_run_scenario(s, d, **kw):
    from hopperflow.workflows.api import run_scenario

    return run_scenario(s, d, **kw)


# --------------------------------------------------------------------------- 1. --fresh


def test_class01_fresh_removes_exactly_the_runs_files(finished, tmp_path):
    """Before: --fresh removed every entry of a directory holding a run (my_notes.txt, mydata/,
    a study's cases/ and manifest.json). Now: a refusal naming them, and nothing removed."""
    d = copy_run(finished, tmp_path / "A")
    (d / "my_notes.txt").write_text("mine\n")
    (d / "mydata").mkdir()
    (d / "mydata" / "x.csv").write_text("1\n")
    before = names(d)
    with pytest.raises(RunDirError) as e:
        api_run_scenario(tiny(**{"particles.count": 301}), d, resume=False)
    msg = str(e.value)
    assert "my_notes.txt" in msg and "mydata" in msg and "removed nothing" in msg
    assert names(d) == before
    rec = rundir.read_record(d)  # the list the run keeps: what it wrote, nothing it did not
    assert rec["kind"] == "run" and {"summary.json", "timeseries.csv", "scenario.toml"} <= set(rec["files"])
    assert set(rec["files"]) <= set(names(d)) - {"my_notes.txt", "mydata"}
    # a directory of an older version (no record) that also holds a study: refused, nothing removed
    legacy = copy_run(finished, tmp_path / "L")
    (legacy / rundir.RECORD_FILE).unlink()
    (legacy / "manifest.json").write_text('{"name": "s", "cases": []}\n')
    (legacy / "cases").mkdir()
    before = names(legacy)
    with pytest.raises(RunDirError, match="study directory"):
        rundir.clear_run_dir(legacy)
    assert names(legacy) == before
    # without a record and without a study: only the files a run writes go; a stranger's refuses
    legacy2 = copy_run(finished, tmp_path / "L2")
    (legacy2 / rundir.RECORD_FILE).unlink()
    (legacy2 / "thesis.tex").write_text("x")
    with pytest.raises(RunDirError, match="thesis.tex"):
        rundir.clear_run_dir(legacy2)
    (legacy2 / "thesis.tex").unlink()
    (legacy2 / ".progress.json.12345.tmp").write_text("{}")  # a stale temporary of ours
    rundir.clear_run_dir(legacy2)
    assert {p.name for p in legacy2.iterdir()} <= {rundir.RECORD_FILE, ".lock"}


def test_class01_fresh_on_the_cli_replaces_only_the_run(finished, tmp_path):
    """After the foreign files are gone, --fresh replaces the run and the record lists the new
    run's files (removed then: exactly those)."""
    d = copy_run(finished, tmp_path / "A")
    (d / "notes.txt").write_text("x")
    r = hf("run", "quick", "--out", d, "-q", *sets(TINY, **{"particles.count": 301}), "--fresh")
    assert r.returncode == 2 and "notes.txt" in one_line(r.stderr)
    assert (d / "notes.txt").exists() and (d / "summary.json").exists()
    (d / "notes.txt").unlink()
    r = hf("run", "quick", "--out", d, "-q", *sets(TINY, **{"particles.count": 301}), "--fresh")
    assert r.returncode == 0, r.stderr
    assert json.loads((d / "summary.json").read_text())["particles_requested"] == 301
    rec = rundir.read_record(d)
    assert set(rec["files"]) == rundir.entries(d)


# --------------------------------------------------------------------------- 2. one place


def _outside_bed(s) -> ParticleSet:
    """A bed of 3 spheres, row 1 far outside the hopper."""
    pos = np.array([[5.0, 0.0, 0.5], [0.0, 0.0, 0.3], [0.3, 0.0, 0.3]])
    return ParticleSet(pos, np.full(3, 0.1), np.full(3, s.particles.density))


def test_class02_every_entry_point_runs_the_same_checks(tmp_path, monkeypatch):
    """Before: hf.run(s, bed=...) without out_dir ran a bed with spheres outside the hopper
    (counted as discharged at t = 0). Now the API with and without a directory, the CLI and a
    study's case all go through hopperflow.workflows.checks.check_start and refuse it alike."""
    import hopperflow as hf_api
    from hopperflow.workflows.study import run_case

    s = tiny()
    bed = _outside_bed(s)
    msgs = []
    for kw in ({}, {"out_dir": tmp_path / "api"}):
        with pytest.raises(ParticleFileError) as e:
            hf_api.run(s, bed=bed, **kw)
        msgs.append(str(e.value))
    assert msgs[0] == msgs[1] and "row 1" in msgs[0] and "outside the hopper" in msgs[0]
    assert not (tmp_path / "api").exists() or not any((tmp_path / "api").iterdir())
    # the one place: every entry point calls check_start (recorded here), before anything is written
    from hopperflow.workflows import checks

    calls = []
    real = checks.check_start
    monkeypatch.setattr(checks, "check_start", lambda *a, **k: (calls.append(a[0].name), real(*a, **k))[1])
    bad = tiny(**{"protocol.run_time": 1e-6})  # shorter than one time step
    for call in (
        lambda: hf_api.run(bad),
        lambda: hf_api.run(bad, out_dir=tmp_path / "b"),
    ):
        with pytest.raises(ScenarioError, match="shorter than one time step"):
            call()
    r = run_case(bad.to_dict(), str(tmp_path / "case"))
    assert not r["ok"] and "shorter than one time step" in r["error"]
    assert len(calls) == 3
    assert not (tmp_path / "b").exists() and not (tmp_path / "case").exists()
    r = hf("run", "quick", "--out", tmp_path / "cli", "-q", *sets(TINY, **{"protocol.run_time": 1e-6}))
    assert r.returncode == 2 and "shorter than one time step" in one_line(r.stderr)
    assert not (tmp_path / "cli").exists()


# --------------------------------------------------------------------------- 3. kinds


def test_class03_run_and_study_directories_kept_apart(finished, tmp_path):
    """Before: a run into a study directory and a study into a run directory were accepted (one
    overwrote the other's progress.json). Now the kind is recorded when made; the other refused."""
    from hopperflow.analysis.runs import is_run_dir, is_study_dir
    from hopperflow.workflows import study as S

    d = copy_run(finished, tmp_path / "A")
    prog = (d / "progress.json").read_bytes()
    sf = tmp_path / "tiny-study.toml"
    sf.write_text(
        'name = "tiny"\nbase = "quick"\nset = ['
        + ", ".join(f'"{o}"' for o in overrides())
        + ']\n[[case]]\nname = "one"\nset = {}\n'
    )
    st = S.load_study(sf)
    with pytest.raises(RunDirError, match="is a run directory"):
        S.run_study(st, d, show_progress=False)
    assert (d / "progress.json").read_bytes() == prog and not (d / "manifest.json").exists()
    # a study directory (as run_study makes it, before its first case) refuses a run
    sd = tmp_path / "S"
    sd.mkdir()
    rundir.claim_dir(sd, "study")
    S.prepare_study_dir(st, sd)
    (sd / "progress.json").write_text('{"kind": "study", "state": "running"}\n')
    with pytest.raises(RunDirError, match="is a study directory"):
        api_run_scenario(tiny(), sd)
    assert json.loads((sd / "progress.json").read_text())["kind"] == "study"
    assert not (sd / "summary.json").exists() and not (sd / "scenario.toml").exists()
    # a stray manifest.json does not make a run directory a study for status / analyze
    (d / "manifest.json").write_text('{"name": "x", "cases": []}\n')
    assert is_run_dir(d) and not is_study_dir(d)
    from hopperflow.present.progress import run_status

    assert run_status(d)["state"] == "finished"


# --------------------------------------------------------------------------- 4. --from beds


def test_class04_from_beds_checked_for_size_and_overlaps(tmp_path):
    """Before: a 1 m sphere (outlet 0.7 m) and two coincident spheres were accepted (and blew up
    later). Now both are refused before the first step, naming the rows; the overlap search is a
    neighbour search (cKDTree), so a bed of 20 000 spheres is checked at once."""
    from hopperflow.workflows.runner import load_start_bed

    s = tiny()
    csv = tmp_path / "big.csv"
    csv.write_text("x,y,z,diameter\n0,0,0.5,0.1\n0.3,0,0.5,0.1\n0,0.3,0.5,1\n")
    with pytest.raises(ParticleFileError, match=r"row 3: diameter 1 m") as e:
        load_start_bed(s, csv)
    assert "outlet" in str(e.value)
    csv2 = tmp_path / "same.csv"
    csv2.write_text("x,y,z,diameter\n0.3,0,0.5,0.1\n0,0,0.5,0.1\n0,0,0.5,0.1\n")
    with pytest.raises(ParticleFileError, match=r"rows 2 and 3"):
        load_start_bed(s, csv2)
    r = hf("run", "quick", "--out", tmp_path / "r", "-q", "--from", csv2, *sets(TINY))
    line = one_line(r.stderr)
    assert r.returncode == 2 and "rows 2 and 3" in line and "timestep" not in line
    assert not (tmp_path / "r").exists()
    # a blow-up under the automatic step no longer advises the 'auto' it already has
    from types import SimpleNamespace

    from hopperflow.engines.native.simulation import Simulation

    assert "already 'auto'" in Simulation.step_advice(SimpleNamespace(scenario=s, dt=1e-4))
    fixed = tiny(**{"protocol.timestep": 1e-5})
    assert "use protocol.timestep = 'auto'" in Simulation.step_advice(SimpleNamespace(scenario=fixed, dt=1e-5))
    # a lattice of 20 000 touching spheres passes quickly (no all-pairs search)
    g = np.arange(20) * 0.04 - 0.38
    pos = np.array([(x, y, z) for x in g for y in g for z in np.arange(50) * 0.035 + 0.05])
    ok = ParticleSet(pos, np.full(len(pos), 0.035), np.full(len(pos), 3000.0))
    assert len(ok) == 20_000
    from hopperflow.workflows.checks import check_start

    check_start(s, ok)


# --------------------------------------------------------------------------- 5. ranges


@pytest.mark.parametrize(
    "field,value",
    [
        ("material.youngs_modulus", "1e300"),
        ("particles.diameter", "1e-300"),
        ("particles.density", "1e300"),
        ("hopper.outlet_length", "1e300"),
        ("material.wall_youngs_modulus", "1e-300"),
        ("output.sample_interval", "1e-300"),
    ],
)
def test_class05_huge_or_tiny_finite_values_refused(field, value):
    """Before: a TypingError, a ZeroDivisionError, 0 steps or 'negative dimensions' after the run
    directory was written. Now a ScenarioError naming the field, the value and the range."""
    with pytest.raises(ScenarioError) as e:
        load_scenario("quick", [f"{field}={value}"])
    msg = str(e.value)
    assert field in msg and "physical range" in msg and "docs/ranges.md" in msg


def test_class05_every_physical_field_has_a_documented_range(tmp_path):
    """Every float field of the scenario is in checks.PHYSICAL_RANGES or bounded on both sides by
    its own declaration; docs/ranges.md lists each range. The step count a scenario implies is
    checked before anything is written."""
    from pydantic import BaseModel

    from hopperflow.model import scenario as sc
    from hopperflow.workflows.checks import MAX_STEPS, PHYSICAL_RANGES, check_start

    def fields(model, prefix):
        for name, f in model.model_fields.items():
            ann = f.annotation
            sub = [a for a in getattr(ann, "__args__", (ann,)) if isinstance(a, type) and issubclass(a, BaseModel)]
            if sub:
                yield from fields(sub[0], f"{prefix}{name}.")
            elif "float" in str(ann) or ann is int or "int" in str(ann):
                bounded = {type(m).__name__ for m in f.metadata} & {"Le", "Lt"}
                yield f"{prefix}{name}", bool(bounded)

    missing = [p for p, bounded in fields(sc.Scenario, "") if p not in PHYSICAL_RANGES and not bounded]
    assert missing in ([], ["protocol.seed"]), missing
    doc = (ROOT / "docs" / "ranges.md").read_text()
    for p in PHYSICAL_RANGES:
        assert f"`{p}`" in doc, p
    s = load_scenario("quick", ["particles.diameter=1e-6", "protocol.run_time=1e5", "hopper.outlet_diameter=0.7"])
    with pytest.raises(ScenarioError, match="time steps") as e:
        check_start(s)
    assert f"{MAX_STEPS:.0e}" in str(e.value)
    r = hf("run", "quick", "--out", tmp_path / "r", "-q", "--set", "particles.density=1e300")
    assert r.returncode == 2 and "particles.density" in one_line(r.stderr)
    assert not (tmp_path / "r").exists()


# --------------------------------------------------------------------------- 6. status


def test_class06_status_reads_through_the_validating_readers(finished, tmp_path):
    """Before: 'finished' for a truncated summary.json / timeseries.csv, an AttributeError for
    summary.json = null or [], and a study with a damaged manifest shown as 'not started
    (0 cases)'. Now 'damaged' naming the file, and the study's cases found under cases/."""
    from hopperflow.present.progress import run_status, study_status

    for name, damage in (
        ("trunc", lambda d: (d / "summary.json").write_text((d / "summary.json").read_text()[:40])),
        ("null", lambda d: (d / "summary.json").write_text("null")),
        ("list", lambda d: (d / "summary.json").write_text("[]")),
        ("ts", lambda d: (d / "timeseries.csv").write_text((d / "timeseries.csv").read_text()[:-7])),
        ("prog", lambda d: (d / "progress.json").write_text("[1, 2]")),
    ):
        d = copy_run(finished, tmp_path / name)
        damage(d)
        st = run_status(d)
        if name == "prog":
            assert st["state"] == "finished"
            continue
        assert st["state"] == "damaged", (name, st)
        assert ("summary.json" if name != "ts" else "timeseries.csv") in st["message"]
    r = hf("status", tmp_path / "null")
    assert r.returncode == 1 and "damaged" in r.stdout and "Traceback" not in r.stderr
    sd = tmp_path / "study"
    (sd / "cases").mkdir(parents=True)
    for c in ("a", "b", "c"):
        copy_run(finished, sd / "cases" / c)
    (sd / "manifest.json").write_text('{"name": "s", "cases": [')
    st = study_status(sd)
    assert st["state"] == "damaged" and "manifest.json" in st["message"]
    assert st["cases_total"] == 3 and st["counts"] == {"finished": 3}


# --------------------------------------------------------------------------- 7. scenario.toml


def test_class07_corrupt_scenario_toml_noticed(finished, tmp_path):
    """Before: the rerun of a finished run with a corrupt scenario.toml returned the stored
    result and left the file broken; analyze / report raised TOMLDecodeError. Now the rerun
    rewrites it (the fingerprint matched), and analyze names the file."""
    import tomllib

    from hopperflow.analysis.runs import AnalysisError, analyze_run

    d = copy_run(finished, tmp_path / "A")
    good = (d / "scenario.toml").read_text()
    (d / "scenario.toml").write_text("[hopper\ncylinder_radius = ")
    with pytest.raises(AnalysisError, match="scenario.toml is unreadable"):
        analyze_run(d)
    res = api_run_scenario(tiny(), d)
    assert res.output is None  # the stored result
    assert tomllib.loads((d / "scenario.toml").read_text()) == tomllib.loads(good)
    analyze_run(d)


# --------------------------------------------------------------------------- 8. plugins


def test_class08_a_plugin_raising_systemexit_is_one_warning(tmp_path):
    """Before: a plugin whose setup raised SystemExit ended every command (exit 3, no line
    naming it). Now one warning naming it, and the command goes on."""
    (tmp_path / "exitplug.py").write_text("raise SystemExit(3)\n")
    info = tmp_path / "exitplug-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: exitplug\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[hopperflow.plugins]\nexitplug = exitplug\n")
    env = {**ENV, "PYTHONPATH": f"{tmp_path}{os.pathsep}{ROOT / 'src'}"}
    r = hf("collide", "--speed", "0.5", env=env)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["restitution_normal"] > 0
    warn = one_line(r.stderr)
    assert "exitplug" in warn and "SystemExit" in warn and "skipped" in warn


# --------------------------------------------------------------------------- 9. collide


@pytest.mark.parametrize("field,value", [("density", 1e300), ("speed", 1e300), ("radius", 1e-300)])
def test_class09_collide_extreme_finite_input(field, value):
    """Before: NaN/Infinity printed (not JSON), 'cannot convert float NaN to integer', a
    ZeroDivisionError. Now a ValueError naming the option and its physical range."""
    from hopperflow.engines.collide import CollisionSpec, simulate_collision

    with pytest.raises(ValueError, match=f"--{field} = .*physical range"):
        simulate_collision(CollisionSpec(**{field: value}))


def test_class09_collide_cli_prints_valid_json_or_one_error():
    r = hf("collide", "--density", "1e300")
    assert r.returncode == 2 and "--density" in one_line(r.stderr) and not r.stdout.strip()


# --------------------------------------------------------------------------- 10. tracebacks


def test_class10_no_raw_tracebacks(tmp_path):
    """Before: UnicodeDecodeError for a non-UTF-8 study file, FileNotFoundError for
    `init quick nodir/x.toml`. Now one line each, naming the file."""
    from hopperflow.workflows.study import StudyError, load_study

    bad = tmp_path / "study.toml"
    bad.write_bytes(b'name = "\xff\xfe"\n')
    with pytest.raises(StudyError, match="study.toml: not a UTF-8"):
        load_study(bad)
    r = hf("study", bad, "--dry-run")
    assert r.returncode == 2 and "UTF-8" in one_line(r.stderr)
    r = hf("init", "quick", "nodir/x.toml", cwd=tmp_path)
    assert r.returncode == 2 and "nodir" in one_line(r.stderr)


# --------------------------------------------------------------------------- 11. messages


def test_class11_messages(finished, tmp_path):
    """Each row of item 11: before, the message echoed 100 000 characters, named no file, advised
    a --fresh that would delete a valid run, found a missing LAMMPS only after writing, an
    AttributeError, a one-character-at-a-time override, 'no such directory' for a file, a whole
    movie lost to one snapshot, no path for a failed write and a stale temporary, g < 0 and
    a = inf accepted, the --measured file joined to the study directory."""
    import hopperflow as hf_api
    from hopperflow.analysis.runs import AnalysisError, StudyAnalysis
    from hopperflow.io.files import atomic_write_text
    from hopperflow.present.progress import atomic_write_json

    with pytest.raises(ScenarioError) as e:
        load_scenario("quick", ["name=" + "a" * 100_000])
    assert len(str(e.value)) < 500
    with pytest.raises(ScenarioError) as e:
        load_scenario("quick", ["particles.density=" + "x" * 100_000])
    assert len(str(e.value)) < 500
    sc = tmp_path / "latin1.toml"
    sc.write_bytes(b'name = "caf\xe9"\n')
    with pytest.raises(ScenarioError, match="latin1.toml: not a UTF-8"):
        load_scenario(sc)
    # a garbage fingerprint.json: not the advice to --fresh (which would delete a valid run)
    d = copy_run(finished, tmp_path / "fp")
    (d / "fingerprint.json").write_text("garbage")
    with pytest.raises(RunDirError) as e:
        api_run_scenario(tiny(), d)
    assert "--fresh" not in str(e.value) and "remove fingerprint.json" in str(e.value)
    (d / "fingerprint.json").unlink()
    assert api_run_scenario(tiny(), d).output is None  # the run is then found by its scenario.toml
    # a missing LAMMPS executable: refused before the directory is written (exit 2 on the CLI)
    lam = tiny(**{"engine.name": '"lammps"', "engine.lammps_command": '"no-such-lmp-22"'})
    with pytest.raises(ScenarioError, match="no-such-lmp-22"):
        api_run_scenario(lam, tmp_path / "lam")
    assert not (tmp_path / "lam").exists()
    with pytest.raises(TypeError, match="Scenario"):
        hf_api.run(None)
    assert load_scenario("quick", "particles.count=5").particles.count == 5
    r = hf("status", tmp_path / "latin1.toml")
    assert r.returncode == 2 and "is a file" in one_line(r.stderr)

    # a failed write names its file and leaves no temporary; a stale temporary goes
    def full(tmp):
        Path(tmp).write_text("x")
        raise OSError(errno.ENOSPC, "No space left on device")

    from hopperflow.io.files import atomic_write

    with pytest.raises(OSError) as e:
        atomic_write(tmp_path / "summary.json", full)
    assert e.value.filename == str(tmp_path / "summary.json")
    assert not (tmp_path / "summary.json.tmp").exists()
    atomic_write_text(tmp_path / "ok.txt", "1")
    (tmp_path / ".progress.json.999999.tmp").write_text("{")
    atomic_write_json(tmp_path / "progress.json", {"a": 1})
    assert not list(tmp_path.glob(".progress.json.*.tmp"))
    from hopperflow.analysis.runs import check_options

    for bad in ({"g": -9.81}, {"a": float("inf")}, {"k": float("nan")}, {"threshold": 0.0}):
        with pytest.raises(AnalysisError, match=f"--{next(iter(bad))} ="):
            check_options(**bad)
    r = hf("analyze", finished, "--g", "-9.81")
    assert r.returncode == 2 and "--g" in one_line(r.stderr)
    sd = tmp_path / "study"
    (sd / "cases").mkdir(parents=True)
    (sd / "manifest.json").write_text('{"name": "s", "cases": []}\n')
    with pytest.raises(AnalysisError) as e:
        StudyAnalysis(sd, measured="nofile.csv")
    assert str(e.value) == "--measured nofile.csv: no such file"


def test_class11_one_damaged_snapshot_does_not_lose_the_movie(finished, tmp_path, capsys):
    """Before: one truncated snapshot failed the whole movie. Now it is left out, with a warning."""
    from hopperflow.io.particles import load_bed, write_lammps_dump
    from hopperflow.model.geometry import box_bounds
    from hopperflow.present.movie import make_movie

    d = copy_run(finished, tmp_path / "A")
    bed = load_bed(d / "bed.npz")
    (d / "snapshots").mkdir()
    box = box_bounds(tiny().hopper)
    for i in range(3):
        write_lammps_dump(d / "snapshots" / f"particles.{i}.dump", bed, box, time=0.1 * i, timestep=i)
    p = d / "snapshots" / "particles.1.dump"
    p.write_text(p.read_text()[:300])
    out = make_movie(d)
    assert out.is_file()
    err = capsys.readouterr().err
    assert "particles.1.dump" in err and "1 unreadable" in err
