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
    res = _classify(
        time_s,
        discharged_mass_kg,
        particles_in_hopper,
        sample_interval=sample_interval,
        min_plateau_fraction=min_plateau_fraction,
        min_spheres_per_bin=min_spheres_per_bin,
        significance=significance,
        clog_window=clog_window,
        clog_min_remaining=clog_min_remaining,
    )
    res.regime_parameters = {
        "sample_interval_s": float(sample_interval),
        "clog_window_s": float(clog_window),
        "clog_min_remaining": float(clog_min_remaining),
        "min_plateau_fraction": float(min_plateau_fraction),
        "min_spheres_per_bin": float(min_spheres_per_bin),
        "significance": float(significance),
    }
    return res


def _classify(
    time_s,
    discharged_mass_kg,
    particles_in_hopper,
    *,
    sample_interval,
    min_plateau_fraction,
    min_spheres_per_bin,
    significance,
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
    t10, t90 = _time_at_mass(t, m, 0.1 * mfin), _time_at_mass(t, m, 0.9 * mfin)
    mean_rate = 0.8 * mfin / (t90 - t10) if t90 > t10 else None

    # ---- samples: complete bins of the flow phase, in spheres (counting.py)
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
    sel = keep & (tm_all >= t_start) & (tm_all <= t_end + 0.5 * sample_interval)
    idx = np.nonzero(sel)[0]
    if len(idx):  # one contiguous run of bins (the flow phase)
        idx = np.arange(idx[0], idx[-1] + 1)
    k_raw = dm[idx] / sphere_mass
    per_bin = float(k_raw.mean()) if len(k_raw) else 0.0
    f = counting.merge_factor(per_bin, min_spheres_per_bin, len(k_raw))
    nb = len(k_raw) // f
    if f > 1:
        notes.append(
            f"the {sample_interval:.3g} s bins held {per_bin:.3g} spheres on average (fewer than "
            f"{min_spheres_per_bin:g}): merged {f} at a time into {f * sample_interval:.3g} s bins"
        )
        if per_bin * f < min_spheres_per_bin:
            notes.append(f"only {nb} bins of {per_bin * f:.3g} spheres: fewer spheres per bin than asked")
    edges = t[idx[0] : idx[0] + nb * f + 1 : f] if nb else np.zeros(0)
    k = k_raw[: nb * f].reshape(nb, f).sum(axis=1) if nb else np.zeros(0)
    width = f * sample_interval
    tf = 0.5 * (edges[1:] + edges[:-1]) if nb else np.zeros(0)
    qf = k * sphere_mass / np.diff(edges) if nb else np.zeros(0)
    phi = counting.dispersion(k)
    stats: dict[str, Any] = {
        "sphere_mass_kg": sphere_mass,
        "sphere_mass_from": mass_from,
        "spheres_discharged": mfin / sphere_mass,
        "spheres_per_sample": per_bin,
        "bins_merged": f,
        "bin_width_s": width,
        "samples": int(nb),
        "dispersion": phi,
        "notes": notes,
    }
    res = RegimeResult(
        "decaying",
        None,
        None,
        None,
        None,
        None,
        mean_flow_rate_kg_s=mean_rate,
        discharged_mass_kg=mfin,
        flow_end_s=t_end,
        flow_stopped=bool(stopped),
        counting=stats,
        **base,
    )
    note = f" ({'; '.join(notes)})" if notes else ""
    if nb:
        qp = moving_average(qf, max(3, round(0.01 * nb)))
        ip = int(np.argmax(qp))
        res.peak_flow_rate_kg_s, res.peak_time_s = float(qp[ip]), float(tf[ip])

    # ---- steady: the window with the most mass on which M(t) is linear within its errors
    p_ks = p_sl = 1.0
    s, e = counting.longest_linear_window(tf, k, phi, significance, max(1, nb // 2)) if nb >= 6 else (0, 0)
    frac = float(k[s:e].sum() * sphere_mass / mfin) if e > s else 0.0
    res.plateau_fraction = frac
    if e > s:
        p_ks, p_sl = counting.linearity_tests(tf, k, s, e, phi)
        stats["linear_window"] = {"start_s": float(edges[s]), "end_s": float(edges[e]), "mass_fraction": frac}
        stats["linear_window"].update({"ks_p_value": p_ks, "trend_p_value": p_sl})
    if stopped and remaining_enough:
        res.regime = "clogged"
        assert nend is not None and n0  # remaining_enough
        res.reason = (
            f"no discharge for the last {t[-1] - t_last:.3g} s with {nend} of {n0} "
            f"particles ({100 * nend / n0:.1f} %) left"
        ) + note
        return res
    if frac >= min_plateau_fraction:
        ts_, te_ = float(edges[s]), float(edges[e])
        n_w = float(k[s:e].sum())
        q = n_w * sphere_mass / (te_ - ts_)
        err = math.sqrt(phi * n_w) * sphere_mass / (te_ - ts_)
        if e - s >= 16:  # correlated fluctuations beyond counting noise (Flyvbjerg & Petersen)
            err = max(err, float(block_average(qf[s:e])[1]))
        res.steady_flow_rate_kg_s, res.steady_flow_rate_err_kg_s = q, err
        res.plateau_start_s, res.plateau_end_s = ts_, te_
        res.regime = "steady"
        res.reason = (
            f"M(t) linear within its counting errors from {ts_:.3g} to {te_:.3g} s, "
            f"{100 * frac:.0f} % of the discharged mass (needs {100 * min_plateau_fraction:.0f} %; "
            f"KS p = {p_ks:.2g}, trend p = {p_sl:.2g}, α = {significance:g})"
        ) + note
        return res

    # ---- decaying: an exponential significantly better than a constant rate after the peak
    res.regime = "decaying"
    after = tf >= (res.peak_time_s if res.peak_time_s is not None else t_start)
    fit = counting.fit_poisson_exponential(tf[after] - float(res.peak_time_s or 0.0), k[after])
    head = (
        f"M(t) is linear within its errors over at most {100 * frac:.0f} % of the discharged mass "
        f"(needs {100 * min_plateau_fraction:.0f} %)"
    )
    if fit is None:
        res.reason = head + "; too few samples after the peak for an exponential fit" + note
        return res
    stats["decay_test"] = fit.to_dict()
    test = f"F = {fit.f_statistic:.3g} on (1, {fit.dof}) dof, p = {fit.p_value:.2g}"
    if fit.b < 0 and fit.p_value < significance:
        tau = -1.0 / fit.b
        res.decay_time_s, res.decay_time_err_s = tau, fit.b_err / fit.b**2
        res.decay_initial_rate_kg_s = math.exp(fit.a) * sphere_mass / width
        res.reason = head + f"; an exponential decay fits significantly better than a constant rate ({test})" + note
    else:
        res.reason = (
            head + f"; an exponential decay is not significantly better than a constant rate ({test}): "
            "unsteady, not resolved as a decay" + note
        )
    return res
