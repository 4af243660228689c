"""Number and duration formatting shared by the tables and the progress lines."""

from __future__ import annotations

import math


def sig(x, digits: int = 3) -> str:
    """``x`` with ``digits`` significant digits, trailing zeros kept (``0.100``, ``53.6``), in
    compact e-notation from 1e3 up and below 1e-4 (``4.00e5``, ``1.00e-6``); Python ints below
    1e5 exactly (``300``, ``16200``); '-' for None / NaN."""
    if x is None or isinstance(x, str):
        return "-" if x is None else x
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int) and abs(x) < 100_000:
        return str(x)
    x = float(x)
    if not math.isfinite(x):
        return "-" if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if x == 0:
        return "0"
    s = f"{x:#.{digits}g}"
    if "e" in s:
        m, e = s.split("e")
        return f"{m.rstrip('.')}e{int(e)}"
    return s.rstrip(".")


def duration(seconds) -> str:
    """A duration with 3 significant digits and a unit: s, min, h, d or yr (``53.6 d``)."""
    if seconds is None or (isinstance(seconds, float) and not math.isfinite(seconds)):
        return "-"
    s = float(seconds)
    for unit, size in (("yr", 365.25 * 86400), ("d", 86400), ("h", 3600), ("min", 60)):
        if s >= size:
            return f"{sig(s / size)} {unit}"
    return f"{sig(s)} s"


def fmt_hms(seconds: float | None) -> str:
    """Wall time as H:MM:SS ('-' when unknown)."""
    if seconds is None or seconds != seconds or seconds < 0 or seconds == float("inf"):
        return "-"
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"
