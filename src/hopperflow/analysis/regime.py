"""Regime of one discharge: steady plateau, exponential decay or clog (SPEC §6, docs/analysis.md).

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
- **steady**: Q, smoothed by a centred moving average over 5 % of the flow phase, stays inside a
  band ±``steady_tolerance`` (default 15 %) of its mean for at least ``min_plateau_fraction``
  (default 30 %) of the flow phase. The plateau is the longest such interval starting in the
  first half of the flow phase. An exponential decay Q ∝ e^(−t/τ) stays in a ±15 % band for only
  ≈ 0.3 τ of its ≈ 3.9 τ flow phase (8 %), so it is never taken for a plateau.
- **decaying**: neither; the time constant τ is fitted to Q_i = Q_0 exp(−(t − t_peak)/τ) over the
  flow phase after the peak (scipy ``curve_fit``, error from its covariance).

Steady Q is the plateau's discharged mass over its duration, (M(t_e) − M(t_s)) / (t_e − t_s);
its uncertainty is the blocking standard error of the bin flow rates on the plateau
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

from .stats import block_average, finite_or_none, moving_average

REGIMES = ("steady", "decaying", "clogged")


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


def _longest_plateau(qs: np.ndarray, tol: float, max_start: int) -> tuple[int, int]:
    """Longest [s, e) with (max − min) ≤ 2 tol · mean over qs[s:e], s < max_start."""
    n = len(qs)
    best = (0, 0)
    step = max(1, n // 200)
    for s in range(0, max(1, max_start), step):
        x = qs[s:]
        run_mean = np.cumsum(x) / np.arange(1, len(x) + 1)
        band = np.maximum.accumulate(x) - np.minimum.accumulate(x)
        bad = np.nonzero((band > 2.0 * tol * run_mean) | (run_mean <= 0))[0]
        length = int(bad[0]) if len(bad) else len(x)
        if length > best[1] - best[0]:
            best = (s, s + length)
        if s + (best[1] - best[0]) >= n:
            break
    return best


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
    steady_tolerance: float = 0.15,
    min_plateau_fraction: float = 0.3,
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
    res = _classify(
        time_s,
        discharged_mass_kg,
        particles_in_hopper,
        sample_interval=sample_interval,
        steady_tolerance=steady_tolerance,
        min_plateau_fraction=min_plateau_fraction,
        clog_window=clog_window,
        clog_min_remaining=clog_min_remaining,
    )
    res.regime_parameters = {
        "sample_interval_s": float(sample_interval),
        "clog_window_s": float(clog_window),
        "clog_min_remaining": float(clog_min_remaining),
        "steady_tolerance": float(steady_tolerance),
        "min_plateau_fraction": float(min_plateau_fraction),
    }
    return res


def _classify(
    time_s,
    discharged_mass_kg,
    particles_in_hopper,
    *,
    sample_interval,
    steady_tolerance,
    min_plateau_fraction,
    clog_window,
    clog_min_remaining,
) -> RegimeResult:
    t = np.asarray(time_s, float)
    m = np.maximum.accumulate(np.asarray(discharged_mass_kg, float))
    npart = np.asarray(particles_in_hopper, float)
    if len(t) and t[0] > 0:  # M(0) = 0 at the opening
        t = np.concatenate([[0.0], t])
        m = np.concatenate([[0.0], m])
        npart = np.concatenate([[npart[0]], npart])
    n0 = int(npart[0]) if len(npart) else None
    nend = int(npart[-1]) if len(npart) else None
    base: dict[str, Any] = dict(particles_initial=n0, particles_left=nend)
    if len(t) < 4:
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
    mfin = float(m[-1])
    remaining_enough = nend is not None and n0 and nend >= max(1.0, clog_min_remaining * n0)
    if mfin <= 0:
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
    dm = np.diff(m)
    last_flow = int(np.nonzero(dm > 0)[0][-1]) + 1
    t_last = float(t[last_flow])
    stopped = (t[-1] - t_last) >= clog_window - 1e-12
    t_start = float(t[int(np.nonzero(dm > 0)[0][0])])
    t_end = _time_at_mass(t, m, 0.98 * mfin) if stopped else float(t[-1])
    t_end = max(t_end, t_start + 3 * sample_interval)

    # bin rates (kg/s) at bin mid-times, restricted to the flow phase
    q = dm / np.diff(t)
    tm = 0.5 * (t[1:] + t[:-1])
    sel = (tm >= t_start) & (tm <= t_end + 0.5 * sample_interval)
    qf, tf = q[sel], tm[sel]
    nf = len(qf)
    t10, t90 = _time_at_mass(t, m, 0.1 * mfin), _time_at_mass(t, m, 0.9 * mfin)
    mean_rate = 0.8 * mfin / (t90 - t10) if t90 > t10 else None

    qp = moving_average(qf, max(3, round(0.01 * nf)))
    ip = int(np.argmax(qp))
    peak, t_peak = float(qp[ip]), float(tf[ip])

    res = RegimeResult(
        "decaying",
        None,
        None,
        peak,
        t_peak,
        None,
        mean_flow_rate_kg_s=mean_rate,
        discharged_mass_kg=mfin,
        flow_end_s=t_end,
        flow_stopped=bool(stopped),
        **base,
    )

    # plateau
    w = max(3, round(0.05 * nf))
    qs = moving_average(qf, w)
    s, e = _longest_plateau(qs, steady_tolerance, max(1, nf // 2)) if nf >= 6 else (0, 0)
    flow_duration = max(t_end - t_start, sample_interval)
    plateau_duration = (e - s) * sample_interval
    frac = plateau_duration / flow_duration
    res.plateau_fraction = frac
    if frac >= min_plateau_fraction and e - s >= 6:
        trim = min(w // 2, (e - s) // 4)
        s2, e2 = s + trim, e - trim
        ts, te = tf[s2] - 0.5 * sample_interval, tf[e2 - 1] + 0.5 * sample_interval
        ms, me = np.interp(ts, t, m), np.interp(te, t, m)
        qsteady = float((me - ms) / (te - ts))
        _, err, _ = block_average(qf[s2:e2])
        res.steady_flow_rate_kg_s, res.steady_flow_rate_err_kg_s = qsteady, float(err)
        res.plateau_start_s, res.plateau_end_s = float(ts), float(te)
    if stopped and remaining_enough:
        res.regime = "clogged"
        assert nend is not None and n0  # remaining_enough
        res.reason = (
            f"no discharge for the last {t[-1] - t_last:.3g} s with {nend} of {n0} "
            f"particles ({100 * nend / n0:.1f} %) left"
        )
        return res
    if res.steady_flow_rate_kg_s is not None:
        res.regime = "steady"
        res.reason = (
            f"plateau within ±{100 * steady_tolerance:.0f} % for {plateau_duration:.3g} s "
            f"= {100 * frac:.0f} % of the flow phase"
        )
        return res
    res.regime = "decaying"
    res.reason = (
        f"longest ±{100 * steady_tolerance:.0f} % plateau covers only {100 * frac:.0f} % of the "
        f"flow phase (needs {100 * min_plateau_fraction:.0f} %)"
    )
    tau, tau_err, q0 = _fit_decay(tf, qf, t_peak, peak, t_end, t_start, mfin, m, t)
    res.decay_time_s, res.decay_time_err_s, res.decay_initial_rate_kg_s = tau, tau_err, q0
    return res


def _fit_decay(tf, qf, t_peak, peak, t_end, t_start, mfin, m, t):
    """Q = Q0 exp(−(t − t_peak)/τ) on the bins after the peak; (τ, σ_τ, Q0)."""
    from scipy.optimize import curve_fit

    sel = tf >= t_peak
    x, y = tf[sel] - t_peak, qf[sel]
    if len(x) < 4 or peak <= 0:
        return None, None, None
    m_after = mfin - float(np.interp(t_peak, t, m))
    tau0 = max(m_after / peak, 1e-6)

    def model(x, q0, tau):
        return q0 * np.exp(-x / tau)

    try:
        p, cov = curve_fit(model, x, y, p0=(peak, tau0), bounds=([0, 1e-9], [np.inf, np.inf]), maxfev=5000)
    except (RuntimeError, ValueError):
        return None, None, None
    err = float(math.sqrt(cov[1, 1])) if np.all(np.isfinite(cov)) else None
    return float(p[1]), err, float(p[0])
