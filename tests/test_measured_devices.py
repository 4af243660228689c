"""Measured data (docs/analysis.md): a device column, duplicates refused, the size correction names its
k and whether it was fitted, captions name the file used, the shipped template holds no
measurements and is refused; every measured number here comes from the test's own file."""

import json
import re
from pathlib import Path

import pytest

import hopperflow
from hopperflow.analysis import MeasuredFlowError, compare_powders, read_measured_flow
from hopperflow.analysis.experiment import is_shipped_example

TEMPLATE = Path(hopperflow.__file__).resolve().parent / "examples" / "measured_flow_template.csv"
HEAD = "label,mean,std,unit,orifice_diameter_m,bulk_density_kg_m3"
# test inputs (not measurements): two powders in a Hall-like device
ROWS = ("20-75um,21.4,0.8,s/50g,0.00254,1750", "32-75um,18.2,0.5,s/50g,0.00254,1690")


def write(tmp_path, *lines, name="m.csv"):
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n")
    return p


def sim_cases():
    return [
        dict(
            label=f"psd-20-75um-s{s}",
            psd_label="20-75um",
            regime="steady",
            flow_rate_kg_s=q,
            density_kg_m3=3000.0,
            packing_fraction=0.6,
            outlet_diameter_m=1.0,
            diameter_ratio=10.0,
            psd_mean_diameter_raw_m=40e-6,
        )
        for s, q in ((1, 100.0), (2, 104.0))
    ]


def test_a_second_row_for_the_same_label_is_refused(tmp_path):
    """A Carney funnel row below the Hall one, with no device column: it silently replaced the
    first before."""
    p = write(tmp_path, HEAD, "20-75um,21.4,0.8,s/50g,0.00254,1750", "20-75um,9.1,0.4,s/50g,0.00508,1750")
    with pytest.raises(MeasuredFlowError, match=r"line 3: label '20-75um' .*already given on line 2.*'device'"):
        read_measured_flow(p)
    p = write(tmp_path, HEAD + ",device", "a,1,0,g/s,,,Hall", "a,2,0,g/s,,,Hall")
    with pytest.raises(MeasuredFlowError, match=r"label 'a' and device 'Hall' already given on line 2"):
        read_measured_flow(p)


def test_one_label_several_devices(tmp_path):
    p = write(
        tmp_path,
        HEAD + ",device",
        "20-75um,21.4,0.8,s/50g,0.00254,1750,Hall",
        "20-75um,9.1,0.4,s/50g,0.00508,1750,Carney",
    )
    meas = read_measured_flow(p)
    assert [(m.label, m.device) for m in meas] == [("20-75um", "Hall"), ("20-75um", "Carney")]
    r = compare_powders(sim_cases(), meas, k=1.5, measured_file=str(p))
    rows = [x for x in r.rows if x.label == "20-75um"]
    assert [x.device for x in rows] == ["Hall", "Carney"]
    assert rows[0].measured_kg_s == pytest.approx(0.05 / 21.4) and rows[1].measured_kg_s == pytest.approx(0.05 / 9.1)
    assert rows[0].n_seeds == rows[1].n_seeds == 2 and rows[0].q_star == rows[1].q_star
    assert rows[1].predicted_device_kg_s > rows[0].predicted_device_kg_s  # the wider orifice
    assert not r.shipped_example


def own_file(tmp_path, name="my_flow.csv"):
    return write(tmp_path, HEAD, *ROWS, name=name)


def test_the_shipped_file_is_a_template_without_measurements():
    text = TEMPLATE.read_text()
    rows = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    assert rows == ["label,mean,std,unit,device,orifice_diameter_m,bulk_density_kg_m3"]  # the header only
    assert "NO MEASUREMENTS" in text and "kg/m^3" in text and "s/50g" in text
    assert not (TEMPLATE.parent / "measured_flow.csv").exists()
    with pytest.raises(MeasuredFlowError, match=r"template holds no measurements.*copy it"):
        read_measured_flow(TEMPLATE)


def test_size_correction_names_its_k_and_whether_fitted(tmp_path):
    meas = read_measured_flow(own_file(tmp_path))
    fixed = compare_powders(sim_cases(), meas, k=1.5)
    row = [x for x in fixed.rows if x.label == "20-75um"][0]
    # D/d = 10 simulated, 2.54 mm / 40 µm = 63.5 at the device: [(1 − 1.5/63.5)/(1 − 1.5/10)]^2.5
    factor = ((1 - 1.5 / 63.5) / (1 - 1.5 / 10)) ** 2.5
    assert f"factor {factor:.3g}" in row.size_correction
    assert "k = 1.5 (fixed, not fitted)" in row.size_correction and "D/d = 63.5" in row.size_correction
    fitted = compare_powders(sim_cases(), meas, k=1.2, k_fitted=True)
    assert "k = 1.2 (fitted by the Ck fit)" in [x for x in fitted.rows if x.label == "20-75um"][0].size_correction
    assert is_shipped_example(TEMPLATE) and not is_shipped_example(tmp_path / "my_flow.csv")


def _report_texts(tmp_path, measured, monkeypatch):
    import hopperflow.present.plots as plotting
    from hopperflow.present.report import write_report
    from test_report import synthetic_study

    synthetic_study(tmp_path)
    texts = {}
    original = plotting.plot_powders

    def spy(rows, path, **kw):
        out = original(rows, path, **kw)
        texts["shipped_example"] = kw.get("shipped_example")
        return out

    monkeypatch.setattr(plotting, "plot_powders", spy)
    html, md = write_report(tmp_path, measured=measured)
    return md.read_text(), texts


def test_captions_name_the_file_used_and_the_template_is_refused(tmp_path, monkeypatch):
    from hopperflow.analysis.runs import AnalysisError

    own = write(tmp_path, HEAD + ",device", "20-75um,20.0,0.5,s/50g,0.00254,1750,Hall", name="mine.csv")
    text, seen = _report_texts(tmp_path / "a", str(own), monkeypatch)
    cap = [ln for ln in text.splitlines() if "vs measured (red circles" in ln][0]
    assert str(own) in cap and "illustrative" not in cap and "shipped" not in cap
    assert seen["shipped_example"] is False
    assert re.search(r"k = 1\.\d+ \((fixed, not fitted|fitted by the Ck fit)\)", cap)
    # the manifest's own file (the synthetic study's, in its directory) is named too
    text, seen = _report_texts(tmp_path / "b", None, monkeypatch)
    cap = [ln for ln in text.splitlines() if "vs measured (red circles" in ln][0]
    assert str(tmp_path / "b" / "my_measured.csv") in cap and seen["shipped_example"] is False
    # the shipped template draws no series: it is refused
    with pytest.raises((MeasuredFlowError, AnalysisError), match="template holds no measurements"):
        _report_texts(tmp_path / "c", str(TEMPLATE), monkeypatch)


def test_without_a_measured_file_no_measured_series_is_drawn(tmp_path):
    from hopperflow.present.report import _fmt, write_report
    from test_report import synthetic_study

    synthetic_study(tmp_path)
    m = json.loads((tmp_path / "manifest.json").read_text())
    m.pop("measured")
    (tmp_path / "manifest.json").write_text(json.dumps(m))
    html, md = write_report(tmp_path)
    text = md.read_text()
    cap = [ln for ln in text.splitlines() if "vs measured (red circles" in ln][0]
    assert "No measured-flow file." in cap
    header = [ln.split("|") for ln in text.splitlines() if ln.startswith("| PSD | device")][0]
    assert header[8].strip() == "measured (g/s)"
    rows = [ln.split("|") for ln in text.splitlines() if ln.startswith("| 20-75um")]
    assert rows and all(r[8].strip() == _fmt(None) for r in rows), rows  # the "measured (g/s)" column


def test_figure_carries_the_shipped_mark(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    import hopperflow.present.plots as plotting

    rows = json.loads(
        json.dumps(compare_powders(sim_cases(), read_measured_flow(own_file(tmp_path)), k=1.5).to_dict())
    )["rows"]
    found = {}

    def keep(fig):
        found["texts"] = [t.get_text() for ax in fig.axes for t in ax.texts]

    monkeypatch.setattr(plotting.plt, "close", keep)
    plotting.plot_powders(rows, tmp_path / "p.png", device=True, shipped_example=True)
    assert any("SHIPPED EXAMPLE DATA" in t for t in found["texts"])
    plotting.plot_powders(rows, tmp_path / "q.png", device=True, shipped_example=False)
    assert not any("SHIPPED" in t for t in found["texts"])
