"""Counting statistics of a discharge record: spheres per bin, bin merging, the linearity test of
M(t) and the Poisson exponential fit (docs/spec.md §6, docs/analysis.md "counting statistics").

A discharge is a stream of spheres through the outlet. In a bin of width Δt the discharged mass
ΔM_i holds k_i = ΔM_i / m̄ spheres (m̄ = discharged mass / discharged spheres, kg); at a constant
rate the spheres arrive as a Poisson process, so k_i has variance φ·k_i with φ = 1 for Poisson
arrivals of equal spheres. φ > 1 measures over-dispersion (polydisperse masses: φ = <m²>/m̄²;
intermittent flow); it is estimated from second differences of the counts,
φ = Σ (k_{i+1} − 2k_i + k_{i−1})² / Σ (k_{i−1} + 4k_i + k_{i+1}) (its expectation is 1 for
Poisson counts and is insensitive to a linear trend of the rate), and never taken below 1.

- **Samples.** The bins between consecutive rows of the time series. The last row of a record is
  often a partial bin (the run ended between two samples): a bin shorter than 0.999 Δt_s is not a
  sample (:func:`complete_bins`), for the regime as for the figures.
- **Minimum spheres per bin.** When the bins of the flow phase hold on average fewer than
  ``min_spheres_per_bin`` spheres, consecutive bins are merged (:func:`merge_factor`), and the
  result says so.
- **M(t) linear within its errors** on a window of bins (:func:`linearity_tests`): (i) the
  Kolmogorov–Smirnov statistic of the cumulative count against the straight line through the
  window's ends, λ = max|C_j − line_j| / √(φ N_w) (N_w spheres in the window; for a constant
  rate C is N_w times an empirical distribution function of uniform arrival times, so λ follows
  the Kolmogorov distribution, Kolmogorov 1933), and (ii) the score test (Rao 1948) of a
  log-quadratic rate μ_j = exp(a + b p₁(t_j) + c p₂(t_j)) against b = c = 0, with p₁, p₂ the
  first two polynomials orthogonal over the window's bins:
  z² = Σ_r [Σ_j p_r(t_j) k_j]² / (φ k̄ Σ_j p_r(t_j)²) ~ χ²₂, p = exp(−z²/2). It sees a drift
  (p₁) and a rise-and-fall (p₂). Linear when both p-values are ≥ the significance level α.
- **Exponential fit** (:func:`fit_poisson_exponential`): the Poisson maximum-likelihood fit of
  μ_j = exp(a + b x_j) (iteratively reweighted least squares, McCullagh & Nelder 1989 §6.2), the
  likelihood-ratio statistic D = 2 (ℓ_exp − ℓ_const) against a constant rate, and the F-test
  F = D / φ̂ with φ̂ = max(1, Pearson χ² / (n − 2)) on (1, n − 2) degrees of freedom (the
  quasi-likelihood F-test, robust to over-dispersion; McCullagh & Nelder §12.6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PARTIAL_BIN_FRACTION = 0.999  # a bin shorter than this fraction of Δt_s is partial, not a sample


def complete_bins(t, sample_interval: float | None = None) -> np.ndarray:
    """Mask (len(t) − 1,) of the bins [t_i, t_{i+1}] that are samples: all but a partial last
    bin, one shorter than 0.999 Δt_s (``sample_interval``, s; the median row spacing when None).
    """
    t = np.asarray(t, float)
    n = max(len(t) - 1, 0)
    keep = np.ones(n, bool)
    if n == 0:
        return keep
    w = np.diff(t)
    dt = float(sample_interval) if sample_interval else float(np.median(w))
    if w[-1] < PARTIAL_BIN_FRACTION * dt:
        keep[-1] = False
    return keep


def complete_rate_rows(t, m, sample_interval: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Binned flow rate Q_i = ΔM_i/Δt_i (kg/s) at the bin mid-times (s) of the complete bins of a
    record (time_s, discharged_mass_kg; M(0) = 0 prepended when the record starts after the
    opening): what a figure of Q(t) draws. The partial last bin is left out."""
    t = np.asarray(t, float)
    m = np.asarray(m, float)
    if len(t) and t[0] > 0:
        t, m = np.concatenate([[0.0], t]), np.concatenate([[0.0], m])
    if len(t) < 2:
        return np.zeros(0), np.zeros(0)
    keep = complete_bins(t, sample_interval)
    w = np.diff(t)
    q = np.divide(np.diff(m), w, out=np.zeros(len(w)), where=w > 0)
    return (0.5 * (t[1:] + t[:-1]))[keep], q[keep]


def merge_factor(mean_per_bin: float, min_spheres_per_bin: float, n_bins: int, min_bins: int = 6) -> int:
    """How many consecutive bins to merge so that a bin holds ≥ ``min_spheres_per_bin`` spheres
    on average (``mean_per_bin`` now), keeping at least ``min_bins`` bins."""
    if mean_per_bin <= 0 or mean_per_bin >= min_spheres_per_bin:
        return 1
    f = int(math.ceil(min_spheres_per_bin / mean_per_bin))
    return max(1, min(f, n_bins // min_bins))


def dispersion(k) -> float:
    """Over-dispersion φ ≥ 1 of counts k (see the module docstring: second differences)."""
    k = np.asarray(k, float)
    if len(k) < 3:
        return 1.0
    d2 = k[2:] - 2.0 * k[1:-1] + k[:-2]
    den = float(np.sum(k[2:] + 4.0 * k[1:-1] + k[:-2]))
    return max(1.0, float(np.sum(d2 * d2)) / den) if den > 0 else 1.0


def kolmogorov_p(lam: float) -> float:
    """P(sup|B| > λ) for a Brownian bridge B (Kolmogorov's limit distribution)."""
    from scipy.special import kolmogorov

    return float(kolmogorov(max(float(lam), 0.0)))


def linearity_tests(x, k, s: int, e: int, phi: float) -> tuple[float, float]:
    """(p_KS, p_trend) of the window of bins [s, e) (bin mid-times x, s; counts k) under a
    constant rate with over-dispersion φ; see the module docstring. Equal bin widths."""
    kw = np.asarray(k[s:e], float)
    n_w = float(kw.sum())
    if e - s < 3 or n_w <= 0:
        return 1.0, 1.0
    c = np.concatenate([[0.0], np.cumsum(kw)])
    line = n_w * np.arange(e - s + 1) / (e - s)
    lam = float(np.max(np.abs(c - line))) / math.sqrt(phi * n_w)
    xw = np.asarray(x[s:e], float)
    x1 = xw - xw.mean()
    x2 = x1 * x1
    x2 = x2 - x2.mean()
    s11 = float(np.sum(x1 * x1))
    if s11 <= 0:
        return kolmogorov_p(lam), 1.0
    x2 = x2 - x1 * float(np.sum(x1 * x2)) / s11  # orthogonal to 1 and x1
    s22 = float(np.sum(x2 * x2))
    var = phi * n_w / (e - s)  # φ k̄: the variance of one bin's count under a constant rate
    z2 = float(np.sum(x1 * kw)) ** 2 / (var * s11)
    if s22 > 1e-12 * s11 * s11:
        z2 += float(np.sum(x2 * kw)) ** 2 / (var * s22)
    return kolmogorov_p(lam), float(math.exp(-0.5 * z2))  # χ²₂ survival function


def longest_linear_window(x, k, phi: float, alpha: float, max_start: int, min_len: int = 6) -> tuple[int, int]:
    """The window [s, e) of bins, s < ``max_start``, with the most spheres on which M(t) is linear
    within its errors (both :func:`linearity_tests` p-values ≥ ``alpha``); (0, 0) if none. Starts
    and ends are scanned on grids of at most 25 and 60 points (every bin for short records)."""
    n = len(k)
    best, best_n = (0, 0), -1.0
    if n < min_len:
        return best
    c = np.concatenate([[0.0], np.cumsum(np.asarray(k, float))])
    starts = np.unique(np.linspace(0, max(0, min(max_start, n - min_len)), 25).astype(int))
    ends_all = np.unique(np.linspace(min_len, n, 60).astype(int))
    for s in starts:
        for e in ends_all[::-1]:
            if e - s < min_len or c[e] - c[s] <= best_n:
                break  # shorter windows from this start hold fewer spheres than the best
            p_ks, p_sl = linearity_tests(x, k, int(s), int(e), phi)
            if p_ks >= alpha and p_sl >= alpha:
                best, best_n = (int(s), int(e)), float(c[e] - c[s])
                break
    return best


@dataclass
class ExponentialFit:
    """Poisson ML fit μ_j = exp(a + b x_j) of counts, and its test against a constant rate."""

    a: float
    b: float
    b_err: float
    lr_statistic: float  # D = 2 (ℓ_exp − ℓ_const)
    f_statistic: float  # D / φ̂
    dispersion: float  # φ̂ = max(1, Pearson χ² / (n − 2))
    dof: int  # n − 2
    p_value: float  # P(F(1, n − 2) > F)

    def to_dict(self) -> dict:
        return {
            "test": "F (quasi-Poisson likelihood ratio, exponential vs constant rate)",
            "lr_statistic": self.lr_statistic,
            "F": self.f_statistic,
            "dof": [1, self.dof],
            "dispersion": self.dispersion,
            "p_value": self.p_value,
        }


def fit_poisson_exponential(x, k) -> ExponentialFit | None:
    """Fit μ_j = exp(a + b x_j) to counts k_j (≥ 0) at x_j by Poisson maximum likelihood (IRLS);
    None with fewer than 4 bins or no counts. ``x`` in s, b in 1/s; τ = −1/b for a decay."""
    from scipy.stats import f as f_dist

    x = np.asarray(x, float)
    k = np.asarray(k, float)
    n = len(k)
    if n < 4 or k.sum() <= 0:
        return None
    xs = x - x.mean()
    scale = float(np.max(np.abs(xs))) or 1.0
    z = xs / scale
    mu0 = float(k.mean())
    a, b = math.log(mu0), 0.0
    for _ in range(100):
        eta = np.clip(a + b * z, -700, 700)
        mu = np.exp(eta)
        g = np.array([np.sum(k - mu), np.sum((k - mu) * z)])
        h = np.array([[np.sum(mu), np.sum(mu * z)], [np.sum(mu * z), np.sum(mu * z * z)]])
        try:
            step = np.linalg.solve(h, g)
        except np.linalg.LinAlgError:
            return None
        a, b = a + float(step[0]), b + float(step[1])
        if abs(step[1]) < 1e-10 and abs(step[0]) < 1e-10:
            break
    mu = np.exp(np.clip(a + b * z, -700, 700))
    with np.errstate(divide="ignore", invalid="ignore"):
        ll_exp = float(np.sum(np.where(k > 0, k * np.log(mu), 0.0) - mu))
        ll_con = float(np.sum(np.where(k > 0, k * math.log(mu0), 0.0)) - n * mu0)
    lr = max(0.0, 2.0 * (ll_exp - ll_con))
    dof = n - 2
    phi = max(1.0, float(np.sum((k - mu) ** 2 / mu)) / dof)
    h = np.array([[np.sum(mu), np.sum(mu * z)], [np.sum(mu * z), np.sum(mu * z * z)]])
    cov = np.linalg.inv(h) * phi
    fstat = lr / phi
    p = float(f_dist.sf(fstat, 1, dof))
    # back to x: μ = exp(a + b (x − x̄)/scale) = exp(a − b x̄/scale + (b/scale) x)
    b_x = b / scale
    a_x = a - b_x * float(x.mean())
    return ExponentialFit(a_x, b_x, float(math.sqrt(cov[1, 1])) / scale, lr, fstat, phi, dof, p)
