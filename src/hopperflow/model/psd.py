"""Particle size distributions: diameters drawn by number (docs/spec.md §2, docs/powders.md).

Four kinds of distribution are supported (``particles.psd.kind``): ``sieve`` and ``lognormal``
below, ``laser`` (a laser-diffraction volume-% table, :func:`read_laser_csv`, drawn as a sieve
table) and ``quantiles`` (d10/d50/d90 fitted by a lognormal or a Rosin–Rammler distribution,
:func:`fit_quantiles`; docs/powders.md). :func:`psd_comparison` measures how far inserted spheres
are from the target (Kolmogorov–Smirnov, by number and by volume).

``sieve``
    A sieve analysis: a CSV with one row per sieve class, columns ``lower`` and ``upper`` (the
    sieve openings bounding the class, in ``particles.psd.unit``) and either ``mass_fraction``
    (fractions that sum to 1 within :data:`FRACTION_TOLERANCE`) or ``mass_retained`` (masses in
    any unit; normalised). Lines starting with ``#`` are comments.

    *Within a class* the mass is taken as uniformly distributed in diameter, i.e. the mass
    density per unit diameter is constant, m(d) = w_i / (b_i − a_i) on [a_i, b_i]. Since a sphere
    of diameter d has mass ∝ d³, the *number* density inside the class is n(d) ∝ d⁻³, and the
    number fraction of class i is

        f_i ∝ w_i / (b_i − a_i) · ∫_a^b d⁻³ dd = w_i (a_i⁻² − b_i⁻²) / (2 (b_i − a_i)),

    which is "mass fraction / d³" with the exact class-equivalent d³ = 2 (b − a) / (a⁻² − b⁻²)
    (docs/spec.md's rule, without choosing an arbitrary representative diameter). A class is drawn
    by number with probability f_i, then d by inverting the d⁻³ CDF on [a_i, b_i]:

        d = (a⁻² − u (a⁻² − b⁻²))^(−1/2),  u ~ U(0, 1).

    With this choice the expected mass in every class of the drawn sample is exactly w_i (the
    statistical test in ``tests/test_psd.py`` checks it), and the mass inside a class is spread
    evenly in d, the least-informative assumption a sieve analysis allows. The class number
    mean is 2ab/(a + b). A lower opening of 0 (the pan) has infinitely many fine particles under
    this rule and is refused: give the pan a lower bound.

``lognormal``
    A number-based lognormal with ``median`` (m) and geometric standard deviation ``gsd``,
    optionally truncated to [``min_diameter``, ``max_diameter``]. Without an explicit truncation
    it is truncated at median·gsd^(±4) (probability 6·10⁻⁵ outside) so that the engine has a
    finite largest particle for its neighbour cells.

Scaling (``particles.psd.scale``)
    The drawn diameters are multiplied by ``scale``; with ``scale = "auto"`` by the factor that
    makes the distribution's number-mean diameter equal ``particles.diameter``. A 45 µm powder
    thus runs in a 1 m outlet with the same D/d_mean as in its real device (docs/spec.md §6, the
    similarity argument in docs/powders.md). ``auto`` uses the analytic number mean of the
    distribution, not the sample mean, so insertion waves drawn separately all share one scale.

Coarse-graining (``particles.coarse_grain`` = α, :mod:`hopperflow.model.coarse`)
    ``particles.diameter`` and the PSD (after ``scale``) are the *real* sizes; the functions below
    that the engines call (:func:`sample_diameters`, :func:`diameter_bounds`,
    :func:`number_mean_diameter`, :func:`mean_particle_volume`) return the *simulated* ones,
    α times larger (α³ times the volume); ``real=True`` gives the real ones. α = 1 (the
    default) changes nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .table import read_table

# the scenario's sections PSD and Particles (hopperflow.model.scenario), not imported: the
# scenario's own validators call these functions (the field settings' check)
PSD = Any
Particles = Any

FRACTION_TOLERANCE = 0.01  # |Σ mass_fraction − 1| allowed before the file is refused
LOGNORMAL_TAIL_SIGMAS = 4.0
UNIT_FACTORS = {"m": 1.0, "mm": 1e-3, "um": 1e-6}

_HERE = Path(__file__).resolve()
# Where example PSD files are looked for when a bare name is given (source tree / package data)
EXAMPLE_DIRS = (_HERE.parents[1] / "examples", _HERE.parents[3] / "examples")


class PSDError(ValueError):
    """A PSD that cannot be used: the message names the file, the line and the field."""


@dataclass(frozen=True)
class SieveTable:
    """A sieve analysis in metres: class bounds ``lower``/``upper`` (m), mass fractions ``mass``
    (sum 1), number fractions ``number`` (sum 1, see the module docstring), ``source`` file."""

    lower: np.ndarray
    upper: np.ndarray
    mass: np.ndarray
    number: np.ndarray
    source: str

    @property
    def number_mean(self) -> float:
        """Number-mean diameter Σ f_i · 2 a_i b_i / (a_i + b_i) (m)."""
        a, b = self.lower, self.upper
        return float(np.sum(self.number * 2 * a * b / (a + b)))

    def moment(self, k: int) -> float:
        """Number moment E[d^k] (m^k) of the within-class d⁻³ density (k ≠ 2)."""
        a, b = self.lower, self.upper
        norm = (a**-2.0 - b**-2.0) / 2.0
        if k == 2:
            per = np.log(b / a) / norm
        else:
            per = (b ** (k - 2.0) - a ** (k - 2.0)) / (k - 2.0) / norm
        return float(np.sum(self.number * per))


def resolve_file(name: str) -> Path:
    """The PSD file: as given (absolute or relative to the working directory), else a bare
    name found in the shipped examples."""
    p = Path(name)
    if p.is_file():
        return p.resolve()
    for d in EXAMPLE_DIRS:
        cand = d / p.name
        if cand.is_file():
            return cand
    raise PSDError(
        f"particles.psd.file = {name!r}: file not found (looked in the working directory and in "
        f"{', '.join(str(d) for d in EXAMPLE_DIRS)})"
    )


def read_sieve_csv(path: str | Path, unit: str = "um") -> SieveTable:
    """Read and validate a sieve-analysis CSV (see the module docstring). Openings are converted
    from ``unit`` ('m', 'mm', 'um') to m. Errors name the file, the line and the field."""
    path = resolve_file(str(path))
    return _read_sieve_cached(str(path), path.stat().st_mtime_ns, unit)


def read_laser_csv(path: str | Path, unit: str = "um") -> SieveTable:
    """Read and validate a laser-diffraction table: a CSV with one row per size bin, columns
    ``lower``, ``upper`` (bin edges in ``unit``) and ``volume_percent`` (volume % per bin, summing
    to 100 within 100·:data:`FRACTION_TOLERANCE`). Volume fractions are mass fractions at one solid
    density, so the table is used as a sieve analysis (the module docstring's within-class rule);
    empty bins (0 %) are allowed. Errors name the file, the line and the field."""
    path = resolve_file(str(path))
    return _read_sieve_cached(str(path), path.stat().st_mtime_ns, unit, "laser")


@lru_cache(maxsize=32)
def _read_sieve_cached(path_s: str, _mtime: int, unit: str, kind: str = "sieve") -> SieveTable:
    path = Path(path_s)
    if unit not in UNIT_FACTORS:
        raise PSDError(f"{path}: particles.psd.unit = {unit!r}; allowed: {', '.join(UNIT_FACTORS)}")
    factor = UNIT_FACTORS[unit]
    expected = (
        "columns lower,upper,volume_percent"
        if kind == "laser"
        else "columns lower,upper,mass_fraction (or mass_retained)"
    )
    header_line, names, table = read_table(path, ("lower", "upper"), PSDError, expected)
    if kind == "laser":
        if "volume_percent" not in names:
            raise PSDError(
                f"{path}, line {header_line}: missing column 'volume_percent' (header: {','.join(names)}; "
                "a laser-diffraction table has lower,upper,volume_percent)"
            )
        mcol = "volume_percent"
    elif "mass_fraction" in names:
        mcol = "mass_fraction"
    elif "mass_retained" in names:
        mcol = "mass_retained"
    else:
        raise PSDError(
            f"{path}, line {header_line}: missing column 'mass_fraction' or 'mass_retained' (header: {','.join(names)})"
        )
    rows = []
    for lineno, rec in table:
        row = []
        for col in ("lower", "upper", mcol):
            raw = rec.get(col, "")
            try:
                x = float(raw)
            except ValueError:
                raise PSDError(f"{path}, line {lineno}: field '{col}' = {raw!r} is not a number") from None
            if not math.isfinite(x) or x < 0:
                raise PSDError(f"{path}, line {lineno}: field '{col}' = {raw!r} must be a finite number ≥ 0")
            row.append(x)
        lo, up, m = row
        if lo <= 0:
            raise PSDError(
                f"{path}, line {lineno}: field 'lower' = {lo:g} must be > 0 (a pan class needs a "
                "lower bound, e.g. the smallest particle seen)"
            )
        if up <= lo:
            raise PSDError(f"{path}, line {lineno}: field 'upper' = {up:g} must exceed 'lower' = {lo:g}")
        rows.append((lineno, lo, up, m))
    if not rows:
        raise PSDError(f"{path}: no sieve classes below the header (line {header_line})")
    rows.sort(key=lambda r: r[1])
    for (l0, _, u0, _), (l1, lo1, _, _) in zip(rows, rows[1:]):
        if lo1 < u0 * (1 - 1e-9):
            raise PSDError(f"{path}, line {l1}: field 'lower' = {lo1:g} overlaps the class on line {l0} (upper {u0:g})")
    a = np.array([r[1] for r in rows]) * factor
    b = np.array([r[2] for r in rows]) * factor
    w = np.array([r[3] for r in rows], dtype=float)
    total = w.sum()
    if total <= 0:
        raise PSDError(f"{path}: field '{mcol}': all classes are empty (sum = 0)")
    if mcol == "mass_fraction" and abs(total - 1.0) > FRACTION_TOLERANCE:
        raise PSDError(
            f"{path}, lines {rows[0][0]}-{rows[-1][0]}: field 'mass_fraction' sums to {total:.6g}, "
            f"not 1 (off by {total - 1.0:+.4g}; tolerance {FRACTION_TOLERANCE:g}); give fractions summing "
            "to 1 or name the column 'mass_retained' to give masses"
        )
    if mcol == "volume_percent" and abs(total - 100.0) > 100.0 * FRACTION_TOLERANCE:
        raise PSDError(
            f"{path}, lines {rows[0][0]}-{rows[-1][0]}: field 'volume_percent' sums to {total:.6g} %, "
            f"not 100 % (off by {total - 100.0:+.4g} %; tolerance {100.0 * FRACTION_TOLERANCE:g} %)"
        )
    w = w / total
    f = w * (a**-2.0 - b**-2.0) / (2.0 * (b - a))
    f = f / f.sum()
    return SieveTable(a, b, w, f, str(path))


# --------------------------------------------------------------------------- lognormal


def _lognormal_bounds(psd: PSD) -> tuple[float, float]:
    assert psd.median is not None and psd.gsd is not None  # a lognormal PSD has both (scenario validation)
    lo = psd.min_diameter if psd.min_diameter is not None else psd.median * psd.gsd**-LOGNORMAL_TAIL_SIGMAS
    hi = psd.max_diameter if psd.max_diameter is not None else psd.median * psd.gsd**LOGNORMAL_TAIL_SIGMAS
    if hi <= lo:
        raise PSDError(f"particles.psd: max_diameter = {hi:g} m must exceed min_diameter = {lo:g} m")
    return lo, hi


def _lognormal_u_range(psd: PSD) -> tuple[float, float, float, float]:
    from scipy.stats import norm

    lo, hi = _lognormal_bounds(psd)
    assert psd.median is not None and psd.gsd is not None  # a lognormal PSD has both (scenario validation)
    mu, s = math.log(psd.median), math.log(psd.gsd)
    return float(norm.cdf((math.log(lo) - mu) / s)), float(norm.cdf((math.log(hi) - mu) / s)), mu, s


def _lognormal_moment(psd: PSD, k: float) -> float:
    """E[d^k] (m^k) of the truncated number lognormal."""
    from scipy.stats import norm

    lo, hi = _lognormal_bounds(psd)
    assert psd.median is not None and psd.gsd is not None  # a lognormal PSD has both (scenario validation)
    mu, s = math.log(psd.median), math.log(psd.gsd)
    zlo, zhi = (math.log(lo) - mu) / s, (math.log(hi) - mu) / s
    num = norm.cdf(zhi - k * s) - norm.cdf(zlo - k * s)
    den = norm.cdf(zhi) - norm.cdf(zlo)
    return float(math.exp(k * mu + 0.5 * (k * s) ** 2) * num / den)


# --------------------------------------------------------------------------- d10 / d50 / d90

QUANTILES = (0.1, 0.5, 0.9)
Z90 = 1.2815515655446004  # Φ⁻¹(0.9): ln d90 − ln d50 of a lognormal, in units of σ
RR_CUT = 1e-3  # a Rosin–Rammler fit is tabulated between F = RR_CUT and 1 − RR_CUT of its basis
RR_BINS = 300  # log-spaced bins of that table


@dataclass(frozen=True)
class QuantileFit:
    """A distribution fitted to d10, d50, d90 (m) of the ``basis`` ("volume": laser diffraction's
    Dv10/Dv50/Dv90, "number"). ``kind`` "lognormal": F(d) = Φ((ln d − μ)/σ), least squares in
    ln d at z = Φ⁻¹(q) (z = −z90, 0, z90): μ = mean of the three ln d_q, σ = (ln d90 − ln d10)/(2 z90);
    ``parameters`` median_m = e^μ, gsd = e^σ. ``kind`` "rosin_rammler": F(d) = 1 − exp(−(d/λ)^n),
    least squares in ln d against y = ln(−ln(1 − q)) (ln d = ln λ + y/n); ``parameters`` d63_m = λ,
    n. ``fitted``: the fit's d10, d50, d90 (m); ``residuals``: fitted/given − 1 at each."""

    kind: str
    basis: str
    given: tuple[float, float, float]
    parameters: dict
    fitted: tuple[float, float, float]

    @property
    def residuals(self) -> tuple[float, float, float]:
        r = [f / g - 1.0 for f, g in zip(self.fitted, self.given)]
        return r[0], r[1], r[2]

    def to_dict(self) -> dict:
        return {
            "kind": self.kind,
            "basis": self.basis,
            "given_d10_d50_d90_m": list(self.given),
            "fitted_d10_d50_d90_m": list(self.fitted),
            "relative_residuals": list(self.residuals),
            "max_abs_relative_residual": max(abs(r) for r in self.residuals),
            **self.parameters,
        }


def check_quantiles(d10, d50, d90, where: str = "particles.psd") -> None:
    """d10 < d50 < d90, all > 0 and finite: PSDError naming the field and the reason."""
    for name, v in (("d10", d10), ("d50", d50), ("d90", d90)):
        if v is None:
            raise PSDError(f"{where}.{name} is required for kind = 'quantiles' (d10, d50, d90 in m)")
        if not (math.isfinite(v) and v > 0):
            raise PSDError(f"{where}.{name} = {v!r}: a diameter must be a finite number > 0 m")
    if not d10 < d50:
        raise PSDError(
            f"{where}.d10 = {d10:g} m must be smaller than {where}.d50 = {d50:g} m (10 % are finer than d10)"
        )
    if not d50 < d90:
        raise PSDError(
            f"{where}.d50 = {d50:g} m must be smaller than {where}.d90 = {d90:g} m (90 % are finer than d90)"
        )


def fit_quantiles(d10: float, d50: float, d90: float, kind: str = "lognormal", basis: str = "volume") -> QuantileFit:
    """Fit a lognormal or a Rosin–Rammler distribution to d10, d50, d90 (m) (:class:`QuantileFit`)."""
    check_quantiles(d10, d50, d90)
    given = (float(d10), float(d50), float(d90))
    x = np.log(given)
    if kind == "lognormal":
        z = np.array([-Z90, 0.0, Z90])
        mu = float(x.mean())
        sigma = float((x[2] - x[0]) / (2.0 * Z90))
        fitted = np.exp(mu + sigma * z)
        params = {"median_m": math.exp(mu), "gsd": math.exp(sigma), "sigma_ln": sigma}
    elif kind == "rosin_rammler":
        y = np.log(-np.log(1.0 - np.array(QUANTILES)))
        slope, intercept = np.polyfit(y, x, 1)  # ln d = ln λ + y / n
        n, lam = 1.0 / float(slope), math.exp(float(intercept))
        fitted = lam * (-np.log(1.0 - np.array(QUANTILES))) ** (1.0 / n)
        params = {"d63_m": lam, "n": n}
    else:
        raise PSDError(f"particles.psd.fit = {kind!r}; allowed: 'lognormal', 'rosin_rammler'")
    f = tuple(float(v) for v in fitted)
    return QuantileFit(kind, basis, given, params, (f[0], f[1], f[2]))


@dataclass(frozen=True)
class _NumberLognormal:
    """A number-based truncated lognormal, duck-typed like the scenario's lognormal PSD section."""

    median: float
    gsd: float
    min_diameter: float | None
    max_diameter: float | None


def quantile_fit(psd: PSD) -> QuantileFit:
    """The :class:`QuantileFit` of a ``kind = "quantiles"`` PSD section."""
    return fit_quantiles(psd.d10, psd.d50, psd.d90, psd.fit or "lognormal", psd.basis or "volume")


@lru_cache(maxsize=32)
def _quantile_distribution(d10, d50, d90, fit, basis, dmin, dmax) -> _NumberLognormal | SieveTable:
    qf = fit_quantiles(d10, d50, d90, fit, basis)
    if fit == "lognormal":
        sigma = qf.parameters["sigma_ln"]
        mu = math.log(qf.parameters["median_m"])
        # a volume lognormal (μ_v, σ) is the number lognormal (μ_v − 3σ², σ) (Hatch–Choate)
        mu_n = mu - 3.0 * sigma**2 if basis == "volume" else mu
        lo = dmin if dmin is not None else math.exp(mu_n - LOGNORMAL_TAIL_SIGMAS * sigma)
        hi = dmax if dmax is not None else math.exp(mu + LOGNORMAL_TAIL_SIGMAS * sigma)
        return _NumberLognormal(math.exp(mu_n), math.exp(sigma), lo, hi)
    lam, n = qf.parameters["d63_m"], qf.parameters["n"]
    lo = dmin if dmin is not None else lam * (-math.log(1.0 - RR_CUT)) ** (1.0 / n)
    hi = dmax if dmax is not None else lam * (-math.log(RR_CUT)) ** (1.0 / n)
    if hi <= lo:
        raise PSDError(f"particles.psd: max_diameter = {hi:g} m must exceed min_diameter = {lo:g} m")
    edges = np.geomspace(lo, hi, RR_BINS + 1)
    F = 1.0 - np.exp(-((edges / lam) ** n))
    dF = np.diff(F)
    a, b = edges[:-1], edges[1:]
    per_number = (a**-2.0 - b**-2.0) / (2.0 * (b - a))  # number per unit mass of a class (module docstring)
    w = dF if basis == "volume" else dF / per_number
    w = w / w.sum()
    f = w * per_number
    source = f"Rosin-Rammler fit ({basis}) d63 = {lam:.4g} m, n = {n:.4g}, {RR_BINS} bins"
    return SieveTable(a, b, w, f / f.sum(), source)


def _distribution(psd: PSD) -> Any:
    """The unscaled distribution to draw from: a :class:`SieveTable` (sieve, laser, a
    Rosin–Rammler fit) or a number lognormal (the lognormal section itself, a lognormal fit)."""
    if psd.kind == "sieve":
        assert psd.file is not None  # a sieve PSD has its file (scenario validation)
        return read_sieve_csv(psd.file, psd.unit)
    if psd.kind == "laser":
        assert psd.file is not None  # a laser PSD has its file (scenario validation)
        return read_laser_csv(psd.file, psd.unit)
    if psd.kind == "quantiles":
        return _quantile_distribution(
            psd.d10, psd.d50, psd.d90, psd.fit or "lognormal", psd.basis or "volume", psd.min_diameter, psd.max_diameter
        )
    return psd


# --------------------------------------------------------------------------- the engine's API


def _raw_mean_and_bounds(psd: PSD) -> tuple[float, float, float]:
    """Unscaled (number mean, smallest, largest) diameter in m."""
    dist = _distribution(psd)
    if isinstance(dist, SieveTable):
        return dist.number_mean, float(dist.lower.min()), float(dist.upper.max())
    lo, hi = _lognormal_bounds(dist)
    return _lognormal_moment(dist, 1.0), lo, hi


def scale_factor(particles: Particles) -> float:
    """The factor applied to raw PSD diameters: ``psd.scale``, or for ``"auto"``
    particles.diameter / (number-mean diameter of the distribution)."""
    psd = particles.psd
    if psd is None:
        return 1.0
    if psd.scale == "auto":
        mean, _, _ = _raw_mean_and_bounds(psd)
        return particles.diameter / mean
    return float(psd.scale)


def _alpha(particles: Particles, real: bool) -> float:
    """The coarse-graining factor α applied to real diameters (1 for ``real``)."""
    if real:
        return 1.0
    from .coarse_rules import coarse_grain

    return coarse_grain(particles)


def sample_diameters(particles: Particles, n: int, rng: np.random.Generator, real: bool = False) -> np.ndarray:
    """``n`` diameters (m), drawn by number from the scenario's distribution and scaled
    (module docstring), times the coarse-graining α unless ``real``. Monodisperse:
    ``particles.diameter`` (× α) for all."""
    alpha = _alpha(particles, real)
    if particles.psd is None:
        return np.full(n, particles.diameter * alpha)
    psd = _distribution(particles.psd)
    s = scale_factor(particles) * alpha
    if isinstance(psd, SieveTable):
        t = psd
        k = rng.choice(len(t.number), size=n, p=t.number)
        a, b = t.lower[k], t.upper[k]
        u = rng.random(n)
        d = (a**-2.0 - u * (a**-2.0 - b**-2.0)) ** -0.5
        return d * s
    from scipy.stats import norm

    ulo, uhi, mu, sg = _lognormal_u_range(psd)
    u = ulo + (uhi - ulo) * rng.random(n)
    return np.exp(mu + sg * norm.ppf(u)) * s


def diameter_bounds(particles: Particles, real: bool = False) -> tuple[float, float]:
    """(smallest, largest) diameter the distribution can produce, after scaling (m; × α unless ``real``)."""
    a = _alpha(particles, real)
    if particles.psd is None:
        return particles.diameter * a, particles.diameter * a
    s = scale_factor(particles) * a
    _, lo, hi = _raw_mean_and_bounds(particles.psd)
    return lo * s, hi * s


def number_mean_diameter(particles: Particles, real: bool = False) -> float:
    """Analytic number-mean diameter after scaling (m; × α unless ``real``)."""
    a = _alpha(particles, real)
    if particles.psd is None:
        return particles.diameter * a
    mean, _, _ = _raw_mean_and_bounds(particles.psd)
    return mean * scale_factor(particles) * a


def mean_particle_volume(particles: Particles, real: bool = False) -> float:
    """Number-mean sphere volume (π/6) E[d³] after scaling (m³; × α³ unless ``real``); used for
    cost estimates and the fill."""
    a = _alpha(particles, real)
    if particles.psd is None:
        return math.pi / 6.0 * (particles.diameter * a) ** 3
    psd = _distribution(particles.psd)
    s = scale_factor(particles) * a
    if isinstance(psd, SieveTable):
        m3 = psd.moment(3)
    else:
        m3 = _lognormal_moment(psd, 3.0)
    return math.pi / 6.0 * m3 * s**3


# --------------------------------------------------------------------------- target against inserted


def target_cdf(particles: Particles, d: np.ndarray, basis: str = "number", real: bool = True) -> np.ndarray:
    """The distribution's cumulative fraction finer than ``d`` (m), by ``basis`` "number" or
    "volume", at the real sizes (``real``) or the simulated ones (× α). Table kinds (sieve, laser,
    a Rosin–Rammler fit): the module docstring's within-class rule (number ∝ d⁻³, mass uniform in
    d); lognormal kinds: the truncated lognormal, whose volume distribution is the lognormal with
    μ + 3σ² (Hatch–Choate) truncated at the same sizes."""
    from scipy.stats import norm

    d = np.asarray(d, dtype=float)
    if particles.psd is None:
        d0 = particles.diameter * _alpha(particles, real)
        return (d >= d0).astype(float)
    x = d / (scale_factor(particles) * _alpha(particles, real))  # in the distribution's own sizes
    dist = _distribution(particles.psd)
    if isinstance(dist, SieveTable):
        # classes sorted and not overlapping (read_sieve_csv): those below class j (the last with
        # lower <= d) are finer than d entirely, class j in part; O(N log K)
        w = dist.number if basis == "number" else dist.mass
        before = np.concatenate([[0.0], np.cumsum(w)])
        j = np.searchsorted(dist.lower, x, side="right") - 1
        inside = j >= 0
        jj = np.clip(j, 0, len(w) - 1)
        a, b = dist.lower[jj], dist.upper[jj]
        xc = np.clip(x, a, b)
        if basis == "number":
            part = (a**-2.0 - xc**-2.0) / (a**-2.0 - b**-2.0)
        else:
            part = (xc - a) / (b - a)
        return np.where(inside, before[jj] + w[jj] * np.clip(part, 0.0, 1.0), 0.0)
    lo, hi = _lognormal_bounds(dist)
    mu, s = math.log(dist.median), math.log(dist.gsd)
    if basis == "volume":
        mu += 3.0 * s * s
    zlo, zhi = norm.cdf((math.log(lo) - mu) / s), norm.cdf((math.log(hi) - mu) / s)
    with np.errstate(divide="ignore"):
        z = norm.cdf((np.log(np.clip(x, lo, hi)) - mu) / s)
    return np.clip((z - zlo) / (zhi - zlo), 0.0, 1.0)


def ks_distance(sample: np.ndarray, cdf: np.ndarray, weights: np.ndarray | None = None) -> float:
    """Kolmogorov–Smirnov distance sup_d |F_sample(d) − F(d)| of a sample (``cdf`` = the target's
    F at each sample value, same order), with ``weights`` (e.g. d³ for volume) or by number."""
    order = np.argsort(sample, kind="stable")
    F = np.asarray(cdf, dtype=float)[order]
    w = np.ones(len(F)) if weights is None else np.asarray(weights, dtype=float)[order]
    if len(F) == 0:
        return float("nan")
    W = np.cumsum(w) / w.sum()
    W0 = np.concatenate([[0.0], W[:-1]])
    return float(max(np.max(W - F), np.max(F - W0)))


def psd_comparison(particles: Particles, diameters: np.ndarray, simulated: bool = True) -> dict:
    """summary.json's comparison of inserted spheres with the target distribution: the
    Kolmogorov–Smirnov distance by number (``psd_ks_distance``: the spheres' empirical number
    CDF against the target's number CDF) and by volume (``psd_ks_distance_volume``: d³-weighted
    against the target's volume CDF), the sample size and the 95 % critical value 1.358/√N of
    the number KS for N independent draws (larger: the inserted spheres are not a sample of the
    target, e.g. a fill that kept only the smaller ones). ``diameters`` are the simulated sizes
    (÷ α, the comparison is in real sizes), or real ones with ``simulated = False``. {} when
    monodisperse. A ``quantiles`` PSD adds ``psd_fit`` (:meth:`QuantileFit.to_dict`)."""
    if particles.psd is None:
        return {}
    d = np.asarray(diameters, dtype=float)
    if simulated:
        d = d / _alpha(particles, False)
    out: dict = {
        "psd_kind": particles.psd.kind,
        "psd_ks_distance": ks_distance(d, target_cdf(particles, d, "number")),
        "psd_ks_basis": "number",
        "psd_ks_distance_volume": ks_distance(d, target_cdf(particles, d, "volume"), d**3),
        "psd_ks_compares": "the spheres in the bed at release (real sizes) against the target distribution",
        "psd_ks_n": int(len(d)),
        "psd_ks_critical_95": 1.358 / math.sqrt(len(d)) if len(d) else None,
    }
    if particles.psd.kind == "quantiles":
        out["psd_fit"] = quantile_fit(particles.psd).to_dict()
    return out
