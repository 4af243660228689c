"""The lab-style funnel table: powder, PSD, Hall s/50 g, Carney s/50 g, apparent density.

One row per powder: the cases whose vessel is a funnel (an analysis.json entry with a
``funnel`` key, :mod:`hopperflow.analysis.funnel`) grouped by their label with the device's name
(``hall``, ``carney``) taken out, so that ``32-75um_dry_hall-s1`` and ``32-75um_dry_carney-s2`` share
the row ``32-75um_dry`` (the device's name and a seed suffix ``-s<n>`` are taken out). A flow time is t ± σ (s/50 g) over the cases of that powder and device:
one case gives its own error; several (seeds) give their mean and the standard error of the mean
(the spread between seeds, which includes the counting error). "no flow" is a clogged funnel. The
density column is the simulated settled bed's bulk density φ ρ (g/cm³), the nearest the simulation
has to the lab's apparent density (ASTM B212 fills a 25 cm³ cup through the same funnel; it is not
that measurement).
"""

from __future__ import annotations

import math
import re
from typing import Any

from .fmt import sig

DEVICES = (("hall", "Hall (ASTM B213)"), ("carney", "Carney (ASTM B964)"))
_DEVICE_TOKEN = re.compile(r"(^|[_\-\s.])(hall|carney)(?=$|[_\-\s.])", re.IGNORECASE)


_SEED_TOKEN = re.compile(r"[_\-\s.](s|seed)\d+$")  # a study's seed suffix (``psd-32-75um-s2``, ``-seed2``)


def powder_name(label: str) -> str:
    """The case label without the device's name and the seed suffix (``32-75um_dry_hall-s2`` →
    ``32-75um_dry``): the cases of one powder share it."""
    out = _DEVICE_TOKEN.sub("", _SEED_TOKEN.sub("", label)).strip("_-. ")
    return out or "powder"


def _device(case: dict) -> str | None:
    return next((key for key, name in DEVICES if case.get("funnel") == name), None)


def _mean_err(values: list[tuple[float, float | None]]) -> tuple[float, float | None]:
    if len(values) == 1:
        return values[0]
    ts = [t for t, _ in values]
    m = sum(ts) / len(ts)
    var = sum((t - m) ** 2 for t in ts) / (len(ts) - 1)
    return m, math.sqrt(var / len(ts))


def lab_rows(cases: list[dict]) -> list[dict[str, Any]]:
    """One dict per powder: ``powder``, ``psd``, ``hall`` / ``carney`` ((t, σ) s/50 g, "no flow",
    or None when not run), ``n_hall`` / ``n_carney`` (cases), ``bulk_density_g_cm3``."""
    rows: dict[str, dict[str, Any]] = {}
    times: dict[tuple[str, str], list[tuple[float, float | None]]] = {}
    for c in cases:
        dev = _device(c)
        if dev is None:
            continue
        name = powder_name(str(c.get("label", "")))
        row = rows.setdefault(name, {"powder": name, "psd": None, "hall": None, "carney": None, "_rho": []})
        d = c.get("particle_diameter_m")
        row["psd"] = row["psd"] or c.get("psd_label") or (f"d = {sig(1e6 * d)} um" if d else None)
        row[f"n_{dev}"] = row.get(f"n_{dev}", 0) + 1
        if c.get("bulk_density_kg_m3"):
            row["_rho"].append(1e-3 * float(c["bulk_density_kg_m3"]))
        if c.get("bond_number_median") is not None:
            row["bond_number_median"] = float(c["bond_number_median"])
        t = c.get("flow_time_s_per_50g")
        if t is not None:
            times.setdefault((name, dev), []).append((float(t), c.get("flow_time_s_per_50g_err")))
        elif c.get("regime") == "clogged" and row[dev] is None:
            row[dev] = "no flow"
    for (name, dev), vals in times.items():
        rows[name][dev] = _mean_err(vals)
    out = []
    for row in rows.values():
        rho = row.pop("_rho")
        row["bulk_density_g_cm3"] = sum(rho) / len(rho) if rho else None
        out.append(row)
    return out


def _cell(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, str):
        return v
    t, err = v
    return f"{sig(t)} +- {sig(err)}" if err is not None else sig(t)


NOTE = (
    "Flow time t = 0.050 kg / Q from the steady mass rate Q +- its error (several seeds: their mean "
    "+- the standard error of the mean); 'no flow': the funnel clogged; '-': not run or no steady "
    "rate. Bulk density: the simulated settled bed's phi rho, not ASTM B212's apparent-density cup."
)
HEADERS = ["powder", "PSD", "Hall [s/50 g]", "Carney [s/50 g]", "bulk density [g/cm3]"]


def lab_table(cases: list[dict]) -> dict[str, Any] | None:
    """The lab-style table's title, headers, rows and notes (``present.tables.Table(**...)``), or
    None when no case ran in a funnel. A "Bo" column (the granular Bond number of the median
    sphere, F_pull-off / (m g)) when a case is cohesive; the notes end with :func:`cut_comparisons`."""
    rows = lab_rows(cases)
    if not rows:
        return None
    bond = any(r.get("bond_number_median") is not None for r in rows)
    headers = HEADERS + (["Bo (median)"] if bond else [])
    body = []
    for r in rows:
        line = [r["powder"], r["psd"] or "-", _cell(r["hall"]), _cell(r["carney"]), sig(r["bulk_density_g_cm3"])]
        if bond:
            line.append(sig(r.get("bond_number_median")) if r.get("bond_number_median") is not None else "0 (dry)")
        body.append(line)
    return {
        "title": "funnels: flow time as the lab reports it",
        "headers": headers,
        "rows": body,
        "align": ["l", "l", "r", "r", "r"] + (["r"] if bond else []),
        "notes": [NOTE, *cut_comparisons(rows)],
    }


def _condition(row: dict[str, Any]) -> str:
    """The powder's name without its PSD label (``32-75um_dry`` → ``dry``): the rows of one
    condition differ only by their cut."""
    name, psd = str(row["powder"]), str(row.get("psd") or "")
    out = name.replace(psd, "", 1).strip("_-. ") if psd else name
    return out or "-"


def cut_comparisons(rows: list[dict[str, Any]]) -> list[str]:
    """One sentence per device and condition holding two or more cuts with a flow time: which cut
    flows faster (the shortest t, s/50 g) than the slowest and by how much, with the difference's
    1σ error (σ's added in quadrature) and whether it exceeds 2σ (resolved by these seeds)."""
    out = []
    groups: dict[tuple[str, str], list[tuple[str, float, float | None]]] = {}
    for r in rows:
        for dev, _ in DEVICES:
            v = r.get(dev)
            if isinstance(v, tuple):
                groups.setdefault((dev, _condition(r)), []).append((str(r.get("psd") or r["powder"]), v[0], v[1]))
    for (dev, cond), vals in groups.items():
        if len({psd for psd, _, _ in vals}) < 2:
            continue
        vals.sort(key=lambda v: v[1])
        (fast, t_fast, e_fast), (slow, t_slow, e_slow) = vals[0], vals[-1]
        name = dict(DEVICES)[dev].split(" (")[0]
        diff = t_slow - t_fast
        if e_fast is None or e_slow is None:
            out.append(
                f"{name} funnel, {cond}: {fast} flows faster than {slow} ({sig(t_fast)} vs {sig(t_slow)} s/50 g; "
                f"no error on one of them, so not judged)."
            )
            continue
        err = math.hypot(e_fast, e_slow)
        pct = 100.0 * diff / t_fast
        verdict = "resolved (> 2 sigma)" if diff > 2.0 * err else "NOT resolved by these seeds (< 2 sigma)"
        out.append(
            f"{name} funnel, {cond}: {fast} flows faster than {slow}: {sig(t_fast)} +- {sig(e_fast)} vs "
            f"{sig(t_slow)} +- {sig(e_slow)} s/50 g, {slow} takes {sig(diff)} +- {sig(err)} s/50 g "
            f"({sig(pct)} %) longer: {verdict}."
        )
    return out


def funnel_section(doc, cases: list[dict]) -> None:
    """The report's "Funnels" section (a heading, the lab-style table and its note), nothing
    when no case ran in a funnel. ``doc``: the report's document (``h2``, ``table``, ``p``)."""
    tab = lab_table(cases)
    if tab is None:
        return
    doc.h2("Funnels (flow time as the lab reports it)")
    doc.table([h.replace("+-", "±") for h in tab["headers"]], [[c.replace("+-", "±") for c in r] for r in tab["rows"]])
    for note in tab["notes"]:
        doc.p(note.replace("+-", "±").replace(" sigma", "σ"))
