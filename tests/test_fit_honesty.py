"""Fits that say what they are (docs/analysis.md): degrees of freedom, 95 % intervals, χ²_red and a
plain verdict, every excluded case named, the criterion's judged and unjudged cases, and the
bed-height criterion of a bed that ends in the cone (a funnel)."""

import json

import numpy as np
import pytest

from hopperflow.analysis import FitError, bed_height_criterion, beverloo_flow_rate, fit_beverloo
from hopperflow.analysis.criterion import bed_numbers

D, RHO = 1.0, 2500.0


def case(label, ratio, q, err, regime="steady", **kw):
    kw = {"polydisperse": False, **kw}
    return dict(
        label=label,
        regime=regime,
        steady_flow_rate_kg_s=q,
        steady_flow_rate_err_kg_s=err,
        outlet_diameter_m=D,
        particle_diameter_m=D / ratio,
        density_kg_m3=RHO,
        packing_fraction=0.6,
        fill_problem="",
        bed_height_m=3.0,
        **kw,
    )


def q_bev(ratio):
    return float(beverloo_flow_rate(D, D / ratio, RHO, 0.58, 1.5))


def test_two_point_fit_has_one_dof_for_C_and_none_for_Ck():
    cs = [case("Dd8", 8, q_bev(8) * 1.03, 20.0), case("Dd12", 12, q_bev(12) * 0.97, 10.0)]
    with pytest.raises(FitError, match=r"not enough cases: Beverloo fit 'Ck' has 2 free parameter\(s\).*got 2"):
        fit_beverloo(cs, fit="Ck")
    r = fit_beverloo(cs, fit="C")
    assert r.dof == 1
    C = r.params["C"]
    # the 95 % interval uses t(0.975, 1) = 12.7: about 13 σ wide on each side, and it is what is shown
    assert C.ci_high - C.value == pytest.approx(12.706 * C.stderr, rel=1e-3)
    text = r.describe()
    assert f"C = {C.value:.4g} [95 % CI {C.ci_low:.4g}, {C.ci_high:.4g}] (σ = {C.stderr:.2g})" in text
    assert "±" not in text


def test_chi2_verdict_and_largest_residual():
    ratios = [5, 6, 8, 10, 12, 15]
    good = [case(f"Dd{x}", x, q_bev(x) * (1 + 0.01 * (-1) ** i), 0.01 * q_bev(x)) for i, x in enumerate(ratios)]
    r = fit_beverloo(good, fit="C")
    assert r.verdict.startswith("Beverloo holds within errors") and r.chi2_p_value > 0.01
    bad = [dict(c) for c in good]
    bad[2]["steady_flow_rate_kg_s"] *= 1.3  # Dd8 30 % above, errors 1 %
    r = fit_beverloo(bad, fit="C")
    assert r.chi2_reduced > 10 and r.chi2_p_value < 1e-6
    assert r.verdict.startswith(f"Beverloo does not hold within errors: χ²_red = {r.chi2_reduced:.3g}")
    assert "largest residual at Dd8" in r.verdict
    assert r.to_dict()["verdict"] == r.verdict


def test_every_excluded_case_is_named_and_polydisperse_cases_say_so():
    cs = [
        case("psd-a-s1", 10, q_bev(10), 5.0, polydisperse=True),
        case("psd-a-s2", 10, q_bev(10), 5.0, polydisperse=True),
    ]
    with pytest.raises(FitError) as err:
        fit_beverloo(cs, fit="C")
    msg = str(err.value)
    assert "psd-a-s1: polydisperse cases are left out of the fit" in msg and "psd-a-s2" in msg
    assert "excluded: )" not in msg


def test_study_of_polydisperse_steady_cases_names_them(tmp_path):
    """Two steady polydisperse cases: the study's fit said "no steady cases to fit (excluded: )"
    before (the cases were filtered out before the fit), and the criterion "0/0 agree"."""
    from hopperflow.analysis import analyze
    from test_report import fake_case

    rng = np.random.default_rng(2)
    cases = []
    for seed in (1, 2):
        name = f"psd-20-75um-s{seed}"
        s = fake_case(tmp_path / "cases" / name, 10, True, rng, psd="psd_20-75um.csv", seed=seed)
        cases.append(
            {"name": name, "kind": "psd", "diameter_ratio": 10, "psd_label": "20-75um", "seed": seed}
            | {"scenario": s.to_dict()}
        )
    (tmp_path / "manifest.json").write_text(json.dumps({"name": "poly", "cases": cases}))
    an = analyze(tmp_path)
    err = an.results.beverloo["C_particle"].error
    assert "psd-20-75um-s1: polydisperse cases are left out of the fit" in err and "psd-20-75um-s2" in err
    cr = an.results.criterion
    assert cr.rows == [] and {a for a, _ in cr.excluded} == {"psd-20-75um-s1", "psd-20-75um-s2"}
    assert cr.summary().startswith("0 of 0 judged cases agree (no case could be judged); not judged: psd-20-75um-s1")
    from hopperflow.present.tables import analysis_text

    text = analysis_text(json.loads((tmp_path / "analysis.json").read_text()), 200)
    assert "no case could be judged" in text and "polydisperse cases are left out of the fit" in text


def test_criterion_says_which_cases_it_judged():
    cs = [
        case("Dd5", 5, 1.0, 0.1),
        case("Dd20", 20, 1.0, 0.1, regime="decaying"),
        case("clog", 2.5, 1.0, 0.1, regime="clogged"),
        case("short", 10, 1.0, 0.1) | {"fill_problem": "900 of 1000 spheres in the bed"},
        case("psd", 10, 1.0, 0.1, polydisperse=True),
    ]
    r = bed_height_criterion(cs)
    assert [row.label for row in r.rows] == ["Dd5", "Dd20", "clog"]
    assert r.n_tested == 2 and r.n_agree == 1  # Dd20: Π_h = 3 > 2 predicts steady, observed decaying
    s = r.summary()
    assert s.startswith("1 of 2 judged cases agree (Dd5, Dd20); not judged: clog: regime is clogged")
    assert "short: fill incomplete: 900 of 1000 spheres in the bed" in s and "psd: polydisperse" in s
    assert r.to_dict()["excluded"][0] == {"label": "short", "reason": "fill incomplete: 900 of 1000 spheres in the bed"}


def test_funnel_bed_in_the_cone_has_no_negative_pi_h(tmp_path):
    """A funnel filled into its cone: the surface is below the cone–cylinder junction, h < 0. The
    summary, the case record and the criterion say "not applicable" instead of Π_h < 0."""
    from hopperflow.analysis.regime import classify_discharge
    from hopperflow.engines.base import EngineOutput
    from hopperflow.io.particles import ParticleSet
    from hopperflow.model.scenario import load_scenario
    from hopperflow.workflows.runner import summarize

    s = load_scenario("quick", ["protocol.run_time=1.0"])
    hp = s.hopper
    rng = np.random.default_rng(0)
    n, d = 300, s.particles.diameter
    z = rng.uniform(-hp.cone_height + 2 * d, -0.4 * hp.cone_height, n)  # all in the cone
    rad = (hp.outlet_radius + (hp.cylinder_radius - hp.outlet_radius) * (1 + z / hp.cone_height)) * 0.5
    ang = rng.uniform(0, 2 * np.pi, n)
    pos = np.column_stack([rad * np.cos(ang), rad * np.sin(ang), z])
    bed = ParticleSet(pos, np.full(n, d), np.full(n, s.particles.density))
    t = np.arange(1, 21) * 0.05
    ts = {
        "time_s": t,
        "discharged_mass_kg": np.zeros(20),
        "flow_rate_kg_s": np.zeros(20),
        "particles_in_hopper": np.full(20, float(n)),
        "kinetic_energy_J": np.zeros(20),
        "max_overlap_ratio": np.zeros(20),
    }
    info = {"engine": "native", "particles_requested": n, "particles_inserted": n, "wall_time_s": 1.0}
    sm = summarize(s, EngineOutput(ts, bed, bed, info), classify_discharge)
    assert sm["bed_height_m"] < 0 and sm["bed_height_above_outlet_m"] > 0
    assert sm["pi_h"] is None and sm["n_layers"] is None and sm["pi_p"] is None
    assert bed_numbers(-0.1, 1.0, 0.1, 0.6) == (None, None, None)
    row = bed_height_criterion([case("funnel", 10, 1.0, 0.1) | {"bed_height_m": sm["bed_height_m"]}]).rows[0]
    assert row.pi_h is None and row.predicted is None and row.agrees is None
    assert row.note.startswith("not applicable: the bed ends in the cone")
