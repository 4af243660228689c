"""Small statistics helpers shared by the analyses (pure functions, no units of their own)."""

from __future__ import annotations

import math

import numpy as np


def block_average(x, min_blocks: int = 8) -> tuple[float, float, int]:
    """Mean of a correlated series and its standard error by blocking.

    Flyvbjerg & Petersen, J. Chem. Phys. 91, 461 (1989): the series is repeatedly halved into
    blocks of doubled length; the standard error of the mean computed from the block means grows
    until the blocks are longer than the correlation time, then plateaus. We return the largest
    estimate over all levels that still have at least ``min_blocks`` blocks (conservative).

    Returns (mean, standard error, block length in samples used).
    """
    x = np.asarray(x, float)
    n = len(x)
    if n == 0:
        return math.nan, math.nan, 0
    mean = float(x.mean())
    if n < 2:
        return mean, math.nan, 1
    best, best_len = float(x.std(ddof=1) / math.sqrt(n)), 1
    blen = 1
    y = x.copy()
    while len(y) // 2 >= min_blocks:
        m = len(y) // 2
        y = 0.5 * (y[: 2 * m : 2] + y[1 : 2 * m : 2])
        blen *= 2
        se = float(y.std(ddof=1) / math.sqrt(len(y)))
        if se > best:
            best, best_len = se, blen
    return mean, best, best_len


def t_quantile(confidence: float, dof: int) -> float:
    """Two-sided Student-t quantile t_{(1+confidence)/2, dof}; inf for dof < 1."""
    from scipy.stats import t

    if dof < 1:
        return math.inf
    return float(t.ppf(0.5 * (1.0 + confidence), dof))


def moving_average(x, w: int) -> np.ndarray:
    """Centred moving average with window ``w`` samples (shrinking at the ends)."""
    x = np.asarray(x, float)
    w = max(1, int(w))
    if w == 1 or len(x) == 0:
        return x.copy()
    c = np.concatenate([[0.0], np.cumsum(x)])
    n = len(x)
    i = np.arange(n)
    lo = np.clip(i - w // 2, 0, n)
    hi = np.clip(i - w // 2 + w, 0, n)
    return (c[hi] - c[lo]) / (hi - lo)


def finite_or_none(x) -> float | None:
    """JSON-friendly float: None for None/NaN/inf."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None
