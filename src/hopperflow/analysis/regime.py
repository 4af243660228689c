"""Regime of one discharge: steady plateau, exponential decay or clog (docs/spec.md §6, docs/analysis.md).

Input is the run's time series (``timeseries.csv``): time since the opening t (s), cumulative
discharged mass M(t) (kg) and particles in the hopper. The flow rate of bin i is
Q_i = (M_i − M_{i−1}) / (t_i − t_{i−1}) (kg/s).

Definitions (all thresholds are keyword arguments with the defaults below):

- **flow phase**: from the first discharged mass to the time at which M reaches 98 % of its final
  value when the flow has stopped, or to the end of the record when it has not.
- **clogged**: no mass discharged during the last ``clog_window`` seconds while at least
  ``clog_min_remaining`` (default 5 %) of the particles present at the opening are still in the
  hopper, or nothing discharged at all. The window (:func:`clog_window_for`) is, when the
  scenario sets ``protocol.clog_time`` (the engine stops a run after that long without
  discharge), max(Δt_s, clog_time − 2 Δt_s) with Δt_s the sample interval: the record shows at
  least that much of the engine's no-flow interval (one row spacing, plus the LAMMPS engine's
  check granularity); otherwise max(5 Δt_s, 1 % of the record).
- **samples** (counting statistics, :mod:`hopperflow.analysis.counting`): the complete bins of
  the flow phase; a partial last bin (shorter than 0.999 Δt_s) is not a sample. Each bin holds
  k_i = ΔM_i / m̄ spheres (m̄ = discharged mass / discharged spheres, kg) with variance φ k_i
  (Poisson counting, φ ≥ 1 the measured over-dispersion). Bins holding fewer than
  ``min_spheres_per_bin`` (default 10) spheres on average are merged, and the reason says so.
- **steady**: M(t) is linear within its counting errors (a Kolmogorov–Smirnov test of M(t)
  against the straight line and a score test of a log-quadratic rate, both at p ≥
  ``significance``, default 0.01) over a window that starts in the first half of the flow phase
  and carries at least ``min_plateau_fraction`` (default 50 %) of the discharged mass. The
  window is the one with the most mass.
- **decaying**: otherwise. The Poisson maximum-likelihood fit Q = Q_0 exp(−(t − t_peak)/τ) over
  the flow phase after the peak gives τ ± σ_τ; it is reported (``counting["decay_test"]``) with
  the F-test of the likelihood ratio against a constant rate, and τ is given only when the
  exponential is significantly better (p < ``significance``); otherwise the reason says the
  flow is unsteady and not resolved as a decay.

Steady Q is the window's discharged mass over its duration, (M(t_e) − M(t_s)) / (t_e − t_s);
its uncertainty is the counting error √(φ N_w) m̄ / (t_e − t_s) (N_w spheres in the window), or
the blocking standard error of the bin flow rates when larger
(:func:`hopperflow.analysis.stats.block_average`). The transient peak is the maximum of Q
smoothed over 1 % of the flow phase (at least 3 samples), reported with its time.

One run, one regime: the runner's ``summary.json`` and ``hopperflow analyze`` both call
:func:`classify_discharge` with the scenario's sample interval and clog time, and both write the
parameters it used (``regime_parameters``) next to the regime.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from . import counting
from .stats import block_average, finite_or_none, moving_average


@dataclass
class RegimeResult:
    """Per-run regime analysis. Flow rates in kg/s, times in s since the opening."""

    regime: str
    steady_flow_rate_kg_s: float | None
    steady_flow_rate_err_kg_s: float | None
    peak_flow_rate_kg_s: float | None
    peak_time_s: float | None
    decay_time_s: float | None
    decay_time_err_s: float | None = None
    decay_initial_rate_kg_s: float | None = None
    plateau_start_s: float | None = None
    plateau_end_s: float | None = None
    plateau_fraction: float | None = None
    mean_flow_rate_kg_s: float | None = None
    discharged_mass_kg: float = 0.0
    flow_end_s: float | None = None
    flow_stopped: bool = False
    particles_initial: int | None = None
    particles_left: int | None = None
    reason: str = ""
    counting: dict | None = None  # counting statistics of the record (analysis/counting.py)
    regime_parameters: dict | None = None  # every threshold the classification used (SI units)

    def to_dict(self) -> dict:
        return {k: (finite_or_none(v) if isinstance(v, float) else v) for k, v in asdict(self).items()}

    @property
    def flow_rate_kg_s(self) -> float | None:
        """The flow rate to compare across cases: steady Q when steady, else the mean rate."""
        return self.steady_flow_rate_kg_s if self.regime == "steady" else self.mean_flow_rate_kg_s


def _time_at_mass(t, m, target) -> float:
    """First time the cumulative mass reaches ``target`` (linear interpolation)."""
    i = int(np.searchsorted(m, target, side="left"))
    if i <= 0:
        return float(t[0])
    if i >= len(m):
        return float(t[-1])
    m0, m1 = m[i - 1], m[i]
    f = 0.0 if m1 == m0 else (target - m0) / (m1 - m0)
    return float(t[i - 1] + f * (t[i] - t[i - 1]))


def clog_window_for(sample_interval: float, clog_time: float | None, duration: float) -> float:
    """The no-flow window (s) that marks a stopped flow: max(Δt_s, clog_time − 2 Δt_s) when the
    scenario sets ``protocol.clog_time``, else max(5 Δt_s, 1 % of the record's ``duration``)."""
    if clog_time:
        return max(float(sample_interval), float(clog_time) - 2.0 * float(sample_interval))
    return max(5.0 * float(sample_interval), 0.01 * float(duration))


def classify_discharge(
    timeseries: dict, *, sample_interval: float, clog_time: float | None = None, **overrides
) -> RegimeResult:
    """The one classification of a run, used by the runner (``summary.json``) and by
    ``hopperflow analyze`` (``analysis.json``): :func:`classify_run` on the record
    ``timeseries`` (columns time_s, discharged_mass_kg, particles_in_hopper) with the clog window
    of :func:`clog_window_for` for the scenario's ``output.sample_interval`` (s) and
    ``protocol.clog_time`` (s or None). ``overrides`` are classify_run keywords; the result's
    ``regime_parameters`` records every value used."""
    t = np.asarray(timeseries["time_s"], float)
    if overrides.get("clog_window") is None:
        duration = float(t[-1]) - min(0.0, float(t[0])) if len(t) else 0.0
        overrides["clog_window"] = clog_window_for(sample_interval, clog_time, duration)
    res = classify_run(
        t,
        timeseries["discharged_mass_kg"],
        timeseries["particles_in_hopper"],
        sample_interval=sample_interval,
        **overrides,
    )
    res.regime_parameters = {
        **(res.regime_parameters or {}),
        "clog_time_s": None if clog_time is None else float(clog_time),
    }
    return res


def classify_run(
    time_s,
    discharged_mass_kg,
    particles_in_hopper,
    *,
    sample_interval: float,
    min_plateau_fraction: float = 0.5,
    min_spheres_per_bin: float = 10.0,
    significance: float = 0.01,
    clog_window: float | None = None,
    clog_min_remaining: float = 0.05,
) -> RegimeResult:
    """Classify one discharge (see the module docstring for every definition).

    time_s: (n,) s since the opening; discharged_mass_kg: (n,) cumulative kg;
    particles_in_hopper: (n,) counts; sample_interval: s between rows. Runs should be classified
    through :func:`classify_discharge`, which picks the clog window from the scenario.
    """
    if clog_window is None:
        t = np.asarray(time_s, float)
        clog_window = clog_window_for(sample_interval, None, float(t[-1]) - min(0.0, float(t[0])) if len(t) else 0.0)
    options = RegimeOptions(
        sample_interval=sample_interval,
        min_plateau_fraction=min_plateau_fraction,
        min_spheres_per_bin=min_spheres_per_bin,
        significance=significance,
        clog_window=clog_window,
        clog_min_remaining=clog_min_remaining,
    )
    res = _classify(time_s, discharged_mass_kg, particles_in_hopper, options)
    res.regime_parameters = {
        "sample_interval_s": float(sample_interval),
        "clog_window_s": float(clog_window),
        "clog_min_remaining": float(clog_min_remaining),
        "min_plateau_fraction": float(min_plateau_fraction),
        "min_spheres_per_bin": float(min_spheres_per_bin),
        "significance": float(significance),
    }
    return res


@dataclass(frozen=True)
class RegimeOptions:
    """The thresholds of one classification (see the module docstring): ``sample_interval`` (s
    between rows), ``min_plateau_fraction``, ``min_spheres_per_bin``, ``significance``,
    ``clog_window`` (s) and ``clog_min_remaining`` (fraction of the particles at the opening)."""

    sample_interval: float
    min_plateau_fraction: float
    min_spheres_per_bin: float
    significance: float
    clog_window: float
    clog_min_remaining: float


@dataclass(frozen=True)
class _FlowPhase:
    """The flow phase of a record (s since the opening): its start, its end, the last time mass
    left, whether the flow stopped (no mass for ``clog_window``), and the mean rate between 10 %
    and 90 % of the discharged mass (kg/s; None when that span is empty)."""

    start: float
    end: float
    last_flow: float
    stopped: bool
    mean_rate: float | None


@dataclass(frozen=True)
class _Samples:
    """The counting samples of the flow phase (counting.py): ``nb`` bins of ``width`` s between
    ``edges``, holding ``spheres`` spheres each (of mass ``sphere_mass`` kg), their mid times
    ``mid_times`` and flow rates ``rates`` (kg/s), the dispersion φ, and the notes on how they were
    formed; ``stats`` is the result's ``counting`` dict."""

    sphere_mass: float
    edges: np.ndarray
    spheres: np.ndarray
    mid_times: np.ndarray
    rates: np.ndarray
    width: float
    nb: int
    phi: float
    notes: list
    stats: dict

    @property
    def note(self) -> str:
        return f" ({'; '.join(self.notes)})" if self.notes else ""


def _classify(time_s, discharged_mass_kg, particles_in_hopper, options: RegimeOptions) -> RegimeResult:
    """:func:`classify_run` with its thresholds in ``options``: the record, the flow phase, its
    counting samples and peak, then clogged, steady or decaying, in that order."""
    t, m, npart = _record_from_opening(time_s, discharged_mass_kg, particles_in_hopper)
    n0 = int(npart[0]) if len(npart) else None
    nend = int(npart[-1]) if len(npart) else None
    base: dict[str, Any] = dict(particles_initial=n0, particles_left=nend)
    trivial = _trivial_regime(m, nend, len(t), base)
    if trivial is not None:
        return trivial
    mfin = float(m[-1])
    remaining_enough = nend is not None and n0 and nend >= max(1.0, options.clog_min_remaining * n0)
    dm = np.diff(m)
    phase = _flow_phase(t, m, dm, options)
    samples = _counting_samples(t, dm, mfin, n0, nend, phase, options)
    res = RegimeResult(
        "decaying",
        None,
        None,
        None,
        None,
        None,
        mean_flow_rate_kg_s=phase.mean_rate,
        discharged_mass_kg=mfin,
        flow_end_s=phase.end,
        flow_stopped=bool(phase.stopped),
        counting=samples.stats,
        **base,
    )
    if samples.nb:
        qp = moving_average(samples.rates, max(3, round(0.01 * samples.nb)))
        ip = int(np.argmax(qp))
        res.peak_flow_rate_kg_s, res.peak_time_s = float(qp[ip]), float(samples.mid_times[ip])
    window = _linear_window(samples, mfin, options.significance)
    res.plateau_fraction = window[2]
    if phase.stopped and remaining_enough:
        assert nend is not None and n0  # remaining_enough
        res.regime = "clogged"
        res.reason = (
            f"no discharge for the last {t[-1] - phase.last_flow:.3g} s with {nend} of {n0} "
            f"particles ({100 * nend / n0:.1f} %) left"
        ) + samples.note
        return res
    if window[2] >= options.min_plateau_fraction:
        _judge_steady(res, samples, window, options)
        return res
    _judge_decaying(res, samples, window[2], phase.start, options)
    return res


def _record_from_opening(time_s, discharged_mass_kg, particles_in_hopper):
    """(t, M, N) as float arrays, M made non-decreasing, with the row M(0) = 0 at the opening
    prepended when the record starts after it."""
    t = np.asarray(time_s, float)
    m = np.maximum.accumulate(np.asarray(discharged_mass_kg, float))
    npart = np.asarray(particles_in_hopper, float)
    if len(t) and t[0] > 0:  # M(0) = 0 at the opening
        t = np.concatenate([[0.0], t])
        m = np.concatenate([[0.0], m])
        npart = np.concatenate([[npart[0]], npart])
    return t, m, npart


def _trivial_regime(m, nend, n_rows: int, base: dict) -> RegimeResult | None:
    """The regime of a record too short to classify (fewer than 4 rows) or of one that discharged
    nothing; None for every other record."""
    if n_rows < 4:
        return RegimeResult(
            "decaying" if len(m) and m[-1] > 0 else "clogged",
            None,
            None,
            None,
            None,
            None,
            discharged_mass_kg=float(m[-1]) if len(m) else 0.0,
            reason="too few samples to classify",
            **base,
        )
    if float(m[-1]) <= 0:
        return RegimeResult(
            "clogged" if nend else "decaying",
            None,
            None,
            0.0,
            None,
            None,
            discharged_mass_kg=0.0,
            flow_stopped=True,
            reason="nothing was discharged" if nend else "empty hopper",
            **base,
        )
    return None


def _flow_phase(t, m, dm, options: RegimeOptions) -> _FlowPhase:
    """From the first discharged mass to 98 % of the final mass when the flow stopped, else to the
    end of the record (at least three sample intervals long)."""
    mfin = float(m[-1])
    flowing = np.nonzero(dm > 0)[0]
    t_last = float(t[int(flowing[-1]) + 1])
    stopped = (t[-1] - t_last) >= options.clog_window - 1e-12
    t_start = float(t[int(flowing[0])])
    t_end = _time_at_mass(t, m, 0.98 * mfin) if stopped else float(t[-1])
    t_end = max(t_end, t_start + 3 * options.sample_interval)
    t10, t90 = _time_at_mass(t, m, 0.1 * mfin), _time_at_mass(t, m, 0.9 * mfin)
    mean_rate = 0.8 * mfin / (t90 - t10) if t90 > t10 else None
    return _FlowPhase(t_start, t_end, t_last, bool(stopped), mean_rate)


def _counting_samples(t, dm, mfin: float, n0, nend, phase: _FlowPhase, options: RegimeOptions) -> _Samples:
    """The complete bins of the flow phase in spheres (counting.py), merged until they hold
    ``min_spheres_per_bin`` spheres on average; the notes say what was left out or merged."""
    sample_interval, min_spheres_per_bin = options.sample_interval, options.min_spheres_per_bin
    spheres_out = (n0 - nend) if n0 is not None and nend is not None else 0
    if spheres_out > 0:
        sphere_mass, mass_from = mfin / spheres_out, "discharged mass / discharged spheres"
    else:  # no usable count column: a bin holds at least one sphere (an upper bound on m̄)
        sphere_mass, mass_from = float(np.min(dm[dm > 0])), "smallest positive mass step (no sphere count)"
    notes: list[str] = []
    keep = counting.complete_bins(t, sample_interval)
    if not keep[-1]:
        notes.append(f"the last bin ({t[-1] - t[-2]:.3g} s < Δt_s = {sample_interval:.3g} s) is partial: not a sample")
    tm_all = 0.5 * (t[1:] + t[:-1])
    sel = keep & (tm_all >= phase.start) & (tm_all <= phase.end + 0.5 * sample_interval)
    idx = np.nonzero(sel)[0]
    if len(idx):  # one contiguous run of bins (the flow phase)
        idx = np.arange(idx[0], idx[-1] + 1)
    k_raw = dm[idx] / sphere_mass
    per_bin = float(k_raw.mean()) if len(k_raw) else 0.0
    merge = counting.merge_factor(per_bin, min_spheres_per_bin, len(k_raw))
    nb = len(k_raw) // merge
    if merge > 1:
        notes.append(
            f"the {sample_interval:.3g} s bins held {per_bin:.3g} spheres on average (fewer than "
            f"{min_spheres_per_bin:g}): merged {merge} at a time into {merge * sample_interval:.3g} s bins"
        )
        if per_bin * merge < min_spheres_per_bin:
            notes.append(f"only {nb} bins of {per_bin * merge:.3g} spheres: fewer spheres per bin than asked")
    edges = t[idx[0] : idx[0] + nb * merge + 1 : merge] if nb else np.zeros(0)
    spheres = k_raw[: nb * merge].reshape(nb, merge).sum(axis=1) if nb else np.zeros(0)
    width = merge * sample_interval
    mid_times = 0.5 * (edges[1:] + edges[:-1]) if nb else np.zeros(0)
    rates = spheres * sphere_mass / np.diff(edges) if nb else np.zeros(0)
    phi = counting.dispersion(spheres)
    stats: dict[str, Any] = {
        "sphere_mass_kg": sphere_mass,
        "sphere_mass_from": mass_from,
        "spheres_discharged": mfin / sphere_mass,
        "spheres_per_sample": per_bin,
        "bins_merged": merge,
        "bin_width_s": width,
        "samples": int(nb),
        "dispersion": phi,
        "notes": notes,
    }
    return _Samples(sphere_mass, edges, spheres, mid_times, rates, width, nb, phi, notes, stats)


def _linear_window(samples: _Samples, mfin: float, significance: float) -> tuple[int, int, float, float, float]:
    """The window with the most mass on which M(t) is linear within its errors, starting in the
    first half of the flow phase: (first bin, end bin, its mass fraction, KS p, trend p); recorded
    in the samples' stats as ``linear_window``."""
    p_ks = p_sl = 1.0
    nb, spheres = samples.nb, samples.spheres
    s, e = (
        counting.longest_linear_window(samples.mid_times, spheres, samples.phi, significance, max(1, nb // 2))
        if nb >= 6
        else (0, 0)
    )
    frac = float(spheres[s:e].sum() * samples.sphere_mass / mfin) if e > s else 0.0
    if e > s:
        p_ks, p_sl = counting.linearity_tests(samples.mid_times, spheres, s, e, samples.phi)
        stats = samples.stats
        stats["linear_window"] = {
            "start_s": float(samples.edges[s]),
            "end_s": float(samples.edges[e]),
            "mass_fraction": frac,
        }
        stats["linear_window"].update({"ks_p_value": p_ks, "trend_p_value": p_sl})
    return s, e, frac, p_ks, p_sl


def _judge_steady(res: RegimeResult, samples: _Samples, window, options: RegimeOptions) -> None:
    """Steady: Q is the window's mass over its duration, ± the counting error (or the blocking
    error of the bin rates when larger, from 16 bins on)."""
    s, e, frac, p_ks, p_sl = window
    ts_, te_ = float(samples.edges[s]), float(samples.edges[e])
    n_w = float(samples.spheres[s:e].sum())
    q = n_w * samples.sphere_mass / (te_ - ts_)
    err = math.sqrt(samples.phi * n_w) * samples.sphere_mass / (te_ - ts_)
    if e - s >= 16:  # correlated fluctuations beyond counting noise (Flyvbjerg & Petersen)
        err = max(err, float(block_average(samples.rates[s:e])[1]))
    res.steady_flow_rate_kg_s, res.steady_flow_rate_err_kg_s = q, err
    res.plateau_start_s, res.plateau_end_s = ts_, te_
    res.regime = "steady"
    res.reason = (
        f"M(t) linear within its counting errors from {ts_:.3g} to {te_:.3g} s, "
        f"{100 * frac:.0f} % of the discharged mass (needs {100 * options.min_plateau_fraction:.0f} %; "
        f"KS p = {p_ks:.2g}, trend p = {p_sl:.2g}, α = {options.significance:g})"
    ) + samples.note


def _judge_decaying(res: RegimeResult, samples: _Samples, frac: float, t_start: float, options: RegimeOptions) -> None:
    """Decaying: τ of an exponential fitted after the peak when it is significantly better than a
    constant rate (F-test at ``significance``); otherwise the reason says the flow is unsteady."""
    res.regime = "decaying"
    after = samples.mid_times >= (res.peak_time_s if res.peak_time_s is not None else t_start)
    fit = counting.fit_poisson_exponential(
        samples.mid_times[after] - float(res.peak_time_s or 0.0), samples.spheres[after]
    )
    head = (
        f"M(t) is linear within its errors over at most {100 * frac:.0f} % of the discharged mass "
        f"(needs {100 * options.min_plateau_fraction:.0f} %)"
    )
    if fit is None:
        res.reason = head + "; too few samples after the peak for an exponential fit" + samples.note
        return
    samples.stats["decay_test"] = fit.to_dict()
    test = f"F = {fit.f_statistic:.3g} on (1, {fit.dof}) dof, p = {fit.p_value:.2g}"
    if fit.b < 0 and fit.p_value < options.significance:
        tau = -1.0 / fit.b
        res.decay_time_s, res.decay_time_err_s = tau, fit.b_err / fit.b**2
        res.decay_initial_rate_kg_s = math.exp(fit.a) * samples.sphere_mass / samples.width
        res.reason = (
            head + f"; an exponential decay fits significantly better than a constant rate ({test})" + samples.note
        )
    else:
        res.reason = (
            head + f"; an exponential decay is not significantly better than a constant rate ({test}): "
            "unsteady, not resolved as a decay" + samples.note
        )
