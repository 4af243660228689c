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
    """The tables ``hopperflow analyze`` prints (cases, Beverloo fits, criterion, powders)."""
    parts = []
    t = Table(
        "cases",
        ["case", "D/d", "regime", "Q [kg/s]", "+-", "peak", "tau [s]", "h [m]", "Pi_h", "layers", "phi", "Q*"],
        align=["l", "r", "l"] + ["r"] * 9,
    )
    # cohesive cases (docs/physics.md, contact sub-models): the granular Bond number of the median sphere, F_pull-off / (m g)
    bond = any(c.get("bond_number_median") is not None for c in res["cases"])
    if bond:
        t.headers.append("Bo")
        if t.align is not None:
            t.align.append("r")
    for c in res["cases"]:
        t.add(
            c["label"],
            sig(c.get("diameter_ratio")),
            c["regime"],
            sig(c.get("flow_rate_kg_s")),
            sig(c.get("steady_flow_rate_err_kg_s")),
            sig(c.get("peak_flow_rate_kg_s")),
            sig(c.get("decay_time_s")),
            sig(c.get("bed_height_m")),
            sig(c.get("pi_h")),
            sig(c.get("n_layers")),
            sig(c.get("packing_fraction")),
            sig(c.get("q_star")),
            *([sig(c.get("bond_number_median"))] if bond else []),
        )
    t.notes = [f"{m['label']}: {m['status']}" for m in res.get("missing", [])]
    parts.append(t.render(width, wide))
    if lab := lab_table(res["cases"]):  # hall / carney runs: s per 50 g (present/funnel.py)
        parts.append(Table(**lab).render(width, wide))
    if res.get("kind") != "study":
        return "\n".join(parts)
    lines = ["Beverloo fits  Q = C rho sqrt(g) (D - k d)^a"]
    for key, fit in res["beverloo"].items():
        if "error" in fit:
            lines.append(wrap(f"- {key} ({fit.get('density', '')}): {fit['error']}", width))
            continue
        out = "; ".join(f"{e['label']}: {e['reason']}" for e in fit["excluded"]) or "none"
        lines.append(
            wrap(
                f"- {key} ({fit['density']} density, g = {fit['g']:g}): {fit['description']}; "
                f"{fit['n_cases']} cases, {fit.get('dof', 0)} dof, chi2_red = {sig(fit.get('chi2_reduced'))}: "
                f"{fit.get('verdict') or '-'}; excluded: {out}",
                width,
            )
        )
    parts.append("\n".join(lines) + "\n")
    cr = res["criterion"]
    # p_out/p_sat: the outlet pressure over its Janssen saturation (runs recorded with fields)
    sat = any(r.get("outlet_pressure_fraction") is not None for r in cr["rows"])
    ct = Table(
        f"bed-height criterion: {cr['quantity']} > {cr['threshold']:g} -> steady "
        f"({cr['n_agree']}/{cr['n_tested']} agree)",
        ["case", "D/d", "h [m]", "layers", "Pi_h", "Pi_p", "predicted", "observed", "agrees"]
        + (["p_out/p_sat"] if sat else []),
        align=["l"] + ["r"] * 5 + ["l"] * 3 + (["r"] if sat else []),
    )
    for r in cr["rows"]:
        ct.add(
            r["label"],
            sig(r["diameter_ratio"]),
            sig(r["bed_height_m"]),
            sig(r["n_layers"]),
            sig(r["pi_h"]),
            sig(r["pi_p"]),
            str(r["predicted"]),
            str(r["observed"]),
            {True: "yes", False: "NO", None: "-"}[r["agrees"]],
            *([sig(r.get("outlet_pressure_fraction"))] if sat else []),
        )
    if cr.get("summary"):
        ct.notes = [cr["summary"]]
    parts.append(ct.render(width, wide))
    pw = res.get("powders")
    if pw:
        pt = Table(
            "powders: simulated vs measured",
            ["PSD", "seeds", "Q sim [kg/s]", "std", "Q*", "device [g/s]", "measured [g/s]", "std [g/s]"],
        )
        g = lambda x: None if x is None else 1e3 * x  # noqa: E731
        for r in pw["rows"]:
            pt.add(
                r["label"] + (f" ({r['device']})" if r.get("device") else ""),
                str(r["n_seeds"]),
                sig(r["flow_rate_kg_s"]),
                sig(r["flow_rate_std_kg_s"]),
                sig(r["q_star"]),
                sig(g(r["predicted_device_kg_s"])),
                sig(g(r["measured_kg_s"])),
                sig(g(r["measured_std_kg_s"])),
            )
        src = pw.get("measured_file")
        pt.notes = [r["size_correction"] for r in pw["rows"] if r.get("size_correction")]
        if src:
            pt.notes.append(
                f"measured: {src}"
                + (
                    " (hopperflow's shipped example: illustrative, not measurements)"
                    if pw.get("shipped_example")
                    else ""
                )
            )
        parts.append(pt.render(width, wide))
    return "\n".join(parts)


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
