"""Studies: case resolution, dry-run cost, bad input, real tiny studies, kill-and-resume."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hopperflow.workflows import study as S
from hopperflow.workflows.study import StudyError, estimate_cost, load_study, prepare_study_dir

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""), "COLUMNS": "200"}


def cli(*args, cwd=None, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "hopperflow.cli.study", *map(str, args)],
        cwd=cwd,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


TINY = """
name = "{name}"
base = "quick"
set = {{ "particles.count" = {count}, "protocol.fill_time" = {fill}, "protocol.max_fill_time" = 3.0, "protocol.run_time" = {run}, "engine.threads" = 1, "output.checkpoint_interval" = 0.5, "output.vtk" = false, "output.lammps_dump" = false }}
diameter_ratios = {ratios}
{extra}
"""


def write_study(tmp_path, name="tiny", count=300, fill=0.6, run=1.5, ratios="[5, 7]", extra=""):
    f = tmp_path / f"{name}.toml"
    f.write_text(TINY.format(name=name, count=count, fill=fill, run=run, ratios=ratios, extra=extra))
    return f


def test_paper_study_cases():
    st = load_study("paper")
    series = [c for c in st.cases if c.kind == "series"]
    assert [c.diameter_ratio for c in series] == [5, 8, 10, 12.5, 15, 17.5, 20]
    for c in series:
        assert c.scenario["particles"]["diameter"] == pytest.approx(1.0 / c.diameter_ratio)
        assert c.scenario["particles"]["count"] == 400_000
        assert "psd" not in c.scenario["particles"]
    psd = [c for c in st.cases if c.kind == "psd"]
    assert {c.psd_label for c in psd} == {"20-75um", "32-75um"}
    assert all(c.scenario["particles"]["psd"]["scale"] == "auto" for c in psd)
    assert st.measured is None  # hopperflow ships no measurements (examples/measured_flow_template.csv)


def test_paper_mini_study_resolves():
    st = load_study("paper-mini")
    assert len([c for c in st.cases if c.kind == "series"]) == 7
    assert len({c.scenario["particles"]["count"] for c in st.cases}) == 1


def test_dry_run_states_cost_for_each_engine():
    r = cli("study", "paper", "--dry-run")
    assert r.returncode == 0, r.stderr
    for word in ("native", "gpu", "lammps", "particle-steps", "total", "provisional"):
        if word == "provisional" and S.gpu_speed_from_file() is not None:
            word = "measured on"  # a device check wrote benchmarks/gpu_speed.json (docs/gpu.md)
        assert word in r.stdout
    cost = estimate_cost(load_study("paper").case("Dd10").scenario)
    assert cost.particles_estimate == 400_000 and cost.timestep_s == 1e-6
    assert cost.particle_steps == pytest.approx(4e5 * 110 / 1e-6, rel=1e-6)
    big = estimate_cost(load_study("paper").case("Dd5").scenario)
    assert big.particles_estimate < 400_000  # 0.2 m spheres do not all fit (docs/spec.md §2)


def test_vary_and_custom_cases(tmp_path):
    f = write_study(
        tmp_path,
        extra='[[case]]\nname = "mu"\nset = { "material.friction" = 0.9 }\n'
        '[vary]\n"material.restitution" = [0.3, 0.6]\n',
    )
    st = load_study(f)
    assert len(st.cases) == 6
    names = {c.name for c in st.cases}
    assert "mu-restitution0.3" in names and "Dd5-restitution0.6" in names
    assert st.case("mu-restitution0.6").scenario["material"]["friction"] == 0.9


def test_empty_case_list_is_a_clear_error(tmp_path):
    f = write_study(tmp_path, ratios="[]")
    r = cli("study", f, "--dry-run")
    assert r.returncode == 2
    assert str(f) in r.stderr and "no cases" in r.stderr and "diameter_ratios" in r.stderr
    assert "Traceback" not in r.stderr


def test_bad_psd_in_study_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad_psd.csv"
    bad.write_text("lower,upper,mass_fraction\n20,32,0.5\n32,45,0.2\n")
    f = write_study(tmp_path, extra=f'[[psd]]\nlabel = "bad"\nfile = "{bad.name}"\ndiameter_ratio = 7\n')
    r = cli("study", f, "--dry-run")
    assert r.returncode == 2, r.stdout
    assert str(bad) in r.stderr and "mass_fraction" in r.stderr and "line" in r.stderr
    assert "Traceback" not in r.stderr


def test_bad_field_in_study(tmp_path):
    f = write_study(tmp_path, ratios="[0.5]")
    with pytest.raises(StudyError, match=r"line \d+: field 'diameter_ratios'"):
        load_study(f)


def test_changed_definition_is_refused(tmp_path):
    out = tmp_path / "out"
    prepare_study_dir(load_study(write_study(tmp_path)), out)
    prepare_study_dir(load_study(write_study(tmp_path)), out)  # same definition: fine
    with pytest.raises(StudyError, match="other cases"):
        prepare_study_dir(load_study(write_study(tmp_path, ratios="[5, 8]")), out)
    with pytest.raises(StudyError, match="different scenario"):
        prepare_study_dir(load_study(write_study(tmp_path, count=310)), out)


# --------------------------------------------------------------------------- real runs


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    """A real 4-case study (steady, a clog, and two PSD seeds) run with --jobs 2."""
    d = tmp_path_factory.mktemp("tiny")
    mfile = d / "my_flow.csv"  # the study's own measurements (test inputs; none are shipped)
    mfile.write_text("label,mean,std,unit,orifice_diameter_m,bulk_density_kg_m3\n20-75um,21.4,0.8,s/50g,0.00254,1750\n")
    clog = (
        f'measured = "{mfile}"\n'
        '[[case]]\nname = "clog"\nset = { "particles.diameter" = 0.28, "protocol.clog_time" = 0.4, '
        '"protocol.run_time" = 3.0 }\n'
        '[[psd]]\nlabel = "20-75um"\nfile = "psd_20-75um.csv"\ndiameter_ratio = 7\nseeds = [1, 2]\n'
    )
    f = write_study(d, ratios="[7]", extra=clog)
    out = d / "out"
    r = cli("study", f, "--out", out, "--jobs", "2", "--no-progress", timeout=400)
    assert r.returncode == 0, r.stdout + r.stderr
    return f, out


def test_real_study_regimes_and_analysis(tiny_study):
    from hopperflow.analysis.runs import analyze
    from hopperflow.io.files import json_safe

    f, out = tiny_study
    res = analyze(out)
    cases = {c.label: c for c in res.cases}
    assert set(cases) == {"Dd7", "clog", "psd-20-75um-s1", "psd-20-75um-s2"}
    assert cases["clog"].regime == "clogged"  # D/d = 2.5 arches
    assert cases["clog"].discharge.particles_left > 0
    assert cases["Dd7"].regime in ("steady", "decaying")
    assert cases["Dd7"].discharge.discharged_mass_kg > 0
    # the summary the runner wrote used the same classifier
    sm = json.loads((out / "cases" / "clog" / "summary.json").read_text())
    assert sm["regime"] == "clogged"
    # both powder seeds settled (the fill goes on past fill_time until they do): both compared
    assert cases["psd-20-75um-s1"].fill_problem == "" and cases["psd-20-75um-s2"].fill_problem == ""
    assert res.results.powders is not None and res.results.powders.rows[0].n_seeds == 2
    assert (out / "analysis.json").read_text() == json.dumps(json_safe(res.to_dict()), indent=2) + "\n"


def test_analyze_and_report_cli(tiny_study, tmp_path):
    _, out = tiny_study
    r = cli("analyze", out)
    assert r.returncode == 0, r.stderr
    assert "Beverloo" in r.stdout and "criterion" in r.stdout
    r = cli("analyze", out / "cases" / "Dd7")
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "cases" / "Dd7" / "analysis.json").read_text())["kind"] == "run"
    bad = tmp_path / "m.csv"
    bad.write_text("label,mean,unit\n20-75um,1.0,g/s\n")
    r = cli("analyze", out, "--measured", bad)
    assert r.returncode == 2 and str(bad) in r.stderr and "'std'" in r.stderr and "line 1" in r.stderr
    assert "Traceback" not in r.stderr


def test_kill_and_resume_gives_the_same_study(tmp_path):
    """SIGKILL the study in its second case, rerun: same cases, bitwise-equal results (the native
    engine is deterministic at a fixed thread count and resumes exactly from its checkpoint)."""
    f = write_study(tmp_path, name="kr", count=1000, fill=1.0, run=3.0, ratios="[6, 7]")
    ref = tmp_path / "ref"
    r = cli("study", f, "--out", ref, "--no-progress")
    assert r.returncode == 0, r.stderr
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "hopperflow.cli.study", "study", str(f), "--out", str(out), "--no-progress"],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    ck = out / "cases" / "Dd7" / "checkpoint.npz"
    t0 = time.time()
    while not ck.exists() and proc.poll() is None and time.time() - t0 < 200:
        time.sleep(0.05)
    assert proc.poll() is None, "the study finished before it could be killed; make the cases longer"
    time.sleep(0.3)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (out / "cases" / "Dd6" / "summary.json").exists()
    assert not (out / "cases" / "Dd7" / "summary.json").exists()
    r = cli("study", f, "--out", out, "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "1 already done" in r.stdout
    for name in ("Dd6", "Dd7"):
        a = json.loads((ref / "cases" / name / "summary.json").read_text())
        b = json.loads((out / "cases" / name / "summary.json").read_text())
        for key in (
            "particles_inserted",
            "discharged_mass_kg",
            "regime",
            "steady_flow_rate_kg_s",
            "bed_height_m",
            "packing_fraction",
            "simulated_time_s",
        ):
            assert a[key] == b[key], (name, key, a[key], b[key])
        assert (ref / "cases" / name / "timeseries.csv").read_text() == (
            out / "cases" / name / "timeseries.csv"
        ).read_text()
    assert sorted(p.name for p in (out / "cases").iterdir()) == sorted(p.name for p in (ref / "cases").iterdir())
    # the rerun of a finished study runs nothing
    r = cli("study", f, "--out", out, "--no-progress")
    assert "2 already done, 0 run now" in r.stdout
