"""CLI commands ``study``, ``analyze`` and ``report`` (registered into the main app by cli.py).

Thin: every command calls the library (study.py, analysis/, report.py) and only presents.
Bad input exits with status 2 and a one-paragraph message naming the file, line and field.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Optional

import typer

USER_ERRORS: tuple = ()


def _user_errors() -> tuple:
    from .analysis.beverloo import FitError
    from .analysis.experiment import MeasuredFlowError
    from .analysis.runs import AnalysisError
    from .psd import PSDError
    from .scenario import ScenarioError
    from .study import StudyError

    return (StudyError, ScenarioError, PSDError, MeasuredFlowError, AnalysisError, FitError)


def _fail(err: Exception) -> None:
    from rich.console import Console

    Console(stderr=True).print(f"[red]error:[/red] {err}", highlight=False, soft_wrap=True)
    raise typer.Exit(2)


def study_cmd(
    study: str = typer.Argument(..., help="study preset (paper, paper-mini) or a study TOML file"),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="study directory (default: runs/<study name>)"),
    jobs: int = typer.Option(1, "--jobs", "-j", min=1, help="cases run in parallel processes"),
    engine: Optional[str] = typer.Option(None, "--engine", help="native | gpu | lammps (all cases)"),
    dry_run: bool = typer.Option(False, "--dry-run", help="print the cases and their cost, run nothing"),
    no_progress: bool = typer.Option(False, "--no-progress", help="no progress bar"),
) -> None:
    """Run (or resume) a study: every case is a run directory under OUT/cases/."""
    from rich.console import Console

    from . import study as S

    console = Console()
    try:
        st = S.load_study(study, engine=engine)
        if dry_run:
            _print_dry_run(st, console, jobs)
            return
        if any(c.scenario.get("engine", {}).get("name") == "gpu" for c in st.cases):
            from .engine.gpu import unavailable_reason

            if why := unavailable_reason():
                from rich.markup import escape

                _fail(escape(why))  # type: ignore[arg-type]
        out_dir = out or Path("runs") / st.name
        outcome = S.run_study(st, out_dir, jobs=jobs, show_progress=not no_progress)
    except _user_errors() as err:
        _fail(err)
    except KeyboardInterrupt:
        Console(stderr=True).print("[yellow]interrupted[/yellow]: rerun the same command to resume")
        raise typer.Exit(130)
    console.print(f"study [bold]{st.name}[/bold] in {outcome.out}: {len(outcome.skipped)} already done, "
                  f"{len(outcome.done)} run now, {len(outcome.failed)} failed "
                  f"({S.format_duration(outcome.elapsed_s)})")
    if outcome.failed:
        for nm, why in outcome.failed.items():
            console.print(f"  [red]{nm}[/red]: {why}")
        raise typer.Exit(1)
    console.print(f"next: hopperflow analyze {outcome.out} && hopperflow report {outcome.out}")


def _print_dry_run(st, console, jobs: int) -> None:
    from rich.table import Table

    from . import study as S

    table = Table(title=f"study {st.name}: {len(st.cases)} cases (dry run, nothing is run)")
    for col in ("case", "D/d", "d [m]", "N requested", "N inserted (est.)", "Δt [s]", "steps",
                "particle-steps", *(f"wall {e}" for e in S.ENGINES)):
        table.add_column(col, justify="right" if col != "case" else "left")
    tot_ps, tot_wall = 0.0, {e: 0.0 for e in S.ENGINES}
    auto_ps = 0.0
    chosen = st.cases[0].scenario.get("engine", {}).get("name", "native")
    for c in st.cases:
        cost = S.estimate_cost(c.scenario, c.name, c.diameter_ratio)
        tot_ps += cost.particle_steps
        for e in S.ENGINES:
            tot_wall[e] += cost.wall_time_s[e]
        if c.scenario["protocol"].get("timestep") != "auto":
            sc = copy.deepcopy(c.scenario)
            sc["protocol"]["timestep"] = "auto"
            auto_ps += S.estimate_cost(sc, c.name).particle_steps
        else:
            auto_ps += cost.particle_steps
        table.add_row(c.name, "-" if c.diameter_ratio is None else f"{c.diameter_ratio:g}",
                      f"{cost.particle_diameter_m:.4g}", f"{cost.particles_requested:,}",
                      f"{cost.particles_estimate:,}", f"{cost.timestep_s:.3g}", f"{cost.steps:,}",
                      f"{cost.particle_steps:.3g}",
                      *(S.format_duration(cost.wall_time_s[e]) for e in S.ENGINES))
    table.add_row("total", "", "", "", "", "", "", f"{tot_ps:.3g}",
                  *(S.format_duration(tot_wall[e]) for e in S.ENGINES), style="bold")
    console.print(table)
    console.print(f"engine chosen: [bold]{chosen}[/bold]; with --jobs {jobs} the cases share the machine's cores, "
                  "so parallel jobs do not shorten the total for a CPU-bound engine on one machine.")
    console.print("N inserted (est.) = min(N, spheres that fit at φ = 0.6 in the hopper volume); "
                  "particle-steps = N × (fill_time + run_time)/Δt, an upper bound (runs that empty or clog stop early).")
    ranks = st.cases[0].scenario.get("engine", {}).get("ranks", 1)
    console.print(f"lammps wall time is for engine.ranks = {ranks}; it scales ~1/ranks "
                  f"(e.g. 256 ranks: {S.format_duration(tot_wall['lammps'] * ranks / 256)} if scaling were perfect).")
    for e in S.ENGINES:
        console.print(f"throughput {e}: {S.THROUGHPUT_PARTICLE_STEPS_PER_S[e]:.3g} particle-steps/s — "
                      f"{S.THROUGHPUT_SOURCE[e]}")
    if auto_ps < 0.99 * tot_ps:
        console.print(f"with protocol.timestep = 'auto' the same study needs {auto_ps:.3g} particle-steps "
                      f"({tot_ps / auto_ps:.0f}× fewer; native ≈ "
                      f"{S.format_duration(auto_ps / S.THROUGHPUT_PARTICLE_STEPS_PER_S['native'])}).")


def analyze_cmd(
    path: Path = typer.Argument(..., help="a run directory or a study directory"),
    measured: Optional[Path] = typer.Option(None, "--measured", help="measured-flow CSV (label,mean,std,unit)"),
    g: float = typer.Option(9.81, "--g", help="g in the Beverloo fits (9.8: the paper's convention)"),
    k: float = typer.Option(1.5, "--k", help="fixed Beverloo k for the C-only fit"),
    a: float = typer.Option(2.5, "--a", help="fixed Beverloo exponent"),
    threshold: Optional[float] = typer.Option(None, "--threshold", help="criterion threshold on Π_h (default 2)"),
) -> None:
    """Analyse a run or a study; writes analysis.json and prints the tables."""
    from rich.console import Console

    from .analysis.runs import analyze, is_study_dir

    console = Console()
    try:
        kw = dict(measured=measured, g=g, k=k, a=a, threshold=threshold) if is_study_dir(path) else {}
        res = analyze(path, **kw)
    except _user_errors() as err:
        _fail(err)
    print_analysis(res, console)
    console.print(f"wrote {path / 'analysis.json'}")


def _f(x, fmt=".4g"):
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def print_analysis(res: dict, console) -> None:
    from rich.table import Table

    t = Table(title="cases")
    for col in ("case", "D/d", "regime", "Q [kg/s]", "±", "peak [kg/s]", "τ [s]", "h [m]", "Π_h", "N_layers",
                "φ", "Q*"):
        t.add_column(col, justify="left" if col in ("case", "regime") else "right")
    for c in res["cases"]:
        t.add_row(c["label"], _f(c.get("diameter_ratio"), ".3g"), c["regime"], _f(c.get("flow_rate_kg_s")),
                  _f(c.get("steady_flow_rate_err_kg_s"), ".2g"), _f(c.get("peak_flow_rate_kg_s")),
                  _f(c.get("decay_time_s"), ".3g"), _f(c.get("bed_height_m"), ".3g"), _f(c.get("pi_h"), ".3g"),
                  _f(c.get("n_layers"), ".3g"), _f(c.get("packing_fraction"), ".3f"), _f(c.get("q_star"), ".3g"))
    console.print(t)
    for m in res.get("missing", []):
        console.print(f"[yellow]{m['label']}[/yellow]: {m['status']}")
    if res.get("kind") != "study":
        return
    bt = Table(title="Beverloo fits  Q = C ρ √g (D − k d)^a")
    for col in ("fit", "density", "parameters", "cases", "χ²_red", "excluded"):
        bt.add_column(col)
    for key, fit in res["beverloo"].items():
        if "error" in fit:
            bt.add_row(key, fit.get("density", ""), f"[yellow]{fit['error']}[/yellow]", "", "", "")
            continue
        bt.add_row(key, fit["density"], fit["description"] + f" (g = {fit['g']:g})", str(fit["n_cases"]),
                   _f(fit.get("chi2_reduced"), ".3g"), str(len(fit["excluded"])))
    console.print(bt)
    cr = res["criterion"]
    ct = Table(title=f"bed-height criterion: {cr['quantity']} > {cr['threshold']:g} → steady "
                     f"({cr['n_agree']}/{cr['n_tested']} agree)")
    for col in ("case", "D/d", "h [m]", "N_layers", "Π_h", "Π_p", "predicted", "observed", "agrees"):
        ct.add_column(col)
    for r in cr["rows"]:
        ct.add_row(r["label"], _f(r["diameter_ratio"], ".3g"), _f(r["bed_height_m"], ".3g"), _f(r["n_layers"], ".3g"),
                   _f(r["pi_h"], ".3g"), _f(r["pi_p"], ".3g"), str(r["predicted"]), str(r["observed"]),
                   {True: "yes", False: "[red]no[/red]", None: "-"}[r["agrees"]])
    console.print(ct)
    pw = res.get("powders")
    if pw:
        pt = Table(title="powders: simulated vs measured")
        for col in ("PSD", "seeds", "Q sim [kg/s]", "std", "Q*", "device pred. [g/s]", "measured [g/s]", "std"):
            pt.add_column(col)
        for r in pw["rows"]:
            g = lambda x: None if x is None else 1e3 * x  # noqa: E731
            pt.add_row(r["label"], str(r["n_seeds"]), _f(r["flow_rate_kg_s"]), _f(r["flow_rate_std_kg_s"], ".2g"),
                       _f(r["q_star"], ".3g"), _f(g(r["predicted_device_kg_s"]), ".3g"),
                       _f(g(r["measured_kg_s"]), ".3g"), _f(g(r["measured_std_kg_s"]), ".2g"))
        console.print(pt)


def report_cmd(
    path: Path = typer.Argument(..., help="a study directory (or a single run directory)"),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="where report.html/report.md go (default: PATH)"),
    measured: Optional[Path] = typer.Option(None, "--measured", help="measured-flow CSV"),
) -> None:
    """Write report.html (self-contained) and report.md (figures beside it) for a study."""
    from rich.console import Console

    from .report import write_report

    try:
        html, md = write_report(path, out_dir=out, measured=measured)
    except _user_errors() as err:
        _fail(err)
    Console().print(f"wrote {html} and {md}")


def register(app: typer.Typer) -> None:
    """Add ``study``, ``analyze`` and ``report`` to the hopperflow CLI."""
    app.command("study")(study_cmd)
    app.command("analyze")(analyze_cmd)
    app.command("report")(report_cmd)


def main() -> None:  # ``python -m hopperflow.cli_study`` (tests, or before cli.py registers us)
    app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False)
    register(app)
    app()


if __name__ == "__main__":
    main()
