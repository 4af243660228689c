"""Analysis results stay typed objects until they are written. ``analyze`` and
``StudyAnalysis(...).run().results`` return dataclasses (cases, fits, criterion, powders); their
``to_dict()`` is exactly what analysis.json holds, keys in the documented order."""

import json

import numpy as np
import pytest

from hopperflow.analysis import (
    Analysis,
    BeverlooFit,
    CaseRecord,
    CriterionResult,
    FitFailure,
    MissingCase,
    PowderComparison,
    PowderRow,
    RegimeResult,
    StudyAnalysis,
    StudyResults,
    analyze,
    analyze_run,
    bed_height_criterion,
    compare_powders,
    fit_beverloo,
)
from hopperflow.io.files import json_safe
from test_report import fake_case, synthetic_study

# a case's entry of analysis.json, in order (docs/analysis.md); summary_regime and
# summary_regime_parameters come between regime_parameters and flow_rate_kg_s when present
CASE_KEYS = [
    "label",
    "run_dir",
    "diameter_ratio",
    "psd_label",
    "polydisperse",
    "seed",
    "engine",
    "outlet_diameter_m",
    "particle_diameter_m",
    "density_kg_m3",
    "packing_fraction",
    "bulk_density_kg_m3",
    "particles_requested",
    "particles_inserted",
    "bed_settled",
    "hopper_full",
    "fill_problem",
    "bed_height_m",
    "bed_height_above_outlet_m",
    "n_layers",
    "pi_h",
    "pi_p",
    "wall_time_s",
    "simulated_time_s",
    "stop_reason",
    "psd_mean_diameter_raw_m",
    "regime",
    "steady_flow_rate_kg_s",
    "steady_flow_rate_err_kg_s",
    "peak_flow_rate_kg_s",
    "peak_time_s",
    "decay_time_s",
    "decay_time_err_s",
    "decay_initial_rate_kg_s",
    "plateau_start_s",
    "plateau_end_s",
    "plateau_fraction",
    "mean_flow_rate_kg_s",
    "discharged_mass_kg",
    "flow_end_s",
    "flow_stopped",
    "particles_initial",
    "particles_left",
    "reason",
    "counting",
    "regime_parameters",
    "flow_rate_kg_s",
    "q_star",
]


def _as_written(obj) -> str:
    """The text hopperflow.io.files.write_json gives ``obj``."""
    return json.dumps(json_safe(obj), indent=2) + "\n"


def test_analyze_a_study_returns_typed_results(tmp_path):
    synthetic_study(tmp_path)
    an = analyze(tmp_path)
    assert isinstance(an, Analysis) and an.kind == "study" and isinstance(an.results, StudyResults)
    assert an.options is not None and an.options["g"] == 9.81
    r = an.results
    assert len(r.cases) == 7 and all(isinstance(c, CaseRecord) for c in r.cases)
    assert all(isinstance(c.discharge, RegimeResult) for c in r.cases)
    cases = {c.label: c for c in r.cases}
    c10 = cases["Dd10"]
    assert c10.regime == c10.discharge.regime == "steady"
    assert c10.flow_rate_kg_s == c10.discharge.steady_flow_rate_kg_s > 0
    assert c10.diameter_ratio == 10 and c10.outlet_diameter_m == 1.0 and c10.bulk_density_kg_m3 == 3000.0 * 0.6
    assert c10.q_star == pytest.approx(c10.flow_rate_kg_s / (1800.0 * np.sqrt(9.81)))
    assert cases["Dd20"].regime == "decaying" and cases["Dd20"].discharge.decay_time_s > 0
    assert cases["psd-20-75um-s1"].polydisperse and cases["psd-20-75um-s1"].psd_label == "20-75um"
    assert r.missing == [MissingCase("Dd12.5", "not started")]
    # the Beverloo fits, by name: the C-only fit over the three steady cases recovers C = 0.58
    assert set(r.beverloo) == {f"{f}_{d}" for f in ("C", "Ck", "Cka") for d in ("particle", "bulk")} | {
        "C_particle_g9.8"
    }
    fit = r.beverloo["C_particle"]
    assert isinstance(fit, BeverlooFit)
    assert fit.n_cases == 3 and fit.params["C"].value == pytest.approx(0.58, abs=0.02) and fit.params["k"].fixed
    # docs/analysis.md: every case left out is named, the polydisperse ones too
    assert {label for label, _ in fit.excluded} == {"Dd15", "Dd20", "psd-20-75um-s1", "psd-20-75um-s2"}
    assert dict(fit.excluded)["psd-20-75um-s1"].startswith("polydisperse cases are left out of the fit")
    assert isinstance(r.criterion, CriterionResult)
    assert r.criterion.quantity == "pi_h" and r.criterion.n_agree == 5 and r.criterion.rows[0].label == "Dd5"
    assert isinstance(r.powders, PowderComparison) and isinstance(r.powders.rows[0], PowderRow)
    row = r.powders.rows[0]
    assert row.label == "20-75um" and row.n_seeds == 2 and row.measured_kg_s is not None
    # analysis.json is written from to_dict(), and only from it: the same bytes
    text = (tmp_path / "analysis.json").read_text()
    assert text == _as_written(an.to_dict())
    data = json.loads(text)
    assert list(data) == ["kind", "options", "cases", "missing", "beverloo", "criterion", "powders"]
    assert [list(c) for c in data["cases"]] == [CASE_KEYS] * 7
    assert data["beverloo"]["C_particle"] == json_safe(fit.to_dict())
    assert data["criterion"] == json_safe(r.criterion.to_dict())
    # StudyAnalysis(...).run().results: the same typed results, the same content
    again = StudyAnalysis(tmp_path).run()
    assert isinstance(again.results.cases[0], CaseRecord) and isinstance(again.results.criterion, CriterionResult)
    assert _as_written(again.analysis().to_dict()) == text


def test_failed_fits_are_typed_failures(tmp_path):
    rng = np.random.default_rng(4)
    cases = []
    for ratio in (15, 20):
        s = fake_case(tmp_path / "cases" / f"Dd{ratio}", ratio, False, rng)
        cases.append({"name": f"Dd{ratio}", "kind": "series", "diameter_ratio": ratio, "scenario": s.to_dict()})
    (tmp_path / "manifest.json").write_text(json.dumps({"name": "decaying", "cases": cases}))
    an = analyze(tmp_path)
    fails = an.results.beverloo
    assert all(isinstance(f, FitFailure) for f in fails.values())
    f = fails["Ck_bulk"]
    assert (f.fit, f.density) == ("Ck", "bulk") and "no steady cases" in f.error
    data = json.loads((tmp_path / "analysis.json").read_text())
    assert data["beverloo"]["Ck_bulk"] == {"error": f.error, "fit": "Ck", "density": "bulk"}
    assert data["beverloo"]["C_particle_g9.8"] == {"error": fails["C_particle_g9.8"].error}
    assert an.results.powders is None and data["powders"] is None


def test_analyze_a_run_returns_its_typed_case(tmp_path):
    run = tmp_path / "run"
    fake_case(run, 10, True, np.random.default_rng(2))
    an = analyze(run)
    assert an.kind == "run" and an.options is None and len(an.cases) == 1
    rec = an.cases[0]
    assert isinstance(rec, CaseRecord) and rec.label == "run" and rec.regime == "steady"
    text = (run / "analysis.json").read_text()
    assert text == _as_written({"kind": "run", "cases": [rec.to_dict()]}) == _as_written(an.to_dict())
    assert list(json.loads(text)["cases"][0]) == CASE_KEYS
    # a summary that disagrees: kept, typed, and written between regime_parameters and flow_rate_kg_s
    sm = json.loads((run / "summary.json").read_text())
    (run / "summary.json").write_text(json.dumps({**sm, "regime": "clogged", "regime_parameters": {"x": 1}}))
    rec = analyze_run(run)
    assert rec.summary_regime == "clogged" and rec.summary_regime_parameters == {"x": 1}
    i = CASE_KEYS.index("regime_parameters") + 1
    assert list(rec.to_dict()) == CASE_KEYS[:i] + ["summary_regime", "summary_regime_parameters"] + CASE_KEYS[i:]


def test_across_case_analyses_take_records_or_their_json(tmp_path):
    """fit_beverloo, bed_height_criterion and compare_powders give the same result from CaseRecord
    objects and from the dicts read back from analysis.json (what the report uses)."""
    synthetic_study(tmp_path)
    an = analyze(tmp_path)
    typed = an.results.cases
    read = json.loads((tmp_path / "analysis.json").read_text())["cases"]
    mono_t = [c for c in typed if not c.polydisperse]
    mono_r = [c for c in read if not c["polydisperse"]]
    for fit in ("C", "Ck"):
        assert fit_beverloo(mono_t, fit=fit).to_dict() == fit_beverloo(mono_r, fit=fit).to_dict()
    assert bed_height_criterion(mono_t).to_dict() == bed_height_criterion(mono_r).to_dict()
    poly_t = [c for c in typed if c.polydisperse]
    poly_r = [c for c in read if c["polydisperse"]]
    assert compare_powders(poly_t, k=1.5).to_dict() == compare_powders(poly_r, k=1.5).to_dict()
    with pytest.raises(TypeError, match="CaseRecord or a dict"):
        bed_height_criterion([42])
