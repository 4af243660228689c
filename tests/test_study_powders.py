"""The `powders` study preset and its report's comparison of the two sieve cuts (issue: powders
as a lab measures them). The preset is loaded and validated (not run: docs/powders.md gives its
cost); the comparison is checked on synthetic analysis entries of known flow times."""

from __future__ import annotations

import math

import pytest

from hopperflow.present.funnel import cut_comparisons, lab_rows, lab_table, powder_name
from hopperflow.workflows.study import load_study


def _case(label, funnel, t, err, psd, bond=None):
    return {
        "label": label,
        "funnel": {"hall": "Hall (ASTM B213)", "carney": "Carney (ASTM B964)"}[funnel],
        "flow_time_s_per_50g": t,
        "flow_time_s_per_50g_err": err,
        "psd_label": psd,
        "bulk_density_kg_m3": 1800.0,
        "regime": "steady",
        "bond_number_median": bond,
    }


def test_the_powders_preset_loads_two_cuts_two_conditions_two_funnels_two_seeds():
    study = load_study("powders")
    names = [c.name for c in study.cases]
    assert len(names) == 16 and len(set(names)) == 16
    assert {powder_name(n) for n in names} == {"32-75um_dry", "20-75um_dry", "32-75um_cohesive", "20-75um_cohesive"}
    shapes = {c.scenario["hopper"].get("shape") for c in study.cases}
    assert shapes == {"hall", "carney"}
    cohesive = [c for c in study.cases if "cohesive" in c.name]
    assert cohesive and all(c.scenario["contact"]["normal"] == "jkr" for c in cohesive)
    assert all(c.scenario["contact"]["surface_energy"] == pytest.approx(2e-5) for c in cohesive)
    assert all(c.scenario["particles"]["coarse_grain"] == 7.0 for c in study.cases)


def test_the_seed_suffix_of_a_varied_seed_is_taken_out():
    assert powder_name("32-75um_dry_hall-seed2") == "32-75um_dry"


def test_the_report_says_which_cut_flows_faster_and_by_how_much():
    cases = [
        _case("32-75um_dry_hall-seed1", "hall", 30.0, 0.5, "32-75um"),
        _case("32-75um_dry_hall-seed2", "hall", 32.0, 0.5, "32-75um"),
        _case("20-75um_dry_hall-seed1", "hall", 40.0, 0.5, "20-75um"),
        _case("20-75um_dry_hall-seed2", "hall", 42.0, 0.5, "20-75um"),
        _case("32-75um_cohesive_carney-seed1", "carney", 10.0, 1.0, "32-75um", bond=1.75),
        _case("20-75um_cohesive_carney-seed1", "carney", 10.5, 1.0, "20-75um", bond=3.2),
    ]
    lines = cut_comparisons(lab_rows(cases))
    assert len(lines) == 2
    hall = next(line for line in lines if line.startswith("Hall funnel, dry"))
    # the means 31 and 41 s/50 g, each ± 1/sqrt(2)·2/... : the standard error of two seeds is 1.0
    assert "32-75um flows faster than 20-75um" in hall and "10.0 +- 1.41" in hall and "resolved (> 2 sigma)" in hall
    assert f"{100 * 10 / 31:.3g} %" in hall
    carney = next(line for line in lines if line.startswith("Carney funnel, cohesive"))
    assert "NOT resolved" in carney and f"{math.hypot(1, 1):.3g}" in carney
    tab = lab_table(cases)
    assert tab is not None and tab["headers"][-1] == "Bo (median)"
    assert any(row[0] == "20-75um_cohesive" and row[-1] == "3.20" for row in tab["rows"])
    assert any(row[0] == "20-75um_dry" and row[-1] == "0 (dry)" for row in tab["rows"])
    assert tab["notes"][1:] == lines
