"""The study report: the paper's figures regenerated from a study, plus a table of every case.

``write_report(study_dir)`` analyses the study (:class:`hopperflow.analysis.runs.StudyAnalysis`),
draws the figures (:mod:`hopperflow.present.plots`) into ``report_files/`` and writes

- ``report.md``  — Markdown, figures as PNG files beside it;
- ``report.html`` — one self-contained file, the same PNGs embedded as base64.

Figures: hopper snapshot (bed section of a case, wall profile, R_max, R_min, D), PSD histograms,
Q(t) for D/d = 10 and 20, Q vs d with the Beverloo curve, h vs D/d with the Π_h threshold, and
simulated vs measured flow rates. A single run directory gets the snapshot, Q(t) and its table.
"""

from __future__ import annotations

import base64
import html
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..analysis.runs import (
    AnalysisError,
    StudyAnalysis,
    analyze_run,
    finished_cases,
    is_run_dir,
    is_study_dir,
    read_timeseries,
    write_json,
)
from .funnel import funnel_section
from .psd_figure import psd_section


def _hopper_of(run_dir: Path):
    from ..analysis.runs import read_scenario_toml
    from ..model.scenario import from_dict

    return from_dict(read_scenario_toml(run_dir), str(run_dir / "scenario.toml"))


def _fmt(x, f=".4g"):
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return format(x, f)
    return str(x)


CASE_COLUMNS = [
    ("case", "label", None),
    ("D/d", "diameter_ratio", ".3g"),
    ("d (m)", "particle_diameter_m", ".4g"),
    ("N inserted", "particles_inserted", None),
    ("bed", "fill_problem", "bed"),
    ("φ", "packing_fraction", ".3f"),
    ("h (m)", "bed_height_m", ".3g"),
    ("N_layers", "n_layers", ".3g"),
    ("Π_h", "pi_h", ".3g"),
    ("Π_p", "pi_p", ".3g"),
    ("regime", "regime", None),
    ("Q (kg/s)", "flow_rate_kg_s", ".4g"),
    ("±σ (kg/s)", "steady_flow_rate_err_kg_s", ".2g"),
    ("peak (kg/s)", "peak_flow_rate_kg_s", ".4g"),
    ("τ (s)", "decay_time_s", ".3g"),
    ("Q*", "q_star", ".3g"),
    ("seed", "seed", None),
    ("wall (s)", "wall_time_s", ".3g"),
]


class _Doc:
    """Builds the Markdown and the HTML side by side."""

    def __init__(self, title: str, fig_dir: Path, md_base: Path):
        self.md: list[str] = [f"# {title}", ""]
        self.html: list[str] = [f"<h1>{html.escape(title)}</h1>"]
        self.fig_dir, self.md_base = fig_dir, md_base

    def h2(self, text):
        self.md += [f"## {text}", ""]
        self.html.append(f"<h2>{html.escape(text)}</h2>")

    def p(self, text):
        self.md += [text, ""]
        self.html.append(f"<p>{html.escape(text)}</p>")

    def figure(self, path: Path, caption: str):
        rel = path.relative_to(self.md_base).as_posix()
        self.md += [f"![{caption}]({rel})", "", f"*{caption}*", ""]
        b64 = base64.b64encode(path.read_bytes()).decode()
        mime = "image/gif" if path.suffix == ".gif" else "image/png"
        self.html.append(
            f'<figure><img src="data:{mime};base64,{b64}" alt="{html.escape(caption)}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>"
        )

    def table(self, header: list[str], rows: list[list[str]]):
        self.md.append("| " + " | ".join(header) + " |")
        self.md.append("|" + "|".join("---" for _ in header) + "|")
        for r in rows:
            self.md.append("| " + " | ".join(r) + " |")
        self.md.append("")
        h = "".join(f"<th>{html.escape(x)}</th>" for x in header)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(x)}</td>" for x in r) + "</tr>" for r in rows)
        self.html.append(f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>")

    def write(self, md_path: Path, html_path: Path, title: str):
        md_path.write_text("\n".join(self.md) + "\n")
        css = (
            "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
            "table{border-collapse:collapse;font-size:12px;margin:1em 0}"
            "td,th{border:1px solid #bbb;padding:3px 6px;text-align:right}"
            "th{background:#eee}img{max-width:100%}figcaption{font-style:italic;color:#444}"
        )
        html_path.write_text(
            f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{css}</style></head><body>{''.join(self.html)}</body></html>\n"
        )


def _bed_flag(problem, hopper_full=False) -> str:
    """The case table's bed column: "ok" ("ok (hopper full)" when fewer spheres than requested
    fitted), or why the bed is not the requested, settled one (such a case is left out of the
    fits and the powder predictions)."""
    if problem:
        return f"NOT USED: {problem}"
    return "ok (hopper full)" if hopper_full else "ok"


def _fields_section(doc, run_dir: Path, fig_dir: Path, label: str | None = None) -> None:
    """Inside the flow (docs/fields.md): the field figures of a run recorded with ``[output] fields``
    (:func:`hopperflow.present.plot_fields.plot_run_fields`), drawn into ``fig_dir``; nothing without."""
    if not (Path(run_dir) / "fields").is_dir():
        return
    from .plot_fields import caption, plot_run_fields

    try:
        figs = plot_run_fields(run_dir, out=fig_dir)
    except (OSError, ValueError, KeyError) as err:  # a figure must never stop the report
        doc.p(f"Inside the flow{f' ({label})' if label else ''}: no figures ({err}).")
        return
    if figs:
        doc.h2(f"Inside the flow{f': {label}' if label else ''}")
        for f in figs:
            doc.figure(f, caption(f))


def _case_table(doc: _Doc, cases: list[dict]):
    def cell(rec, key, f):
        if f == "bed":
            return _bed_flag(rec.get(key), rec.get("hopper_full"))
        return _fmt(rec.get(key), f) if f else _fmt(rec.get(key))

    doc.table([c[0] for c in CASE_COLUMNS], [[cell(rec, key, f) for _, key, f in CASE_COLUMNS] for rec in cases])


def _snapshot(doc: _Doc, rec: dict, fig_dir: Path):
    from ..io.particles import load_bed
    from .plots import plot_hopper_snapshot

    run_dir = Path(rec["run_dir"])
    if not (run_dir / "bed.npz").is_file():
        return
    bed = load_bed(run_dir / "bed.npz")
    s = _hopper_of(run_dir)
    path = plot_hopper_snapshot(
        bed.positions,
        bed.diameters,
        s.hopper,
        fig_dir / "snapshot.png",
        title=f"{rec['label']}: settled bed at the opening (section |y| < d)",
    )
    doc.figure(
        path,
        f"Hopper snapshot of case {rec['label']} ({len(bed)} spheres): the bed at the opening, "
        "a section through the axis, with R_max, R_min and D.",
    )


def _movie(doc: _Doc, rec: dict, target: float, fig_dir: Path) -> None:
    """A short GIF (at most 24 frames) of a case's discharge, from its snapshots (hopperflow.present.movie)."""
    from .movie import MovieError, make_movie, snapshot_frames

    run_dir = Path(rec["run_dir"])
    if not snapshot_frames(run_dir):
        doc.p(
            f"No movie of D/d = {target:g}: case {rec['label']} has no snapshots "
            "(set output.snapshot_interval in the study to get one)."
        )
        return
    try:
        path = make_movie(run_dir, fig_dir / f"movie_Dd{target:g}.gif", max_frames=24, dpi=60, width_in=3.2)
    except (MovieError, OSError, ValueError) as err:
        doc.p(f"No movie of D/d = {target:g}: {err}")
        return
    doc.figure(
        path,
        f"Discharge of D/d = {target:g} (case {rec['label']}): axial section |y| < d, spheres "
        "coloured by speed, with the simulated time and the current Q on each frame.",
    )


def _pick_ratio(cases, target):
    series = [c for c in cases if not c["polydisperse"] and c.get("diameter_ratio")]
    exact = [c for c in series if abs(c["diameter_ratio"] - target) < 1e-9]
    return exact[0] if exact else None


class ReportPaths(tuple):
    """(report.html, report.md), plus ``analysis``: one sentence saying which analysis the report
    shows (read from the study's analysis.json, or run by the report and written where)."""

    analysis: str

    def __new__(cls, html_path: Path, md_path: Path, analysis: str = ""):
        obj = super().__new__(cls, (html_path, md_path))
        obj.analysis = analysis
        return obj


def _fmt_options(opts: dict) -> str:
    keys = ("g", "k", "a", "criterion", "threshold", "measured")
    return ", ".join(f"{k} = {opts.get(k)!s}" for k in keys if k in opts) or "defaults"


def study_analysis(path: Path, out_dir: Path, measured=None) -> tuple[dict, str]:
    """The analysis a study report shows, and a sentence saying where it came from.

    ``hopperflow analyze`` may have written ``path/analysis.json`` with chosen options (g, k, a,
    threshold, measured); the report never overwrites it. It reads that file when it covers the
    cases finished now and ``measured`` (the report's --measured) does not ask for another one;
    otherwise it analyses the study again — with the options recorded in that file when there is
    one, else the defaults — and writes the result to ``out_dir/report_analysis.json``.
    """
    manifest = json.loads((path / "manifest.json").read_text())
    written = path / "analysis.json"
    opts: dict = {}
    why = f"no {written.name} in {path}"
    if written.is_file():
        data = json.loads(written.read_text())
        opts = dict(data.get("options") or {})
        recorded = [c["label"] for c in data.get("cases", [])]
        if data.get("kind") != "study":
            why, opts = f"{written} is not a study analysis", {}
        elif sorted(recorded) != sorted(finished_cases(path, manifest)):
            why = f"{written} does not cover the cases finished now ({len(recorded)} analysed)"
        elif measured is not None and str(measured) != opts.get("measured"):
            why = f"--measured {measured} differs from the one in {written}"
        else:
            return data, f"Analysis read from {written} (written by hopperflow analyze; {_fmt_options(opts)})."
    opts = {k: v for k, v in opts.items() if k in ("measured", "g", "k", "a", "criterion", "threshold", "confidence")}
    if measured is not None:
        opts["measured"] = measured
    an = StudyAnalysis(path, **opts).run()
    data = an.analysis().to_dict()
    own = out_dir / "report_analysis.json"
    own.parent.mkdir(parents=True, exist_ok=True)
    write_json(own, data)
    data = json.loads(own.read_text())  # the same JSON-safe values as a file read back
    kept = f"; {written} left unchanged" if written.is_file() else ""
    return data, (f"Analysis run by the report ({why}; {_fmt_options(an.options)}) and written to {own}{kept}.")


@dataclass(frozen=True)
class _StudyView:
    """What the study report's sections read: the study's analysis (analysis.json form), its
    manifest, and where the figures go."""

    name: str
    manifest: dict
    cases: list[dict]
    missing: list[dict]
    beverloo: dict
    criterion: dict
    powders: dict | None
    fig_dir: Path

    @property
    def series(self) -> list[dict]:
        """The monodisperse cases (the D/d series)."""
        return [c for c in self.cases if not c["polydisperse"]]

    @property
    def c_fit(self) -> dict:
        """The Beverloo fit of C alone, particle density (empty when not fitted)."""
        return self.beverloo.get("C_particle", {})


def write_report(path: str | Path, *, out_dir: str | Path | None = None, measured=None) -> ReportPaths:
    """Write report.html and report.md for a study (or run) directory; returns their paths (and,
    as ``.analysis``, which analysis the report shows: see :func:`study_analysis`).

    The study report is written section by section, in this order: the source of the analysis and
    the finished cases (:func:`_overview_section`), the findings (:func:`_findings_section`), the
    figures (:func:`_figures_section`), the case table, the Beverloo fits, the bed-height criterion
    and the powders (:func:`_tables_section`). A new section is one more call here."""
    path = Path(path)
    out_dir = Path(out_dir) if out_dir else path
    fig_dir = out_dir / "report_files"
    fig_dir.mkdir(parents=True, exist_ok=True)
    md_path, html_path = out_dir / "report.md", out_dir / "report.html"
    if is_run_dir(path) and not is_study_dir(path):
        return _write_run_report(path, out_dir, fig_dir, md_path, html_path)
    if not is_study_dir(path):
        raise AnalysisError(f"{path}: neither a study directory (manifest.json) nor a run directory")
    study, source = _study_view(path, out_dir, fig_dir, measured)
    doc = _Doc(f"hopperflow study {study.name}", fig_dir, out_dir)
    _overview_section(doc, study, source)
    _findings_section(doc, study)
    _figures_section(doc, study)
    _tables_section(doc, study)
    doc.write(md_path, html_path, f"hopperflow study {study.name}")
    return ReportPaths(html_path, md_path, source)


def _write_run_report(path: Path, out_dir: Path, fig_dir: Path, md_path: Path, html_path: Path) -> ReportPaths:
    """The report of a single run directory: its snapshot, Q(t), its case table and its fields."""
    from . import plots

    rec = analyze_run(path).to_dict()  # the report reads cases in their analysis.json form
    doc = _Doc(f"hopperflow run {path.name}", fig_dir, out_dir)
    _snapshot(doc, rec, fig_dir)
    ts = read_timeseries(path / "timeseries.csv")
    figure = plots.plot_flow_rate_cases(
        [
            {
                "label": rec["label"],
                "time_s": ts["time_s"],
                "discharged_mass_kg": ts["discharged_mass_kg"],
                "rec": rec,
            }
        ],
        fig_dir / "flow_rate_cases.png",
    )
    doc.figure(figure, f"Flow rate Q(t) of {rec['label']}: {rec['regime']} ({rec['reason']}).")
    doc.h2("Case")
    _case_table(doc, [rec])
    funnel_section(doc, [rec])
    psd_section(doc, path, fig_dir)  # the inserted PSD against the target (present/psd_figure.py)
    _fields_section(doc, path, fig_dir / "fields")
    doc.write(md_path, html_path, path.name)
    if out_dir == path:
        from ..io.rundir import note_files

        note_files(path, ["report_files", "report.md", "report.html"])
    return ReportPaths(html_path, md_path, "Analysis of the run recomputed by the report (not written).")


def _study_view(path: Path, out_dir: Path, fig_dir: Path, measured) -> tuple[_StudyView, str]:
    """The study's analysis (:func:`study_analysis`) and manifest as the sections read them, and the
    sentence saying where the analysis came from."""
    data, source = study_analysis(path, out_dir, measured)
    manifest = json.loads((path / "manifest.json").read_text())
    study = _StudyView(
        name=manifest.get("name", path.name),
        manifest=manifest,
        cases=data["cases"],
        missing=data.get("missing", []),
        beverloo=data.get("beverloo", {}),
        criterion=data.get("criterion", {}),
        powders=data.get("powders"),
        fig_dir=fig_dir,
    )
    return study, source


def _overview_section(doc: _Doc, study: _StudyView, source: str) -> None:
    """Where the analysis came from, and how many cases finished (naming those that did not)."""
    doc.p(source)
    doc.p(
        f"{len(study.cases)} of {len(study.manifest['cases'])} cases finished"
        + (
            f"; not finished: {', '.join(m['label'] + ' (' + m['status'] + ')' for m in study.missing)}"
            if study.missing
            else ""
        )
        + ". Units SI; Q is the steady flow rate for steady cases and the mean discharge rate between 10 % and "
        "90 % of the discharged mass otherwise."
    )


def _findings_section(doc: _Doc, study: _StudyView) -> None:
    """The conclusions, in the paper's order: the regime of D/d = 10 and 20, the Beverloo fit (and
    C with the paper's convention), the bed-height criterion."""
    doc.h2("Findings")
    lines = []
    for target in (10, 20):
        case = _pick_ratio(study.cases, target)
        if case:
            extra = (
                f", Q = {case['flow_rate_kg_s']:.4g} ± {case['steady_flow_rate_err_kg_s'] or 0:.2g} kg/s"
                if case["regime"] == "steady"
                else (f", τ = {case['decay_time_s']:.3g} s" if case.get("decay_time_s") else "")
            )
            lines.append(f"D/d = {target}: {case['regime']}{extra} (Π_h = {_fmt(case.get('pi_h'), '.3g')}).")
    c_fit = study.c_fit
    if "params" in c_fit:
        lines.append(
            f"Beverloo fit over {c_fit['n_cases']} steady case(s), particle density, g = {c_fit['g']:g}: "
            f"{c_fit['description']}; {c_fit.get('verdict') or 'not judged'}."
            + (
                " Left out: " + "; ".join(f"{e['label']}: {e['reason']}" for e in c_fit["excluded"]) + "."
                if c_fit.get("excluded")
                else ""
            )
        )
    elif c_fit:
        lines.append(f"Beverloo fit: {c_fit.get('error')}")
    paper_fit = study.beverloo.get("C_particle_g9.8", {})
    if "params" in paper_fit:
        lines.append(
            f"With the paper's convention (g = 9.8 m/s², a = 2.5): C = {paper_fit['params']['C']['value']:.3g} "
            "(paper: 0.56)."
        )
    criterion = study.criterion
    if criterion.get("rows") or criterion.get("excluded"):
        lines.append(
            f"Bed-height criterion {criterion['quantity']} > {criterion['threshold']:g}: "
            + (criterion.get("summary") or f"{criterion['n_agree']} of {criterion['n_tested']} judged cases agree")
            + "."
        )
    for line in lines:
        doc.p(line)
    funnel_section(doc, study.cases)


def _figures_section(doc: _Doc, study: _StudyView) -> None:
    """The paper's figures, in its order, then the field figures of the runs that recorded them."""
    doc.h2("Figures")
    _snapshot_figure(doc, study)
    _psd_figure(doc, study)
    _flow_rate_figure(doc, study)
    for target in (10, 20):  # a short movie of each, next to its Q(t), when the case has snapshots
        case = _pick_ratio(study.cases, target)
        if case:
            _movie(doc, case, target, study.fig_dir)
    _beverloo_figure(doc, study)
    _bed_height_figure(doc, study)
    _powders_figure(doc, study)
    for case in study.cases:  # runs recorded with [output] fields (docs/fields.md)
        _fields_section(doc, Path(case["run_dir"]), study.fig_dir / "fields" / str(case["label"]), case["label"])


def _snapshot_figure(doc: _Doc, study: _StudyView) -> None:
    """The hopper snapshot of D/d = 10 (else the first monodisperse case, else the first case)."""
    series, cases = study.series, study.cases
    snap_case = _pick_ratio(cases, 10) or (series[0] if series else (cases[0] if cases else None))
    if snap_case:
        _snapshot(doc, snap_case, study.fig_dir)


def _psd_figure(doc: _Doc, study: _StudyView) -> None:
    """The sieve PSDs of the study's polydisperse cases, with a sample's histogram."""
    from . import plots

    psd_info = _psd_panels(study.manifest)
    if psd_info:
        figure = plots.plot_psd_histograms(psd_info, study.fig_dir / "psd.png")
        doc.figure(
            figure,
            "Particle size distributions: sieve analysis (solid, mass fraction per µm) and the mass "
            "histogram of 50 000 sampled diameters (dashed). The shipped PSDs are illustrative.",
        )


def _flow_rate_figure(doc: _Doc, study: _StudyView) -> None:
    """Q(t) of D/d = 10 and 20 with the steady plateau, the exponential fit and the peak."""
    from . import plots

    panels = []
    for target in (10, 20):
        case = _pick_ratio(study.cases, target)
        if case:
            ts = read_timeseries(Path(case["run_dir"]) / "timeseries.csv")
            panels.append(
                {
                    "label": f"D/d = {target}",
                    "time_s": ts["time_s"],
                    "discharged_mass_kg": ts["discharged_mass_kg"],
                    "rec": case,
                }
            )
    if panels:
        figure = plots.plot_flow_rate_cases(panels, study.fig_dir / "flow_rate_cases.png")
        doc.figure(
            figure,
            "Flow rate Q(t) after the opening for "
            + " and ".join(p["label"] for p in panels)
            + ": steady plateau (red), exponential fit (orange dashed), transient peak (triangle).",
        )


def _beverloo_figure(doc: _Doc, study: _StudyView) -> None:
    """Q against d for the monodisperse cases, with the fitted Beverloo curve."""
    from . import plots

    if study.series:
        c_fit = study.c_fit
        figure = plots.plot_beverloo(
            study.series, c_fit if "params" in c_fit else None, study.fig_dir / "beverloo.png", fit_label="(C fitted)"
        )
        doc.figure(
            figure,
            "Flow rate vs particle diameter: steady DEM cases (filled, ±σ block average) fitted with "
            "Beverloo's law (red); non-steady cases shown open, not fitted.",
        )


def _bed_height_figure(doc: _Doc, study: _StudyView) -> None:
    """The initial bed height against D/d, with the Π_h threshold."""
    from . import plots

    criterion = study.criterion
    if criterion.get("rows"):
        outlet_diameter = study.series[0]["outlet_diameter_m"]
        figure = plots.plot_bed_height(
            criterion["rows"],
            outlet_diameter,
            criterion["threshold"] if criterion["quantity"] == "pi_h" else 2.0,
            study.fig_dir / "bed_height.png",
        )
        doc.figure(figure, "Initial bed height h above the cone–cylinder junction vs D/d; dashed: Π_h = h/D = 2.")


def _powders_figure(doc: _Doc, study: _StudyView) -> None:
    """Simulated against measured flow rates of the powders (scaled to the device when compared there)."""
    from . import plots

    powders = study.powders
    if not (powders and powders.get("rows")):
        return
    device = powders.get("compared_in", "").startswith("device")
    shipped = bool(powders.get("shipped_example"))
    figure = plots.plot_powders(powders["rows"], study.fig_dir / "powders.png", device=device, shipped_example=shipped)
    measured_file = powders.get("measured_file")
    corrections = sorted({r["size_correction"] for r in powders["rows"] if r.get("size_correction")})
    doc.figure(
        figure,
        "Simulated (black squares, mean ± std over seeds) vs measured (red circles, ± std) flow "
        "rates"
        + (", simulations scaled to the device by Q* = Q/(ρ_b √g D^{5/2})" if device else "")
        + (f"; {'; '.join(corrections)}" if corrections else "")
        + (
            f". Measurements from {measured_file}"
            + (": hopperflow's shipped example, illustrative numbers, not measurements." if shipped else ".")
            if measured_file
            else ". No measured-flow file."
        ),
    )


def _tables_section(doc: _Doc, study: _StudyView) -> None:
    """The tables: every case, the Beverloo fits, the bed-height criterion, the powders."""
    doc.h2("Cases")
    _case_table(doc, study.cases)
    _beverloo_tables(doc, study)
    _criterion_table(doc, study)
    _powders_table(doc, study)


def _beverloo_tables(doc: _Doc, study: _StudyView) -> None:
    """One row per Beverloo fit (or why it failed), then the residuals of the C-only fit."""
    doc.h2("Beverloo fits")
    rows = []
    for key, fit in study.beverloo.items():
        if "params" in fit:
            rows.append(
                [
                    key,
                    fit["density"],
                    _fmt(fit["g"]),
                    fit["description"],
                    str(fit["n_cases"]),
                    _fmt(fit.get("chi2_reduced"), ".3g"),
                    fit.get("verdict") or "–",
                    "; ".join(f"{e['label']}: {e['reason']}" for e in fit["excluded"]) or "–",
                ]
            )
        else:
            rows.append([key, fit.get("density", ""), "", fit.get("error", ""), "0", "–", "–", "–"])
    doc.table(["fit", "density", "g (m/s²)", "parameters (95 % CI)", "cases", "χ²_red", "verdict", "excluded"], rows)
    c_fit = study.c_fit
    if "residuals" in c_fit:
        doc.table(
            ["case", "Q (kg/s)", "Beverloo (kg/s)", "residual (kg/s)", "relative"],
            [
                [
                    r["label"],
                    _fmt(r["flow_rate_kg_s"]),
                    _fmt(r["fitted_kg_s"]),
                    _fmt(r["residual_kg_s"], ".3g"),
                    _fmt(r["relative_residual"], ".3f"),
                ]
                for r in c_fit["residuals"]
            ],
        )


def _criterion_table(doc: _Doc, study: _StudyView) -> None:
    """The bed-height criterion per case: predicted against observed regime."""
    doc.h2("Bed-height criterion")
    criterion = study.criterion
    # p_out/p_sat: the outlet pressure over the discharge / its Janssen saturation value
    # (analysis/saturation.py), for runs recorded with [output] fields
    sat = any(r.get("outlet_pressure_fraction") is not None for r in criterion.get("rows", []))
    doc.table(
        ["case", "D/d", "h (m)", "N_layers", "Π_h", "Π_p", "predicted", "observed", "agrees", "note"]
        + (["p_out/p_sat"] if sat else []),
        [
            [
                r["label"],
                _fmt(r["diameter_ratio"], ".3g"),
                _fmt(r["bed_height_m"], ".3g"),
                _fmt(r["n_layers"], ".3g"),
                _fmt(r["pi_h"], ".3g"),
                _fmt(r["pi_p"], ".3g"),
                _fmt(r["predicted"]),
                _fmt(r["observed"]),
                _fmt(r["agrees"]),
                r.get("note") or "–",
                *([_fmt(r.get("outlet_pressure_fraction"), ".3g")] if sat else []),
            ]
            for r in criterion.get("rows", [])
        ],
    )
    if criterion.get("summary"):
        doc.p(f"Criterion: {criterion['summary']}.")


def _powders_table(doc: _Doc, study: _StudyView) -> None:
    """The powders' simulated, predicted (device) and measured flow rates, in g/s on the device."""
    powders = study.powders
    if not (powders and powders.get("rows")):
        return
    doc.h2("Powders")

    def grams(kg):
        return None if kg is None else 1e3 * kg

    doc.table(
        [
            "PSD",
            "device",
            "seeds",
            "Q sim (kg/s)",
            "std",
            "Q*",
            "device prediction (g/s)",
            "measured (g/s)",
            "std (g/s)",
            "note",
        ],
        [
            [
                r["label"],
                r.get("device") or "–",
                str(r["n_seeds"]),
                _fmt(r["flow_rate_kg_s"]),
                _fmt(r["flow_rate_std_kg_s"], ".2g"),
                _fmt(r["q_star"], ".3g"),
                _fmt(grams(r["predicted_device_kg_s"]), ".3g"),
                _fmt(grams(r["measured_kg_s"]), ".3g"),
                _fmt(grams(r["measured_std_kg_s"]), ".2g"),
                "; ".join(x for x in (r.get("note", ""), r.get("size_correction", "")) if x),
            ]
            for r in powders["rows"]
        ],
    )


def _psd_panels(manifest: dict) -> list[dict]:
    from ..model.psd import read_sieve_csv, sample_diameters
    from ..model.scenario import PSD, Particles

    out, seen = [], set()
    for c in manifest["cases"]:
        psd = c["scenario"].get("particles", {}).get("psd")
        if not psd or c.get("psd_label") in seen:
            continue
        seen.add(c.get("psd_label"))
        if psd.get("kind", "sieve") != "sieve":
            continue
        t = read_sieve_csv(psd["file"], psd.get("unit", "um"))
        edges = np.unique(np.concatenate([t.lower, t.upper])) * 1e6
        mass = np.array([t.mass[(np.abs(t.lower * 1e6 - lo) < 1e-9)].sum() for lo in edges[:-1]])
        p = Particles(count=1, diameter=1.0, psd=PSD(**{**psd, "scale": 1.0}))
        sample = sample_diameters(p, 50_000, np.random.default_rng(0)) * 1e6
        out.append({"label": c.get("psd_label"), "edges_um": edges, "mass": mass, "sample_um": sample})
    return out
