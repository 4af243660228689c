"""The Beverloo fit across cases (docs/spec.md §6; Beverloo, Leniger & van de Velde, Chem. Eng. Sci. 15,
260 (1961); the paper's eq. 1):

    Q = C ρ √g (D − k d)^a                                              (kg/s)

with Q the mass flow rate (kg/s), ρ a density (kg/m³: the particle density, as the paper, or the
bulk density ρ_b = φ ρ with the measured packing fraction φ, as the engineering literature),
g (m/s²), outlet diameter D (m), particle diameter d (m), discharge coefficient C, shape factor k
and exponent a (dimensionless). Three fits: ``"C"`` (k and a fixed: the paper fixes a = 2.5 and
g = 9.8 and reports only C = 0.56 without stating k; our default fixed k is :data:`DEFAULT_K`),
``"Ck"`` and ``"Cka"``.

Parameters come from weighted non-linear least squares (``scipy.optimize.curve_fit``; weights
1/σ_Q² when the cases carry uncertainties, the covariance scaled by the reduced χ² —
``absolute_sigma=False`` — because block-average errors do not include case-to-case scatter).
Confidence intervals are value ± t_{(1+c)/2, n−p} · σ (Student t with n − p degrees of freedom),
95 % by default; a fit needs at least one degree of freedom (n ≥ p + 1 cases), else it is refused
("not enough cases"): with n = p the curve passes through every point and says nothing.

Verdict (:attr:`BeverlooFit.verdict`): with per-case errors σ_Q, χ²_red = Σ (r_i/σ_i)² / (n − p)
and p_χ² = P(χ²_{n−p} > (n − p) χ²_red); "Beverloo holds within errors" when p_χ² ≥ 0.01, else
"Beverloo does not hold within errors: χ²_red = …, largest residual at <case> (…σ)". Without
per-case errors χ² has no scale and the verdict says so.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from .records import case_fields
from .stats import finite_or_none, t_quantile

FITS = {"C": ("C",), "Ck": ("C", "k"), "Cka": ("C", "k", "a")}
DEFAULT_K = 1.5  # the engineering literature's k for spheres (Nedderman 1992, ch. 10)
DEFAULT_A = 2.5  # the paper's exponent for a 3D hopper
G_PAPER = 9.8  # the paper's fit used g = 9.8 m/s² (its simulation used 9.81)


class FitError(ValueError):
    """A fit that cannot be made (too few cases, bad input): the message says why."""


@dataclass
class Parameter:
    name: str
    value: float
    stderr: float | None
    ci_low: float | None
    ci_high: float | None
    fixed: bool = False


@dataclass
class CaseResidual:
    label: str
    outlet_diameter_m: float
    particle_diameter_m: float
    density_kg_m3: float
    flow_rate_kg_s: float
    flow_rate_err_kg_s: float | None
    fitted_kg_s: float
    residual_kg_s: float
    relative_residual: float


@dataclass
class BeverlooFit:
    """Result of :func:`fit_beverloo`. ``params`` by name (C, k, a); ``excluded`` lists
    (label, reason) of the cases left out."""

    fit: str
    density: str
    g: float
    confidence: float
    params: dict[str, Parameter]
    residuals: list[CaseResidual]
    excluded: list[tuple[str, str]] = field(default_factory=list)
    chi2_reduced: float | None = None
    dof: int = 0
    n_cases: int = 0
    chi2_p_value: float | None = None  # P(χ²_dof > observed χ²), None without per-case errors
    verdict: str = ""

    @property
    def C(self) -> float:
        return self.params["C"].value

    @property
    def k(self) -> float:
        return self.params["k"].value

    @property
    def a(self) -> float:
        return self.params["a"].value

    def predict(self, outlet_diameter, particle_diameter, density) -> np.ndarray:
        """Q (kg/s) of the fitted law for D (m), d (m), ρ (kg/m³) of the same convention."""
        return beverloo_flow_rate(outlet_diameter, particle_diameter, density, self.C, self.k, self.a, self.g)

    def describe(self) -> str:
        """The parameters with their confidence intervals (the interval first: a ± σ would read as
        the interval and is ~2× narrower), e.g. ``C = 0.48 [95 % CI 0.23, 0.73] (σ = 0.02)``."""
        parts = []
        for p in self.params.values():
            if p.fixed:
                parts.append(f"{p.name} = {p.value:.4g} (fixed)")
            elif p.stderr is None or p.ci_low is None:
                parts.append(f"{p.name} = {p.value:.4g} (no interval)")
            else:
                parts.append(
                    f"{p.name} = {p.value:.4g} [{100 * self.confidence:.0f} % CI {p.ci_low:.4g}, "
                    f"{p.ci_high:.4g}] (σ = {p.stderr:.2g})"
                )
        return ", ".join(parts)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["excluded"] = [{"label": a, "reason": b} for a, b in self.excluded]
        d["description"] = self.describe()
        return _clean(d)


@dataclass
class FitFailure:
    """A Beverloo fit that could not be made (the :class:`FitError` message in ``error``), kept
    in a study's results in place of its :class:`BeverlooFit`. ``fit`` ('C', 'Ck', 'Cka') and
    ``density`` ('particle', 'bulk') are written into analysis.json only when given."""

    error: str
    fit: str | None = None
    density: str | None = None

    def to_dict(self) -> dict:
        d: dict = {"error": self.error}
        if self.fit is not None:
            d["fit"] = self.fit
        if self.density is not None:
            d["density"] = self.density
        return d


def _clean(obj):
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, float):
        return finite_or_none(obj)
    return obj


def beverloo_flow_rate(outlet_diameter, particle_diameter, density, C, k, a=DEFAULT_A, g=9.81):
    """Q = C ρ √g (D − k d)^a (kg/s); zero where D ≤ k d. Lengths in m, ρ in kg/m³, g in m/s²."""
    D = np.asarray(outlet_diameter, float)
    d = np.asarray(particle_diameter, float)
    eff = np.clip(D - k * d, 0.0, None)
    return C * np.asarray(density, float) * math.sqrt(g) * eff**a


@dataclass(frozen=True)
class BeverlooOptions:
    """How a Beverloo fit is made: ``fit`` 'C', 'Ck' or 'Cka' (the free parameters), ``k`` and
    ``a`` the fixed values (and starting values when fitted), g (m/s²), the ``confidence`` of the
    intervals, and the ``density_convention`` recorded with the fit ('particle' ρ or 'bulk' φ ρ)."""

    fit: str = "C"
    k: float = DEFAULT_K
    a: float = DEFAULT_A
    g: float = 9.81
    confidence: float = 0.95
    density_convention: str = "particle"


def fit_beverloo_arrays(
    outlet_diameter,
    particle_diameter,
    flow_rate,
    density,
    *,
    flow_rate_err=None,
    labels=None,
    options: BeverlooOptions = BeverlooOptions(),
) -> BeverlooFit:
    """Fit Q = C ρ √g (D − k d)^a to arrays (SI) as ``options`` say (:class:`BeverlooOptions`).

    Steps: the data (:func:`_fit_data`), the weighted least squares (:func:`_least_squares`), the
    parameters with their confidence intervals (:func:`_fit_parameters`), χ² and the verdict, the
    residual of every case (:func:`_case_residuals`)."""
    fit, k, a, g, confidence = options.fit, options.k, options.a, options.g, options.confidence
    if fit not in FITS:
        raise FitError(f"fit = {fit!r}; allowed: {', '.join(FITS)}")
    names = FITS[fit]
    data = _fit_data(outlet_diameter, particle_diameter, flow_rate, density, flow_rate_err, labels)
    n = len(data.flow_rate)
    if n < len(names) + 1:
        raise FitError(
            f"not enough cases: Beverloo fit '{fit}' has {len(names)} free parameter(s) and needs at "
            f"least {len(names) + 1} cases with a steady flow rate (one degree of freedom), got {n}"
        )
    law = _BeverlooLaw(names, k, a, math.sqrt(g))
    popt, pcov = _least_squares(data, law, fit)
    dof = n - len(names)
    params = _fit_parameters(popt, pcov, law, dof, confidence)
    fitted = law(data.x, *popt)
    res = data.flow_rate - fitted
    sigma = data.sigma
    w = 1.0 / sigma**2 if sigma is not None else np.ones(n)
    chi2 = float(np.sum(w * res**2) / dof) if dof > 0 else None
    chi2_p, verdict = _verdict(chi2, dof, res, fitted, sigma, data.labels)
    residuals = _case_residuals(data, fitted)
    return BeverlooFit(
        fit, options.density_convention, g, confidence, params, residuals, [], chi2, dof, n, chi2_p, verdict
    )


@dataclass(frozen=True)
class _FitData:
    """The cases of a fit as arrays (SI): D, d, ρ (per case), Q, the per-case errors σ_Q (None
    unless every case has a finite positive one) and the labels."""

    outlet_diameter: np.ndarray
    particle_diameter: np.ndarray
    density: np.ndarray
    flow_rate: np.ndarray
    sigma: np.ndarray | None
    labels: list

    @property
    def x(self) -> np.ndarray:
        """The independent variables of the law, rows D, d, ρ."""
        return np.vstack([self.outlet_diameter, self.particle_diameter, self.density])


def _fit_data(outlet_diameter, particle_diameter, flow_rate, density, flow_rate_err, labels) -> _FitData:
    """The fit's arrays; ρ broadcast to every case, the default labels case0, case1, …"""
    q = np.asarray(flow_rate, float)
    n = len(q)
    sigma = None
    if flow_rate_err is not None:
        s = np.asarray([np.nan if e is None else e for e in flow_rate_err], float)
        if np.all(np.isfinite(s) & (s > 0)):
            sigma = s
    return _FitData(
        np.asarray(outlet_diameter, float),
        np.asarray(particle_diameter, float),
        np.asarray(density, float) * np.ones_like(q),
        q,
        sigma,
        list(labels) if labels is not None else [f"case{i}" for i in range(n)],
    )


@dataclass(frozen=True)
class _BeverlooLaw:
    """Q = C ρ √g (D − k d)^a with the free parameters ``names`` (the others fixed at ``k``, ``a``);
    ``sqrt_g`` = √g (m^½/s)."""

    names: tuple
    k: float
    a: float
    sqrt_g: float

    def __call__(self, x, *p):
        vals = dict(zip(self.names, p))
        k, a = vals.get("k", self.k), vals.get("a", self.a)
        return vals["C"] * x[2] * self.sqrt_g * np.clip(x[0] - k * x[1], 1e-12, None) ** a


def _least_squares(data: _FitData, law: _BeverlooLaw, fit: str):
    """(popt, pcov) of the weighted least squares (scipy's curve_fit, trust region within bounds
    C ≥ 0, 0 ≤ k < min D/d, 0.5 ≤ a ≤ 6), started from C by linear least squares at the fixed k, a."""
    import warnings

    from scipy.optimize import OptimizeWarning, curve_fit

    D, d, rho, Q = data.outlet_diameter, data.particle_diameter, data.density, data.flow_rate
    k, a, n_free = law.k, law.a, len(law.names)
    # start: C from the fixed k, a by linear least squares
    base = rho * law.sqrt_g * np.clip(D - k * d, 1e-12, None) ** a
    c0 = float(np.sum(base * Q) / np.sum(base * base))
    p0 = [c0, k, a][:n_free]
    kmax = float(np.min(D / d)) * (1 - 1e-6)
    lower = [0.0, 0.0, 0.5][:n_free]
    upper = [np.inf, kmax, 6.0][:n_free]
    p0 = [
        min(max(v, lo + 1e-9), hi - 1e-9) if math.isfinite(hi) else max(v, lo + 1e-9)
        for v, lo, hi in zip(p0, lower, upper)
    ]
    try:
        with warnings.catch_warnings():  # n = p: no covariance, reported as missing intervals
            warnings.simplefilter("ignore", OptimizeWarning)
            return curve_fit(
                law, data.x, Q, p0=p0, sigma=data.sigma, absolute_sigma=False, bounds=(lower, upper), maxfev=20000
            )
    except (RuntimeError, ValueError) as err:
        raise FitError(f"Beverloo fit '{fit}' did not converge: {err}") from None


def _fit_parameters(popt, pcov, law: _BeverlooLaw, dof: int, confidence: float) -> dict[str, Parameter]:
    """C, k, a in that order: the fitted ones with σ and the Student-t interval at ``confidence``
    (none without a degree of freedom or a finite variance), the others marked fixed."""
    tq = t_quantile(confidence, dof)
    params: dict[str, Parameter] = {}
    for i, name in enumerate(law.names):
        se = math.sqrt(pcov[i, i]) if dof > 0 and np.isfinite(pcov[i, i]) else None
        lo = popt[i] - tq * se if se is not None else None
        hi = popt[i] + tq * se if se is not None else None
        params[name] = Parameter(name, float(popt[i]), se, lo, hi)
    for name, val in (("C", None), ("k", law.k), ("a", law.a)):
        if name not in params:
            params[name] = Parameter(name, float(val), None, None, None, fixed=True)  # type: ignore[arg-type]  # C (None) is always fitted
    return {name: params[name] for name in ("C", "k", "a")}


def _case_residuals(data: _FitData, fitted) -> list[CaseResidual]:
    """Every case's Q, fitted Q, residual and relative residual."""
    res = data.flow_rate - fitted
    sigma = data.sigma
    return [
        CaseResidual(
            data.labels[i],
            float(data.outlet_diameter[i]),
            float(data.particle_diameter[i]),
            float(data.density[i]),
            float(data.flow_rate[i]),
            None if sigma is None else float(sigma[i]),
            float(fitted[i]),
            float(res[i]),
            float(res[i] / fitted[i]) if fitted[i] else math.nan,
        )
        for i in range(len(data.flow_rate))
    ]


def _pct(r: float, f: float) -> str:
    return f"{100 * r / f:+.0f} % of the fitted Q" if f else "fitted Q = 0"


def _verdict(chi2_red, dof, res, fitted, sigma, labels) -> tuple[float | None, str]:
    """(p_χ², plain verdict) of a fit; see the module docstring."""
    from scipy.stats import chi2 as chi2_dist

    if sigma is None or chi2_red is None:
        return None, "no per-case errors: χ² has no scale, the fit cannot be judged"
    pull = res / sigma
    i = int(np.argmax(np.abs(pull)))
    p = float(chi2_dist.sf(chi2_red * dof, dof))
    if p >= 0.01:
        return p, f"Beverloo holds within errors (χ²_red = {chi2_red:.3g}, p = {p:.2g})"
    return p, (
        f"Beverloo does not hold within errors: χ²_red = {chi2_red:.3g} (p = {p:.2g}), largest residual "
        f"at {labels[i]} ({pull[i]:+.1f}σ, {_pct(res[i], fitted[i])})"
    )


def fit_beverloo(
    cases,
    *,
    fit: str = "C",
    density: str = "particle",
    k: float = DEFAULT_K,
    a: float = DEFAULT_A,
    g: float = 9.81,
    confidence: float = 0.95,
    include_polydisperse: bool = False,
) -> BeverlooFit:
    """Fit over case records (:class:`~hopperflow.analysis.records.CaseRecord` objects, or dicts
    as in analysis.json with label, regime, steady_flow_rate_kg_s, steady_flow_rate_err_kg_s,
    outlet_diameter_m, particle_diameter_m, density_kg_m3, packing_fraction, polydisperse,
    fill_problem). Cases whose bed is not the requested, settled
    bed (a non-empty ``fill_problem``), non-steady cases, cases without a flow rate, polydisperse
    cases (unless ``include_polydisperse``) and, for ``density='bulk'``, cases without a
    measured packing fraction are excluded with the reason. ``density``: 'particle' (ρ) or
    'bulk' (ρ_b = φ ρ)."""
    if density not in ("particle", "bulk"):
        raise FitError(f"density = {density!r}; allowed: particle, bulk")
    keep, excluded = [], []
    for c in map(case_fields, cases):
        label = c.get("label", "?")
        if c.get("fill_problem"):
            excluded.append((label, f"fill incomplete: {c['fill_problem']}"))
        elif c.get("regime") != "steady":
            excluded.append((label, f"regime is {c.get('regime')}, not steady"))
        elif c.get("steady_flow_rate_kg_s") is None:
            excluded.append((label, "no steady flow rate"))
        elif c.get("polydisperse") and not include_polydisperse:
            excluded.append((label, "polydisperse cases are left out of the fit (not part of the D/d series)"))
        elif density == "bulk" and not c.get("packing_fraction"):
            excluded.append((label, "no measured packing fraction for the bulk density"))
        else:
            keep.append(c)
    why = "; ".join(f"{a}: {b}" for a, b in excluded) or "no cases given"
    if not keep:
        raise FitError(f"not enough cases: Beverloo fit '{fit}': no steady cases to fit (excluded: {why})")
    if len(keep) < len(FITS.get(fit, ())) + 1:
        raise FitError(
            f"not enough cases: Beverloo fit '{fit}' has {len(FITS.get(fit, ()))} free parameter(s) and needs at "
            f"least {len(FITS.get(fit, ())) + 1} steady cases (one degree of freedom), got {len(keep)} "
            f"({', '.join(c.get('label', '?') for c in keep)}; excluded: {why})"
        )
    rho = [c["density_kg_m3"] * (c["packing_fraction"] if density == "bulk" else 1.0) for c in keep]
    out = fit_beverloo_arrays(
        [c["outlet_diameter_m"] for c in keep],
        [c["particle_diameter_m"] for c in keep],
        [c["steady_flow_rate_kg_s"] for c in keep],
        rho,
        flow_rate_err=[c.get("steady_flow_rate_err_kg_s") for c in keep],
        labels=[c.get("label", "?") for c in keep],
        options=BeverlooOptions(fit, k, a, g, confidence, density),
    )
    out.excluded = excluded
    return out
