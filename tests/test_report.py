"""The study report from a synthetic study directory (no engine needed)."""

import base64
import json
import re
from pathlib import Path

import numpy as np

from hopperflow.analysis.beverloo import beverloo_flow_rate
from hopperflow.io.particles import ParticleSet, save_bed
from hopperflow.model.scenario import load_scenario
from hopperflow.present.report import write_report

ROOT = Path(__file__).resolve().parents[1]


def fake_case(d: Path, ratio: float, steady: bool, rng, psd=None, seed=1):
    d.mkdir(parents=True)
    s = load_scenario(
        "quick",
        [
            f"particles.diameter={1.0 / ratio}",
            "hopper.outlet_diameter=1.0",
            "hopper.cylinder_radius=3.0",
            f"protocol.seed={seed}",
        ],
    )
    if psd:
        from hopperflow.model.scenario import PSD

        s.particles.psd = PSD(
            kind="sieve",
            file=str(Path(__import__("hopperflow").__file__).resolve().parent / "examples" / psd),
            label=psd,
        )
    s.write(d / "scenario.toml")
    dt = 0.05
    t = np.arange(1, 401) * dt
    q0 = float(beverloo_flow_rate(1.0, 1.0 / ratio, 3000.0, 0.58, 1.5))
    rate = q0 * np.ones_like(t) if steady else q0 * np.exp(-t / 3.0)
    m = np.cumsum(rng.poisson(rate * dt / 1.0)).astype(float)
    n = 20000 - m
    with open(d / "timeseries.csv", "w") as fh:
        fh.write("time_s,discharged_mass_kg,flow_rate_kg_s,particles_in_hopper,kinetic_energy_J,max_overlap_ratio\n")
        for ti, mi, ni in zip(t, m, n):
            fh.write(f"{ti},{mi},0,{ni},0,0\n")
    h = 3.0 if steady else 0.5
    (d / "summary.json").write_text(
        json.dumps(
            {
                "outlet_diameter_m": 1.0,
                "particle_diameter_m": 1.0 / ratio,
                "density_kg_m3": 3000.0,
                "packing_fraction": 0.6,
                "bed_height_m": h,
                "seed": seed,
                "particles_inserted": 20000,
            }
        )
    )
    pos = rng.uniform(-1, 1, (500, 3)) * [2.5, 0.2, 1.0] + [0, 0, 0.5]
    save_bed(d / "bed.npz", ParticleSet(pos, np.full(500, 1.0 / ratio), np.full(500, 3000.0)))
    return s


def synthetic_study(tmp_path):
    rng = np.random.default_rng(0)
    cases = []
    for ratio, steady in [(5, True), (8, True), (10, True), (15, False), (20, False)]:
        name = f"Dd{ratio}"
        s = fake_case(tmp_path / "cases" / name, ratio, steady, rng)
        cases.append({"name": name, "kind": "series", "diameter_ratio": ratio, "scenario": s.to_dict()})
    for seed in (1, 2):
        name = f"psd-20-75um-s{seed}"
        s = fake_case(tmp_path / "cases" / name, 10, True, rng, psd="psd_20-75um.csv", seed=seed)
        cases.append(
            {
                "name": name,
                "kind": "psd",
                "diameter_ratio": 10,
                "psd_label": "20-75um",
                "seed": seed,
                "psd_mean_diameter_raw_m": 40e-6,
                "scenario": s.to_dict(),
            }
        )
    cases.append({"name": "Dd12.5", "kind": "series", "diameter_ratio": 12.5, "scenario": cases[0]["scenario"]})
    # the study's own measured-flow file (test inputs; hopperflow ships no measurements)
    mfile = tmp_path / "my_measured.csv"
    mfile.write_text(
        "label,mean,std,unit,orifice_diameter_m,bulk_density_kg_m3\n"
        "20-75um,21.4,0.8,s/50g,0.00254,1750\n32-75um,18.2,0.5,s/50g,0.00254,1690\n"
    )
    (tmp_path / "manifest.json").write_text(json.dumps({"name": "synthetic", "measured": str(mfile), "cases": cases}))


def test_report_from_synthetic_study(tmp_path):
    synthetic_study(tmp_path)
    html, md = write_report(tmp_path)
    text = md.read_text()
    for fig in ("snapshot.png", "psd.png", "flow_rate_cases.png", "beverloo.png", "bed_height.png", "powders.png"):
        assert (tmp_path / "report_files" / fig).is_file()
        assert f"report_files/{fig}" in text
    assert "Dd12.5 (not started)" in text
    assert "D/d = 10: steady" in text and "D/d = 20: decaying" in text
    # the C-only fit over the three steady cases recovers the synthetic C (particle density, k = 1.5)
    # no analysis.json from `analyze`: the report ran its own and wrote it beside its figures
    assert not (tmp_path / "analysis.json").exists()
    an = json.loads((tmp_path / "report_analysis.json").read_text())
    assert "report_analysis.json" in text and "Analysis run by the report" in text
    fit = an["beverloo"]["C_particle"]
    assert fit["n_cases"] == 3 and abs(fit["params"]["C"]["value"] - 0.58) < 0.02
    # docs/analysis.md: every case left out is named, the polydisperse ones too
    assert {e["label"] for e in fit["excluded"]} == {"Dd15", "Dd20", "psd-20-75um-s1", "psd-20-75um-s2"}
    assert "polydisperse cases are left out of the fit" in text
    assert an["criterion"]["n_agree"] == 5
    h = html.read_text()
    imgs = re.findall(r'src="data:image/png;base64,([^"]+)"', h)
    assert len(imgs) == 6 and all(base64.b64decode(i)[:4] == b"\x89PNG" for i in imgs)
    assert "report_files" not in h  # self-contained


def test_report_reads_the_analysis_that_analyze_wrote(tmp_path):
    """`hopperflow report` must not overwrite the analysis.json written by `analyze` with chosen
    options: it reads it (and says so), or, when that file is out of date, writes its own."""
    from hopperflow.analysis.runs import analyze

    synthetic_study(tmp_path)
    analyze(tmp_path, g=9.8, k=1.2, a=2.4, threshold=3.0)
    from typer.testing import CliRunner

    from hopperflow.cli import app

    before = (tmp_path / "analysis.json").read_bytes()
    r = CliRunner().invoke(app, ["report", str(tmp_path)])  # the command says which analysis it shows
    assert r.exit_code == 0, r.output
    assert (tmp_path / "analysis.json").read_bytes() == before  # ab06e25 overwrote it with defaults
    opts = json.loads(before)["options"]
    assert (opts["g"], opts["k"], opts["a"], opts["threshold"]) == (9.8, 1.2, 2.4, 3.0)
    assert not (tmp_path / "report_analysis.json").exists()
    out = r.output.replace("\n", "")
    assert "Analysis read from" in out and str(tmp_path / "analysis.json") in out
    assert "g = 9.8" in out and "threshold = 3.0" in out
    text = (tmp_path / "report.md").read_text()
    assert "Analysis read from" in text
    assert "Π_h > 3" in text or "pi_h > 3" in text  # the criterion threshold chosen in analyze
    # a case finished since: the report re-analyses with the recorded options into its own file
    fake_case(tmp_path / "cases" / "Dd12.5", 12.5, True, np.random.default_rng(5))
    paths = write_report(tmp_path)
    assert (tmp_path / "analysis.json").read_bytes() == before
    own = json.loads((tmp_path / "report_analysis.json").read_text())
    assert own["options"]["g"] == 9.8 and own["options"]["threshold"] == 3.0
    assert "Dd12.5" in {c["label"] for c in own["cases"]}
    assert "does not cover" in paths.analysis and "left unchanged" in paths.analysis


def test_report_flags_cases_whose_fill_is_incomplete(tmp_path):
    """The end of the fill (docs/physics.md, "Protocol and measurements"): the case table marks a case whose bed is not the requested, settled bed (here
    an old summary with fewer spheres inserted than requested, and a new one saying it did not
    settle) and analysis.json leaves it out of the powder comparison with the reason."""
    rng = np.random.default_rng(1)
    cases = []
    for ratio in (5, 8, 10):
        s = fake_case(tmp_path / "cases" / f"Dd{ratio}", ratio, True, rng)
        cases.append({"name": f"Dd{ratio}", "kind": "series", "diameter_ratio": ratio, "scenario": s.to_dict()})
    for seed in (1, 2, 3):
        name = f"psd-20-75um-s{seed}"
        s = fake_case(tmp_path / "cases" / name, 10, True, rng, psd="psd_20-75um.csv", seed=seed)
        cases.append(
            {
                "name": name,
                "kind": "psd",
                "diameter_ratio": 10,
                "psd_label": "20-75um",
                "seed": seed,
                "psd_mean_diameter_raw_m": 40e-6,
                "scenario": s.to_dict(),
            }
        )
    p = tmp_path / "cases" / "psd-20-75um-s1" / "summary.json"
    sm = json.loads(p.read_text())
    p.write_text(json.dumps({**sm, "particles_requested": 20000, "particles_inserted": 3000}))
    p = tmp_path / "cases" / "psd-20-75um-s2" / "summary.json"
    sm = json.loads(p.read_text())
    p.write_text(json.dumps({**sm, "bed_settled": False, "fill_problem": "bed not settled (kinetic energy 0.5 J)"}))
    (tmp_path / "manifest.json").write_text(json.dumps({"name": "synthetic", "cases": cases}))
    html, md = write_report(tmp_path)
    text = md.read_text()
    rows = {}
    for ln in text.splitlines():  # the case table comes first
        if ln.startswith("| psd-") or ln.startswith("| Dd"):
            rows.setdefault(ln.split("|")[1].strip(), ln)
    assert "NOT USED: 3000 of 20000 spheres in the bed" in rows["psd-20-75um-s1"]
    assert "NOT USED: bed not settled" in rows["psd-20-75um-s2"]
    assert "| ok |" in rows["psd-20-75um-s3"] and "| ok |" in rows["Dd10"]
    an = json.loads((tmp_path / "report_analysis.json").read_text())  # report never writes analysis.json
    row = an["powders"]["rows"][0]
    assert row["n_seeds"] == 1 and len(row["excluded"]) == 2
    assert "NOT USED" in html.read_text()


def test_report_keeps_every_section_in_both_formats(tmp_path):
    """write_report is written section by section (present/report.py): the study report still has
    every section, in the same order, in the Markdown and in the HTML, and a run's report its own."""
    synthetic_study(tmp_path)
    html, md = write_report(tmp_path)
    sections = ["Findings", "Figures", "Cases", "Beverloo fits", "Bed-height criterion", "Powders"]
    assert [ln[3:] for ln in md.read_text().splitlines() if ln.startswith("## ")] == sections
    assert re.findall(r"<h2>([^<]*)</h2>", html.read_text()) == sections
    text = md.read_text()
    assert text.index("cases finished") < text.index("## Findings")  # the overview before the findings
    for table_head in ("| case | D/d |", "| fit | density |", "| case | Q (kg/s) | Beverloo", "| PSD | device |"):
        assert table_head in text, table_head
    html_run, md_run = write_report(tmp_path / "cases" / "Dd10", out_dir=tmp_path / "run_report")
    assert [ln[3:] for ln in md_run.read_text().splitlines() if ln.startswith("## ")] == ["Case"]
    assert "snapshot.png" in md_run.read_text() and "flow_rate_cases.png" in md_run.read_text()
    assert re.findall(r"<h2>([^<]*)</h2>", html_run.read_text()) == ["Case"]
