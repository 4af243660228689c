"""Regime and steady Q from M(t) with counting statistics (docs/analysis.md): synthetic Poisson
discharges of known rate and known decay at 3 and at 300 spheres per bin, the narrowed hopper of
the user journey (0.66 g spheres, 0.02 s bins), the scaled funnel, and the partial last bin."""

import math

import numpy as np
import pytest

from hopperflow.analysis.counting import (
    complete_rate_rows,
    dispersion,
    fit_poisson_exponential,
    linearity_tests,
)
from hopperflow.analysis.regime import classify_run


def poisson_record(rate, t_end, dt, mp, n0, seed=1, t_last=None):
    """Cumulative discharge of spheres of mass mp (kg) at rate(t) (kg/s), Poisson counts per bin of
    dt (s) (counts drawn from the bin integral of the rate), limited to the n0 spheres present."""
    rng = np.random.default_rng(seed)
    t = np.arange(1, round(t_end / dt) + 1) * dt
    if t_last is not None:
        t = np.concatenate([t, [t_last]])
    edges = np.concatenate([[0.0], t])
    fine = np.linspace(0.0, edges[-1], 20 * len(edges) + 1)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (rate(fine[1:]) + rate(fine[:-1])) * np.diff(fine))])
    lam = np.diff(np.interp(edges, fine, cum)) / mp
    out = np.minimum(np.cumsum(rng.poisson(np.clip(lam, 0, None))), n0)
    return t, out * mp, (n0 - out).astype(float)


# ---------------------------------------------------------------- known rate, 3 and 300 per bin


@pytest.mark.parametrize("per_bin", [3, 300])
@pytest.mark.parametrize("seed", [1, 2])
def test_constant_rate_is_steady_with_the_counting_error(per_bin, seed):
    dt, mp, t_end = 0.01, 1e-3, 4.0
    q_true = per_bin * mp / dt  # kg/s
    n0 = int(2 * q_true * t_end / mp)
    r = classify_run(*poisson_record(lambda t: q_true + 0 * t, t_end, dt, mp, n0, seed), sample_interval=dt)
    assert r.regime == "steady", r.reason
    n = q_true * t_end / mp
    sigma = math.sqrt(n) * mp / t_end  # Poisson: √N spheres over the record
    # the counting error, or the blocking error of the bin rates where that is larger
    assert 0.9 * sigma < r.steady_flow_rate_err_kg_s < 1.6 * sigma
    assert abs(r.steady_flow_rate_kg_s - q_true) < 4 * r.steady_flow_rate_err_kg_s
    assert r.plateau_fraction > 0.9
    c = r.counting
    assert c["spheres_per_sample"] == pytest.approx(per_bin, rel=0.1)
    if per_bin == 3:  # merged into bins of ≥ 10 spheres, and said
        assert c["bins_merged"] == 4 and "merged 4 at a time" in r.reason
    else:
        assert c["bins_merged"] == 1 and "merged" not in r.reason
    assert r.regime_parameters["min_spheres_per_bin"] == 10


@pytest.mark.parametrize("per_bin, tau", [(3, 1.0), (300, 0.5)])
def test_known_decay_is_decaying_with_its_time_constant(per_bin, tau):
    """Q = Q0 e^(−t/τ) with Q0 holding ``per_bin`` spheres per 0.01 s bin at the opening."""
    dt, mp = 0.01, 1e-3
    q0 = per_bin * mp / dt
    n0 = int(10 * q0 * tau / mp)  # never runs out
    rec = poisson_record(lambda t: q0 * np.exp(-t / tau), 4 * tau, dt, mp, n0, seed=5)
    r = classify_run(*rec, sample_interval=dt, clog_window=1.0)  # the tail's gaps are no clog
    assert r.regime == "decaying", r.reason
    assert r.steady_flow_rate_kg_s is None
    test = r.counting["decay_test"]
    assert test["p_value"] < 1e-3 and test["F"] > 10 and "F = " in r.reason and "significantly better" in r.reason
    assert abs(r.decay_time_s - tau) < 4 * r.decay_time_err_s
    assert r.decay_time_err_s < 0.15 * tau
    assert r.decay_initial_rate_kg_s == pytest.approx(q0, rel=0.15)


def test_counting_helpers_against_closed_forms():
    rng = np.random.default_rng(3)
    k = rng.poisson(50.0, 4000).astype(float)
    assert dispersion(k) == pytest.approx(1.0, abs=0.06)
    assert dispersion(3.0 * k) == pytest.approx(3.0, rel=0.06)  # counts of triple-mass "spheres"
    x = np.arange(4000) * 0.01
    p_ks, p_sl = linearity_tests(x, k, 0, 4000, 1.0)
    assert p_ks > 0.01 and p_sl > 0.01
    mu = 50.0 * np.exp(-x / 20.0)
    fit = fit_poisson_exponential(x, rng.poisson(mu).astype(float))
    assert -1.0 / fit.b == pytest.approx(20.0, rel=0.05) and fit.p_value < 1e-6
    assert math.exp(fit.a) == pytest.approx(50.0, rel=0.05)
    # a linear trend of 30 % over the window is not "linear within errors" at 50 spheres per bin
    p_ks, p_sl = linearity_tests(x, rng.poisson(50.0 * (1 - 0.3 * x / x[-1])).astype(float), 0, 4000, 1.0)
    assert p_sl < 1e-6
    # nor a rise and fall of ±15 % (no drift: the quadratic term sees it)
    p_ks, p_sl = linearity_tests(
        x, rng.poisson(50.0 * (1 + 0.15 * np.sin(np.pi * x / x[-1]))).astype(float), 0, 4000, 1.0
    )
    assert p_sl < 1e-6


# ---------------------------------------------------------------- the user journey


def test_narrowed_hopper_with_few_spheres_per_bin_is_steady():
    """2000 spheres of 0.66 g (5–7.5 mm glass), D = 30 mm, Q = 0.249 kg/s, 0.02 s samples: 7.5
    spheres per bin. M(t) is a straight line; the ±15 % plateau rule of Q_i called this
    "decaying, τ ≈ 0.07 s" and dropped it from the fit."""
    dt, mp, q = 0.02, 0.66e-3, 0.249
    rec = poisson_record(lambda t: q + 0 * t, 6.0, dt, mp, 2000, seed=11)  # empties at 5.3 s
    r = classify_run(*rec, sample_interval=dt, clog_window=0.1)
    assert r.regime == "steady", r.reason
    assert abs(r.steady_flow_rate_kg_s - q) < 3 * r.steady_flow_rate_err_kg_s
    assert r.steady_flow_rate_err_kg_s < 0.03 * q
    assert "merged 2 at a time" in r.reason and "spheres on average" in r.reason
    assert r.particles_left == 0


def test_scaled_funnel_short_plateau_is_not_steady():
    """A funnel that empties in 0.1 s, Q rising and falling (Q ∝ sin(π t / 0.1 s)): its ±15 % band
    held for 0.04 s, which the old rule took for a plateau. M(t) is nowhere linear within its
    errors over half of the discharged mass."""
    dt, mp, n = 0.001, 1e-5, 20000
    q0 = n * mp * math.pi / (2 * 0.1)
    rec = poisson_record(lambda t: q0 * np.clip(np.sin(np.pi * t / 0.1), 0, None) * (t < 0.1), 0.15, dt, mp, n)
    r = classify_run(*rec, sample_interval=dt, clog_window=0.02)
    assert r.regime == "decaying", r.reason
    assert r.plateau_fraction < 0.5 and r.steady_flow_rate_kg_s is None


def test_partial_last_bin_is_not_a_sample_and_not_drawn(tmp_path, monkeypatch):
    """The last row of a record at t = 0.9806 s, 0.6 ms after the one before (the run ended
    between samples): its Q = ΔM/Δt is not a sample of the classifier, and neither Q(t) figure
    draws it (a false drop to zero at the end)."""
    dt, mp, q = 0.02, 1e-3, 1.0
    t, m, n = poisson_record(lambda t: q + 0 * t, 0.98, dt, mp, 10**6, seed=4, t_last=0.9806)
    m[-1] = m[-2]  # no sphere in the 0.6 ms: Q = 0 there
    r = classify_run(t, m, n, sample_interval=dt)
    assert r.regime == "steady", r.reason
    assert "is partial: not a sample" in r.reason and r.counting["samples"] == 49
    tm, qq = complete_rate_rows(t, m, dt)
    assert len(tm) == len(t) - 1 and tm[-1] < 0.98 and qq.min() > 0

    import hopperflow.present.plots as plotting

    pytest.importorskip("matplotlib")
    drawn = []
    close = plotting.plt.close

    def keep(fig):
        drawn.append(fig.axes[0].get_lines()[0].get_xydata())  # the Q(t) curve, drawn first
        close(fig)

    monkeypatch.setattr(plotting.plt, "close", keep)
    qcol = np.concatenate([[m[0] / t[0]], np.diff(m) / np.diff(t)])
    ts = {"time_s": t, "discharged_mass_kg": m, "flow_rate_kg_s": qcol}
    plotting.plot_flow_rate(ts, tmp_path / "a.png", summary={"regime": "steady"})
    rec = {"regime": "steady", "peak_time_s": None}
    plotting.plot_flow_rate_cases([{"label": "x", "rec": rec, **ts}], tmp_path / "b.png")
    assert len(drawn) == 2
    for d in drawn:
        assert d[:, 0].max() < 0.9805 and d[:, 1].min() > 0  # nothing of the partial bin at 0.9806 s
