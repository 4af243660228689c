"""Beverloo fits recover known parameters from synthetic data; criterion; measured flow; Q*."""

import math

import numpy as np
import pytest

from hopperflow.analysis import (
    BeverlooOptions,
    FitError,
    MeasuredFlowError,
    bed_height_criterion,
    beverloo_flow_rate,
    compare_powders,
    convert_flow,
    dimensionless_flow_rate,
    fit_beverloo,
    fit_beverloo_arrays,
    read_measured_flow,
)

D = 1.0
RATIOS = np.array([5, 6, 8, 10, 12.5, 15, 17.5, 20, 25, 30])
d = D / RATIOS
RHO = 3000.0


def synthetic(C, k, a, noise, seed, g=9.81):
    rng = np.random.default_rng(seed)
    q = beverloo_flow_rate(D, d, RHO, C, k, a, g)
    err = noise * q
    return q + rng.normal(0, 1, len(q)) * err, err


@pytest.mark.parametrize("fit", ["C", "Ck", "Cka"])
def test_fit_recovers_parameters_within_interval(fit):
    true = {"C": 0.58, "k": 1.5, "a": 2.5}
    inside = {p: 0 for p in fit}
    trials = 40
    for seed in range(trials):
        q, err = synthetic(true["C"], true["k"], true["a"], 0.02, seed)
        r = fit_beverloo_arrays(
            np.full_like(d, D), d, q, RHO, flow_rate_err=err, options=BeverlooOptions(fit, k=true["k"], a=true["a"])
        )
        for p in fit:
            par = r.params[p]
            assert not par.fixed
            inside[p] += par.ci_low <= true[p] <= par.ci_high
    # 95 % intervals: at least ~85 % coverage over 40 trials (binomial, fails if CIs were ~0)
    for p, n in inside.items():
        assert n >= 0.85 * trials, (p, n)


def test_fit_detects_wrong_model():
    """A fit with k fixed at a wrong value is visibly off: its interval misses the true C."""
    q, err = synthetic(0.58, 1.5, 2.5, 0.005, 0)
    r = fit_beverloo_arrays(np.full_like(d, D), d, q, RHO, flow_rate_err=err, options=BeverlooOptions("C", k=0.0))
    assert not (r.params["C"].ci_low <= 0.58 <= r.params["C"].ci_high)
    assert r.chi2_reduced > 10


def test_fit_exact_data_and_residuals():
    q = beverloo_flow_rate(D, d, RHO, 0.56, 1.4, 2.5, 9.8)
    r = fit_beverloo_arrays(np.full_like(d, D), d, q, RHO, options=BeverlooOptions("C", k=1.4, g=9.8))
    assert r.C == pytest.approx(0.56, rel=1e-9)
    assert max(abs(x.relative_residual) for x in r.residuals) < 1e-9
    assert r.params["a"].fixed and r.params["k"].fixed and r.dof == len(d) - 1
    assert np.allclose(r.predict(D, d, RHO), q)


def cases_from(q, regimes, phi=0.6):
    return [
        dict(
            label=f"Dd{x:g}",
            regime=reg,
            steady_flow_rate_kg_s=qq,
            steady_flow_rate_err_kg_s=0.02 * qq,
            outlet_diameter_m=D,
            particle_diameter_m=D / x,
            density_kg_m3=RHO,
            packing_fraction=phi,
            polydisperse=False,
        )
        for x, qq, reg in zip(RATIOS, q, regimes)
    ]


def test_case_level_fit_excludes_non_steady_and_bulk_density():
    q_bulk = beverloo_flow_rate(D, d, 0.6 * RHO, 0.58, 1.5, 2.5)
    regimes = ["steady"] * 4 + ["decaying"] * 5 + ["clogged"]
    cs = cases_from(q_bulk, regimes)
    r = fit_beverloo(cs, fit="C", density="bulk", k=1.5)
    assert r.C == pytest.approx(0.58, rel=1e-6) and r.n_cases == 4
    assert len(r.excluded) == 6
    assert all("not steady" in why for _, why in r.excluded)
    rp = fit_beverloo(cs, fit="C", density="particle", k=1.5)
    assert rp.C == pytest.approx(0.58 * 0.6, rel=1e-6)
    cs[0]["packing_fraction"] = None
    rb = fit_beverloo(cs, fit="C", density="bulk", k=1.5)
    assert any("packing fraction" in why for _, why in rb.excluded)


def test_fit_errors():
    cs = cases_from(np.ones(len(RATIOS)), ["decaying"] * len(RATIOS))
    with pytest.raises(FitError, match="no steady cases"):
        fit_beverloo(cs)
    # docs/analysis.md: a fit needs one degree of freedom, n >= p + 1 (n = p passes through every point)
    with pytest.raises(FitError, match="not enough cases.*at least 4"):
        fit_beverloo_arrays([1, 1], [0.1, 0.05], [1, 2], RHO, options=BeverlooOptions("Cka"))


def test_criterion_predictions():
    cs = []
    for x, h, reg in [
        (5, 10.0, "steady"),
        (10, 2.2, "steady"),
        (12.5, 0.02, "decaying"),
        (20, -3.0, "decaying"),
        (8, 6.4, "decaying"),
        (15, -1.0, "clogged"),
    ]:
        cs.append(
            dict(
                label=f"Dd{x}",
                regime=reg,
                bed_height_m=h,
                outlet_diameter_m=1.0,
                particle_diameter_m=1.0 / x,
                packing_fraction=0.6,
            )
        )
    r = bed_height_criterion(cs)
    rows = {row.label: row for row in r.rows}
    assert rows["Dd10"].pi_h == pytest.approx(2.2) and rows["Dd10"].n_layers == pytest.approx(22)
    assert rows["Dd10"].pi_p == pytest.approx(1.32)
    assert rows["Dd10"].predicted == "steady" and rows["Dd10"].agrees
    assert rows["Dd12.5"].predicted == "decaying" and rows["Dd12.5"].agrees
    assert rows["Dd8"].agrees is False
    assert rows["Dd15"].agrees is None
    # docs/analysis.md: Dd20's bed ends 3 m inside the cone: the paper's h (in the cylinder) does not
    # exist there, so it is "not applicable", not a judged Π_h = -3 "decaying" that "agrees"
    assert rows["Dd20"].pi_h is None and rows["Dd20"].agrees is None
    assert rows["Dd20"].note.startswith("not applicable: the bed ends in the cone")
    assert r.n_agree == 3 and r.n_tested == 4
    r2 = bed_height_criterion(cs, quantity="n_layers")
    assert r2.threshold == 20


def test_units():
    assert convert_flow(2.0, 0.1, "g/s") == pytest.approx((2e-3, 1e-4))
    q, s = convert_flow(20.0, 1.0, "s/50g")
    assert q == pytest.approx(2.5e-3) and s == pytest.approx(2.5e-3 / 20)
    assert convert_flow(60.0, 0.0, "kg/min")[0] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="unknown unit"):
        convert_flow(1, 0, "furlongs")


def test_measured_csv_missing_column(tmp_path):
    f = tmp_path / "m.csv"
    f.write_text("# comment\nlabel,mean,unit\na,1,g/s\n")
    with pytest.raises(MeasuredFlowError) as e:
        read_measured_flow(f)
    assert str(f) in str(e.value) and "line 2" in str(e.value) and "'std'" in str(e.value)
    f.write_text("label,mean,std,unit\na,x,1,g/s\n")
    with pytest.raises(MeasuredFlowError, match=r"line 2: field 'mean'"):
        read_measured_flow(f)
    f.write_text("label,mean,std,unit\na,1,1,parsecs\n")
    with pytest.raises(MeasuredFlowError, match=r"line 2: field 'unit'"):
        read_measured_flow(f)


def test_measured_csv_and_powder_comparison(tmp_path):
    # the test's own file (hopperflow ships a template without measurements)
    f = tmp_path / "my_flow.csv"
    f.write_text(
        "label,mean,std,unit,orifice_diameter_m,bulk_density_kg_m3\n"
        "20-75um,21.4,0.8,s/50g,0.00254,1750\n32-75um,18.2,0.5,s/50g,0.00254,1690\n"
    )
    rows = read_measured_flow(f)
    assert {r.label for r in rows} == {"20-75um", "32-75um"}
    cs = []
    for lab, q in (("20-75um", [100.0, 104.0, 96.0]), ("32-75um", [120.0])):
        for qq in q:
            cs.append(
                dict(
                    psd_label=lab,
                    regime="steady",
                    flow_rate_kg_s=qq,
                    density_kg_m3=3000.0,
                    packing_fraction=0.6,
                    outlet_diameter_m=1.0,
                    diameter_ratio=10.0,
                    psd_mean_diameter_raw_m=45e-6,
                )
            )
    r = compare_powders(cs, rows, k=1.5)
    row = {x.label: x for x in r.rows}
    assert row["20-75um"].flow_rate_kg_s == pytest.approx(100.0)
    assert row["20-75um"].flow_rate_std_kg_s == pytest.approx(4.0)
    assert row["32-75um"].flow_rate_std_kg_s is None
    qs = dimensionless_flow_rate(100.0, 1800.0, 1.0)
    assert row["20-75um"].q_star == pytest.approx(qs)
    assert row["20-75um"].measured_kg_s == pytest.approx(0.05 / 21.4)
    assert row["20-75um"].predicted_device_kg_s > 0


def test_dimensionless_similarity():
    """Q* of a Beverloo flow depends on D/d only: two hoppers at the same D/d have the same Q*."""
    q1 = beverloo_flow_rate(1.0, 0.1, 3000, 0.58, 1.5)
    q2 = beverloo_flow_rate(2.54e-3, 2.54e-4, 3000, 0.58, 1.5)
    assert dimensionless_flow_rate(q1, 1800, 1.0) == pytest.approx(dimensionless_flow_rate(q2, 1800, 2.54e-3))
    assert math.isfinite(float(dimensionless_flow_rate(q1, 1800, 1.0)))


def test_cases_with_an_incomplete_fill_are_left_out_of_fits_and_powder_predictions():
    """The end of the fill (docs/physics.md, "Protocol and measurements"): a case whose bed is not the requested, settled bed (fill_problem) enters
    neither the Beverloo fit nor the powder comparison, and the reason is recorded."""
    q = beverloo_flow_rate(D, d, RHO, 0.58, 1.5, 2.5)
    cs = cases_from(q, ["steady"] * len(q))
    cs[0]["fill_problem"] = "1932 of 16200 spheres in the bed"
    cs[0]["steady_flow_rate_kg_s"] *= 3.0  # would spoil the fit
    r = fit_beverloo(cs, fit="C", density="particle", k=1.5)
    assert r.n_cases == len(q) - 1 and r.C == pytest.approx(0.58, rel=1e-6)
    assert r.excluded == [(cs[0]["label"], "fill incomplete: 1932 of 16200 spheres in the bed")]
    pw = []
    for s, (qq, prob) in enumerate([(100.0, ""), (104.0, ""), (50.0, "bed not settled (kinetic energy 1 J)")]):
        pw.append(
            dict(
                label=f"psd-s{s}",
                psd_label="20-75um",
                regime="steady",
                flow_rate_kg_s=qq,
                density_kg_m3=3000.0,
                packing_fraction=0.6 if not prob else 0.08,
                outlet_diameter_m=1.0,
                diameter_ratio=10.0,
                fill_problem=prob,
            )
        )
    pw.append(
        dict(
            label="other-s1",
            psd_label="32-75um",
            regime="steady",
            flow_rate_kg_s=90.0,
            density_kg_m3=3000.0,
            packing_fraction=0.1,
            outlet_diameter_m=1.0,
            diameter_ratio=10.0,
            fill_problem="4961 of 16200 spheres in the bed",
        )
    )
    rows = {x.label: x for x in compare_powders(pw).rows}
    assert rows["20-75um"].n_seeds == 2 and rows["20-75um"].flow_rate_kg_s == pytest.approx(102.0)
    assert rows["20-75um"].q_star == pytest.approx(dimensionless_flow_rate(102.0, 1800.0, 1.0))
    assert rows["20-75um"].excluded == ["psd-s2: fill incomplete: bed not settled (kinetic energy 1 J)"]
    assert "1 seed(s) left out" in rows["20-75um"].note
    assert rows["32-75um"].n_seeds == 0 and rows["32-75um"].q_star is None
    assert rows["32-75um"].excluded == ["other-s1: fill incomplete: 4961 of 16200 spheres in the bed"]
