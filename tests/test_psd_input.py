"""Real PSD input (model/psd.py): d10/d50/d90 fits (lognormal, Rosin–Rammler), the laser-diffraction
volume-% table, the Kolmogorov–Smirnov comparison of drawn spheres with the target, the refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import norm

from hopperflow.model import psd as P
from hopperflow.model.scenario import PSD, Particles, ScenarioError, load_scenario

Z90 = norm.ppf(0.9)


def quantile_particles(d10, d50, d90, fit="lognormal", basis="number"):
    return Particles(
        count=10, diameter=1.0, psd=PSD(kind="quantiles", d10=d10, d50=d50, d90=d90, fit=fit, basis=basis, scale=1.0)
    )


def weighted_quantiles(d, w, qs=P.QUANTILES):
    o = np.argsort(d)
    c = np.cumsum(w[o]) / w.sum()
    return np.array([d[o][np.searchsorted(c, q)] for q in qs])


# ------------------------------------------------------------------ fits


def test_the_fitted_lognormal_reproduces_the_quantiles_of_a_lognormal():
    mu, sigma = math.log(40e-6), 0.45
    given = [math.exp(mu + sigma * z) for z in (-Z90, 0.0, Z90)]
    f = P.fit_quantiles(*given, kind="lognormal")
    assert f.parameters["median_m"] == pytest.approx(40e-6, rel=1e-12)
    assert f.parameters["gsd"] == pytest.approx(math.exp(sigma), rel=1e-12)
    assert f.fitted == pytest.approx(tuple(given), rel=1e-12)
    assert max(abs(r) for r in f.residuals) < 1e-12


def test_the_lognormal_fit_of_a_skewed_input_reports_its_residuals():
    d10, d50, d90 = 20e-6, 40e-6, 70e-6
    f = P.fit_quantiles(d10, d50, d90, kind="lognormal")
    # closed form: μ = mean of ln d_q, σ = ln(d90/d10) / (2 z90)
    mu = (math.log(d10) + math.log(d50) + math.log(d90)) / 3
    sigma = math.log(d90 / d10) / (2 * Z90)
    assert f.fitted[1] == pytest.approx(math.exp(mu), rel=1e-12)
    assert f.residuals[1] == pytest.approx(math.exp(mu) / d50 - 1, rel=1e-12)
    assert f.residuals[0] == pytest.approx(math.exp(mu - sigma * Z90) / d10 - 1, rel=1e-12)
    assert abs(f.residuals[1]) > 0.01  # a lognormal cannot pass through these three
    assert f.to_dict()["max_abs_relative_residual"] == pytest.approx(max(abs(r) for r in f.residuals))


def test_the_rosin_rammler_fit_reproduces_the_quantiles_of_a_rosin_rammler():
    lam, n = 50e-6, 3.2
    given = [lam * (-math.log(1 - q)) ** (1 / n) for q in P.QUANTILES]
    f = P.fit_quantiles(*given, kind="rosin_rammler")
    assert f.parameters["d63_m"] == pytest.approx(lam, rel=1e-10)
    assert f.parameters["n"] == pytest.approx(n, rel=1e-10)
    assert max(abs(r) for r in f.residuals) < 1e-10


@pytest.mark.parametrize("fit", ["lognormal", "rosin_rammler"])
@pytest.mark.parametrize("basis", ["number", "volume"])
def test_drawn_diameters_have_the_fitted_quantiles_of_their_basis(fit, basis):
    p = quantile_particles(20e-6, 40e-6, 70e-6, fit, basis)
    f = P.quantile_fit(p.psd)
    d = P.sample_diameters(p, 400_000, np.random.default_rng(3))
    w = d**3 if basis == "volume" else np.ones_like(d)
    q = weighted_quantiles(d, w)
    # by number a 400 000 sample pins the quantiles to < 0.5 %; by volume the few large spheres
    # carry the weight (and the tabulation / truncation cut 0.1 %), so 2 %
    tol = 0.005 if basis == "number" else 0.02
    assert q == pytest.approx(np.array(f.fitted), rel=tol)
    # and not the other basis' quantiles: the volume median of a number lognormal is e^{3σ²} larger
    other = weighted_quantiles(d, np.ones_like(d) if basis == "volume" else d**3)
    assert abs(other[1] / f.fitted[1] - 1) > 0.1


def test_the_summary_reports_the_fit():
    p = quantile_particles(20e-6, 40e-6, 70e-6, "rosin_rammler", "volume")
    d = P.sample_diameters(p, 2000, np.random.default_rng(0))
    out = P.psd_comparison(p, d)
    assert out["psd_fit"]["kind"] == "rosin_rammler" and out["psd_fit"]["basis"] == "volume"
    assert out["psd_fit"]["given_d10_d50_d90_m"] == [20e-6, 40e-6, 70e-6]
    assert len(out["psd_fit"]["relative_residuals"]) == 3


# ------------------------------------------------------------------ laser table


def laser_file(tmp_path, rows, name="laser.csv"):
    f = tmp_path / name
    f.write_text(
        "# laser diffraction, volume %\nlower,upper,volume_percent\n"
        + "\n".join(",".join(map(str, r)) for r in rows)
        + "\n"
    )
    return f


LASER = [(10, 15, 0.0), (15, 22, 5.0), (22, 32, 20.0), (32, 45, 40.0), (45, 63, 30.0), (63, 90, 5.0)]


def test_a_laser_table_is_drawn_with_its_volume_fractions(tmp_path):
    f = laser_file(tmp_path, LASER)
    t = P.read_laser_csv(f)
    assert t.mass == pytest.approx(np.array([r[2] for r in LASER]) / 100)
    p = Particles(count=10, diameter=1.0, psd=PSD(kind="laser", file=str(f), scale=1.0))
    d = P.sample_diameters(p, 300_000, np.random.default_rng(5))
    edges = np.array([r[0] for r in LASER] + [LASER[-1][1]]) * 1e-6
    h, _ = np.histogram(d, bins=edges, weights=d**3)
    assert h / h.sum() == pytest.approx(t.mass, abs=0.01)


def test_a_laser_table_not_summing_to_100_percent_is_refused_by_how_much(tmp_path):
    f = laser_file(tmp_path, [(10, 20, 50.0), (20, 40, 45.0)])
    with pytest.raises(P.PSDError, match=r"volume_percent' sums to 95 %, not 100 % \(off by -5 %"):
        P.read_laser_csv(f)


def test_a_laser_table_without_its_column_is_refused(tmp_path):
    f = tmp_path / "bad.csv"
    f.write_text("lower,upper,mass_fraction\n10,20,1.0\n")
    with pytest.raises(P.PSDError, match=r"missing column 'volume_percent'"):
        P.read_laser_csv(f)


def test_a_sieve_file_not_summing_to_one_says_by_how_much(tmp_path):
    f = tmp_path / "s.csv"
    f.write_text("lower,upper,mass_fraction\n32,45,0.5\n45,75,0.45\n")
    with pytest.raises(P.PSDError, match=r"sums to 0\.95, not 1 \(off by -0\.05"):
        P.read_sieve_csv(f)


# ------------------------------------------------------------------ KS


@pytest.mark.parametrize(
    "psd",
    [
        dict(kind="lognormal", median=40e-6, gsd=1.4, scale=1.0),
        dict(kind="sieve", file="psd_20-75um.csv", scale=1.0),
        dict(kind="quantiles", d10=20e-6, d50=40e-6, d90=70e-6, fit="rosin_rammler", scale=1.0),
    ],
)
def test_ks_distance_is_small_for_a_sample_of_the_target_and_large_for_a_wrong_one(psd):
    p = Particles(count=10, diameter=1.0, psd=PSD(**psd))
    n = 20_000
    d = P.sample_diameters(p, n, np.random.default_rng(11))
    good = P.psd_comparison(p, d, simulated=False)
    # under the target, sqrt(n) D is Kolmogorov-distributed: P(sqrt(n) D > 1.63) = 0.01
    assert good["psd_ks_distance"] < 1.63 / math.sqrt(n)
    assert good["psd_ks_distance_volume"] < 0.03  # weighted: fewer effective draws
    assert good["psd_ks_basis"] == "number" and good["psd_ks_n"] == n
    # a wrong sample: the same spheres 8 % larger, or only the smaller half of them
    wrong = P.psd_comparison(p, d * 1.08, simulated=False)
    assert wrong["psd_ks_distance"] > 4 * 1.63 / math.sqrt(n)
    half = np.sort(d)[: n // 2]
    assert P.psd_comparison(p, half, simulated=False)["psd_ks_distance"] > 0.3


def test_the_target_cdf_has_its_closed_form_values():
    p = Particles(count=10, diameter=1.0, psd=PSD(kind="lognormal", median=40e-6, gsd=1.5, scale=1.0))
    # symmetric truncation at median gsd^±4: F(median) = 1/2 by number; by volume the median is e^{3σ²} larger
    s = math.log(1.5)
    assert P.target_cdf(p, np.array([40e-6]))[0] == pytest.approx(0.5, abs=1e-12)
    # by volume: the lognormal with μ + 3σ², truncated at the same sizes (z = ±4 − 3σ in its units)
    zlo, zhi = norm.cdf(-4 - 3 * s), norm.cdf(4 - 3 * s)
    expected = (0.5 - zlo) / (zhi - zlo)
    assert P.target_cdf(p, np.array([40e-6 * math.exp(3 * s * s)]), "volume")[0] == pytest.approx(expected, abs=1e-12)
    t = P.read_sieve_csv("psd_32-75um.csv")
    q = Particles(count=10, diameter=1.0, psd=PSD(kind="sieve", file="psd_32-75um.csv", scale=1.0))
    assert P.target_cdf(q, t.upper, "number") == pytest.approx(np.cumsum(t.number), abs=1e-12)
    assert P.target_cdf(q, t.upper, "volume") == pytest.approx(np.cumsum(t.mass), abs=1e-12)


def test_the_comparison_is_in_real_sizes_under_coarse_graining():
    s = load_scenario(
        "quick",
        [
            "hopper.outlet_diameter=1.4",
            "hopper.cylinder_radius=3.0",
            "particles.psd.kind=lognormal",
            "particles.psd.median=0.09",
            "particles.psd.gsd=1.2",
            "particles.psd.scale=1.0",
            "particles.coarse_grain=2.0",
        ],
    )
    d_sim = P.sample_diameters(s.particles, 20_000, np.random.default_rng(2))
    assert P.psd_comparison(s.particles, d_sim)["psd_ks_distance"] < 1.63 / math.sqrt(20_000)
    assert P.psd_comparison(s.particles, d_sim, simulated=False)["psd_ks_distance"] > 0.5


# ------------------------------------------------------------------ refusals


@pytest.mark.parametrize(
    "sets, pattern",
    [
        (
            ["particles.psd.d10=5e-5", "particles.psd.d50=4e-5", "particles.psd.d90=7e-5"],
            r"particles\.psd\.d10 = 5e-05 m must be smaller than particles\.psd\.d50",
        ),
        (
            ["particles.psd.d10=2e-5", "particles.psd.d50=8e-5", "particles.psd.d90=7e-5"],
            r"particles\.psd\.d50 = 8e-05 m must be smaller than particles\.psd\.d90",
        ),
        (
            ["particles.psd.d10=-2e-5", "particles.psd.d50=4e-5", "particles.psd.d90=7e-5"],
            r"particles\.psd\.d10 = -2e-05: a diameter must be a finite number > 0",
        ),
        (
            ["particles.psd.d10=0.0", "particles.psd.d50=4e-5", "particles.psd.d90=7e-5"],
            r"particles\.psd\.d10 = 0\.0: a diameter must be",
        ),
        (["particles.psd.d10=2e-5", "particles.psd.d90=7e-5"], r"particles\.psd\.d50 is required"),
    ],
)
def test_bad_quantiles_are_refused_naming_the_field(sets, pattern):
    with pytest.raises(ScenarioError, match=pattern):
        load_scenario("quick", ["particles.psd.kind=quantiles", *sets])


def test_quantiles_with_another_kind_are_refused():
    with pytest.raises(
        ScenarioError, match=r"particles\.psd\.d10 is used only with particles\.psd\.kind = 'quantiles'"
    ):
        load_scenario(
            "quick",
            [
                "particles.psd.kind=lognormal",
                "particles.psd.median=0.1",
                "particles.psd.gsd=1.2",
                "particles.psd.d10=1e-5",
            ],
        )


def test_a_laser_kind_needs_its_file():
    with pytest.raises(ScenarioError, match=r"particles\.psd\.file is required when particles\.psd\.kind = 'laser'"):
        load_scenario("quick", ["particles.psd.kind=laser"])


# ------------------------------------------------------------------ figure


def test_a_run_report_draws_the_inserted_psd_against_the_target(tmp_path):
    from hopperflow.io.particles import ParticleSet, save_bed
    from hopperflow.present.psd_figure import psd_section

    s = load_scenario(
        "quick",
        [
            "particles.psd.kind=quantiles",
            "particles.psd.d10=30e-6",
            "particles.psd.d50=40e-6",
            "particles.psd.d90=52e-6",
        ],
    )
    run = tmp_path / "run"
    run.mkdir()
    s.write(run / "scenario.toml")
    d = P.sample_diameters(s.particles, 500, np.random.default_rng(4))
    save_bed(run / "bed.npz", ParticleSet(np.zeros((500, 3)), d, np.full(500, 3000.0)))
    figures = []

    class Doc:
        def figure(self, path, caption):
            figures.append((path, caption))

    psd_section(Doc(), run, tmp_path)
    ((path, caption),) = figures
    assert path.is_file() and path.stat().st_size > 10_000
    cmp = P.psd_comparison(s.particles, d)
    assert f"{cmp['psd_ks_distance']:.3g} by number" in caption and "d10/d50/d90 = 30/40/52 µm by volume" in caption
    # monodisperse: no figure
    figures.clear()
    load_scenario("quick").write(run / "scenario.toml")
    psd_section(Doc(), run, tmp_path)
    assert figures == []
