"""Plain-text tables that read at 80 columns, piped or not.

Numbers carry 3 significant digits (:func:`sig`: ``4.00e5``, ``1.10e6``, ``53.6``, ``0.0123``)
and their unit in the header or the cell (``53.6 d``). A table wider than the page is split
column-wise: the key column(s) are repeated and the columns that do not fit go to a second
(third, ...) table; ``wide=True`` keeps one table. No cell is ever cut.
"""

from __future__ import annotations

import shutil
import sys
import textwrap
from dataclasses import dataclass, field

from .fmt import duration, fmt_hms, sig  # noqa: F401  (re-exported)
from .funnel import lab_table

PAGE = 80


@dataclass
class Table:
    """A title, headers, rows of strings; ``align`` per column ('l' or 'r'); ``keys``: how
    many leading columns are repeated in each part when the table is split."""

    title: str
    headers: list[str]
    rows: list[list[str]] = field(default_factory=list)
    align: list[str] | None = None
    keys: int = 1
    notes: list[str] = field(default_factory=list)

    def add(self, *cells) -> None:
        self.rows.append([str(c) for c in cells])

    def render(self, width: int = PAGE, wide: bool = False) -> str:
        ncol = len(self.headers)
        align = self.align or (["l"] + ["r"] * (ncol - 1))
        w = [max([len(self.headers[j])] + [len(r[j]) for r in self.rows]) for j in range(ncol)]
        gap = 2
        groups: list[list[int]] = []
        if wide:
            groups = [list(range(ncol))]
        else:
            key = list(range(min(self.keys, ncol)))
            base = sum(w[j] for j in key) + gap * len(key)
            cur: list[int] = []
            used = base
            for j in range(len(key), ncol):
                if cur and used + w[j] > width:
                    groups.append(key + cur)
                    cur, used = [], base
                cur.append(j)
                used += w[j] + gap
            groups.append(key + cur)
        out = []
        for gi, cols in enumerate(groups):
            title = self.title + (f" ({gi + 1}/{len(groups)})" if len(groups) > 1 else "")
            out += textwrap.wrap(title, width) if not wide else [title]

            def line(cells, cols=cols):
                return "  ".join(
                    c.ljust(w[j]) if align[j] == "l" else c.rjust(w[j]) for j, c in zip(cols, cells)
                ).rstrip()

            head = line([self.headers[j] for j in cols])
            out.append(head)
            out.append("-" * len(head))
            for r in self.rows:
                out.append(line([r[j] for j in cols]))
            out.append("")
        for n in self.notes:
            out += textwrap.wrap(n, width, subsequent_indent="  ") if not wide else [n]
        if self.notes:
            out.append("")
        return "\n".join(out)


def page_width() -> int:
    """80 columns, or the terminal's width when stdout is a wider terminal."""
    if sys.stdout.isatty():
        return max(PAGE, shutil.get_terminal_size((PAGE, 24)).columns)
    return PAGE


def wrap(text: str, width: int = PAGE) -> str:
    return "\n".join(textwrap.wrap(text, width, subsequent_indent="  "))


# --------------------------------------------------------------------------- study --dry-run


def dry_run_text(data: dict, width: int = PAGE, wide: bool = False) -> str:
    ENGINES = tuple(data["throughput_particle_steps_per_s"])  # the engines the study priced
    t = Table(
        f"study {data['study']}: {len(data['cases'])} cases (dry run, nothing is run)",
        ["case", "D/d", "d [m]", "N", "N fit", "dt [s]", "steps", "p-steps", *(f"{e} wall" for e in ENGINES)],
    )
    for r in data["cases"]:
        t.add(
            r["case"],
            sig(r["diameter_ratio"]),
            sig(r["particle_diameter_m"]),
            sig(r["particles_requested"]),
            sig(r["particles_estimate"]),
            sig(r["timestep_s"]),
            sig(r["steps"]),
            sig(r["particle_steps"]),
            *(duration(r["wall_time_s"][e]) for e in ENGINES),
        )
    tot = data["total"]
    t.add(
        "total", "", "", "", "", "", "", sig(tot["particle_steps"]), *(duration(tot["wall_time_s"][e]) for e in ENGINES)
    )
    ps, auto = tot["particle_steps"], data["particle_steps_with_auto_timestep"]
    t.notes = [
        "N = spheres requested; N fit = min(N, spheres that fit at phi = 0.6 in the hopper); "
        "p-steps = N x (fill_time + run_time) / dt (runs that empty or clog stop early).",
        f"engine chosen: {data['engine']}; with --jobs {data['jobs']} the cases share the machine's cores, "
        "so parallel jobs do not shorten the total for a CPU-bound engine on one machine.",
        f"lammps wall time is for engine.ranks = {data['lammps_ranks']}; it scales ~1/ranks (256 ranks: "
        f"{duration(tot['wall_time_s']['lammps'] * data['lammps_ranks'] / 256)} if scaling were perfect).",
    ]
    ext = tot.get("fill_extension_particle_steps", 0.0)
    if ext > 0 and ps > 0:
        t.notes.append(
            f"a fill that has not settled by fill_time goes on up to protocol.max_fill_time: at most "
            f"{sig(ext)} more particle-steps (+{100 * ext / ps:.0f} %; native "
            f"+{duration(ext / data['throughput_particle_steps_per_s']['native'])})."
        )
    for e in ENGINES:
        t.notes.append(
            f"throughput {e}: {sig(data['throughput_particle_steps_per_s'][e])} particle-steps/s "
            f"({data['throughput_source'][e]})"
        )
    if auto < 0.99 * ps:
        t.notes.append(
            f"with protocol.timestep = 'auto' the same study needs {sig(auto)} particle-steps "
            f"({ps / auto:.0f}x fewer; native ~ "
            f"{duration(auto / data['throughput_particle_steps_per_s']['native'])})."
        )
    return t.render(width, wide)


# --------------------------------------------------------------------------- analyze


def analysis_text(res: dict, width: int = PAGE, wide: bool = False) -> str:
    """The tables ``hopperflow analyze`` prints (cases, Beverloo fits, criterion, powders); a run's
    analysis has the case table only."""
    parts = [_cases_text(res, width, wide)]
    if lab := lab_table(res["cases"]):  # hall / carney runs: s per 50 g (present/funnel.py)
        parts.append(Table(**lab).render(width, wide))
    if res.get("kind") != "study":
        return "\n".join(parts)
    parts.append(_beverloo_text(res["beverloo"], width))
    parts.append(_criterion_text(res["criterion"], width, wide))
    powders = res.get("powders")
    if powders:
        parts.append(_powders_text(powders, width, wide))
    return "\n".join(parts)


def _cases_text(res: dict, width: int, wide: bool) -> str:
    """One row per analysed case (with the Bond number when a case is cohesive), the cases that
    did not finish as notes."""
    table = Table(
        "cases",
        ["case", "D/d", "regime", "Q [kg/s]", "+-", "peak", "tau [s]", "h [m]", "Pi_h", "layers", "phi", "Q*"],
        align=["l", "r", "l"] + ["r"] * 9,
    )
    # cohesive cases (docs/physics.md, contact sub-models): the granular Bond number of the median sphere, F_pull-off / (m g)
    bond = any(c.get("bond_number_median") is not None for c in res["cases"])
    if bond:
        table.headers.append("Bo")
        if table.align is not None:
            table.align.append("r")
    for case in res["cases"]:
        table.add(
            case["label"],
            sig(case.get("diameter_ratio")),
            case["regime"],
            sig(case.get("flow_rate_kg_s")),
            sig(case.get("steady_flow_rate_err_kg_s")),
            sig(case.get("peak_flow_rate_kg_s")),
            sig(case.get("decay_time_s")),
            sig(case.get("bed_height_m")),
            sig(case.get("pi_h")),
            sig(case.get("n_layers")),
            sig(case.get("packing_fraction")),
            sig(case.get("q_star")),
            *([sig(case.get("bond_number_median"))] if bond else []),
        )
    table.notes = [f"{m['label']}: {m['status']}" for m in res.get("missing", [])]
    return table.render(width, wide)


def _beverloo_text(beverloo: dict, width: int) -> str:
    """One wrapped line per Beverloo fit: its parameters, χ²_red and verdict, the cases left out."""
    lines = ["Beverloo fits  Q = C rho sqrt(g) (D - k d)^a"]
    for key, fit in beverloo.items():
        if "error" in fit:
            lines.append(wrap(f"- {key} ({fit.get('density', '')}): {fit['error']}", width))
            continue
        excluded = "; ".join(f"{e['label']}: {e['reason']}" for e in fit["excluded"]) or "none"
        lines.append(
            wrap(
                f"- {key} ({fit['density']} density, g = {fit['g']:g}): {fit['description']}; "
                f"{fit['n_cases']} cases, {fit.get('dof', 0)} dof, chi2_red = {sig(fit.get('chi2_reduced'))}: "
                f"{fit.get('verdict') or '-'}; excluded: {excluded}",
                width,
            )
        )
    return "\n".join(lines) + "\n"


def _criterion_text(criterion: dict, width: int, wide: bool) -> str:
    """The bed-height criterion per case: predicted against observed (p_out/p_sat when recorded)."""
    # p_out/p_sat: the outlet pressure over its Janssen saturation (runs recorded with fields)
    sat = any(r.get("outlet_pressure_fraction") is not None for r in criterion["rows"])
    table = Table(
        f"bed-height criterion: {criterion['quantity']} > {criterion['threshold']:g} -> steady "
        f"({criterion['n_agree']}/{criterion['n_tested']} agree)",
        ["case", "D/d", "h [m]", "layers", "Pi_h", "Pi_p", "predicted", "observed", "agrees"]
        + (["p_out/p_sat"] if sat else []),
        align=["l"] + ["r"] * 5 + ["l"] * 3 + (["r"] if sat else []),
    )
    for row in criterion["rows"]:
        table.add(
            row["label"],
            sig(row["diameter_ratio"]),
            sig(row["bed_height_m"]),
            sig(row["n_layers"]),
            sig(row["pi_h"]),
            sig(row["pi_p"]),
            str(row["predicted"]),
            str(row["observed"]),
            {True: "yes", False: "NO", None: "-"}[row["agrees"]],
            *([sig(row.get("outlet_pressure_fraction"))] if sat else []),
        )
    if criterion.get("summary"):
        table.notes = [criterion["summary"]]
    return table.render(width, wide)


def _powders_text(powders: dict, width: int, wide: bool) -> str:
    """The powders: simulated against measured flow rates (g/s on the device), the size corrections
    and the measured file as notes."""
    table = Table(
        "powders: simulated vs measured",
        ["PSD", "seeds", "Q sim [kg/s]", "std", "Q*", "device [g/s]", "measured [g/s]", "std [g/s]"],
    )

    def grams(kg):
        return None if kg is None else 1e3 * kg

    for row in powders["rows"]:
        table.add(
            row["label"] + (f" ({row['device']})" if row.get("device") else ""),
            str(row["n_seeds"]),
            sig(row["flow_rate_kg_s"]),
            sig(row["flow_rate_std_kg_s"]),
            sig(row["q_star"]),
            sig(grams(row["predicted_device_kg_s"])),
            sig(grams(row["measured_kg_s"])),
            sig(grams(row["measured_std_kg_s"])),
        )
    measured_file = powders.get("measured_file")
    table.notes = [row["size_correction"] for row in powders["rows"] if row.get("size_correction")]
    if measured_file:
        table.notes.append(
            f"measured: {measured_file}"
            + (
                " (hopperflow's shipped example: illustrative, not measurements)"
                if powders.get("shipped_example")
                else ""
            )
        )
    return table.render(width, wide)


# --------------------------------------------------------------------------- status


def status_text(st: dict, width: int = PAGE, wide: bool = False) -> str:
    """``hopperflow status``: one run (key: value lines) or a study (one row per case)."""

    def run_lines(s: dict) -> list[str]:
        out = [
            wrap(
                f"{s['dir']}: {s['state']}"
                + (f" (pid {s['pid']})" if s["state"] == "running" and s.get("pid") else ""),
                width,
            )
        ]
        if s.get("phase"):
            total = (
                f" (run: {sig(s['total_time_s'])} of {sig(s['total_end_s'])} s simulated)"
                if s.get("total_end_s") is not None
                else ""
            )
            out.append(
                f"  phase {s.get('stage') or s['phase']}: t = {sig(s.get('time_s'))} / {sig(s.get('end_s'))} s{total}"
            )
        for label, key, unit in (
            ("particles left", "particles_left", ""),
            ("discharged", "discharged_mass_kg", " kg"),
            ("current Q", "flow_rate_kg_s", " kg/s"),
            ("speed", "particle_steps_per_s", " particle-steps/s"),
            ("regime", "regime", ""),
            ("steady Q", "steady_flow_rate_kg_s", " kg/s"),
        ):
            if s.get(key) is not None:
                out.append(f"  {label}: {sig(s[key])}{unit}")
        if s.get("wall_s") is not None or (s["state"] == "running" and s.get("eta_s") is not None):
            out.append(
                f"  wall time: {fmt_hms(s.get('wall_s'))}"
                + (f", ETA {fmt_hms(s.get('eta_s'))}" if s["state"] == "running" else "")
            )
        if s.get("updated"):
            out.append(f"  last update: {s['updated']}")
        if s.get("message"):
            out.append(wrap(f"  {s['message']}", width))
        return out

    if "cases" not in st:
        return "\n".join(run_lines(st))
    counts = ", ".join(f"{n} {k}" for k, n in sorted(st["counts"].items()))
    head = [wrap(f"{st['dir']}: study {st['state']} ({counts}; {st['cases_total']} cases)", width)]
    if st.get("message"):
        head.append(wrap(f"  {st['message']}", width))
    if st.get("state") == "running" and st.get("running"):
        head.append(f"  running {st['running']}; wall {fmt_hms(st.get('wall_s'))}, ETA {fmt_hms(st.get('eta_s'))}")
    t = Table(
        "cases",
        ["case", "state", "phase", "t [s]", "T [s]", "left", "Q [kg/s]", "wall"],
        align=["l", "l", "l"] + ["r"] * 5,
    )
    for c in st["cases"]:
        t.add(
            c["name"],
            c["state"],
            c.get("phase") or "-",
            sig(c.get("time_s")),
            sig(c.get("end_s")),
            sig(c.get("particles_left")),
            sig(c.get("steady_flow_rate_kg_s") if c["state"] == "finished" else c.get("flow_rate_kg_s")),
            fmt_hms(c.get("wall_s")),
        )
    return "\n".join(head) + "\n" + t.render(width, wide)
