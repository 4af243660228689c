"""CLI commands ``study``, ``analyze`` and ``report`` (registered into the main app by cli.py).

Thin: every command calls the library (study.py, analysis/, report.py) and only presents.
Bad input exits with status 2 and a one-paragraph message naming the file, line and field.
"""

from __future__ import annotations

from pathlib import Path

import typer

USER_ERRORS: tuple = ()


def _user_errors() -> tuple:
    from ..analysis.beverloo import FitError
    from ..analysis.experiment import MeasuredFlowError
    from ..analysis.runs import AnalysisError
    from ..io.particles import ParticleFileError
    from ..io.rundir import RunDirError
    from ..model.psd import PSDError
    from ..model.scenario import ScenarioError
    from ..workflows.study import StudyError

    return (
        StudyError,
        ScenarioError,
        PSDError,
        MeasuredFlowError,
        AnalysisError,
        FitError,
        RunDirError,
        ParticleFileError,
        OSError,
    )


def _fail(err: Exception) -> None:
    """One message, printed verbatim (escaped: ``[[psd]]`` is text, not markup); exit 2 for bad
    input, 1 for a filesystem fault (path and the OS's words)."""
    from rich.console import Console
    from rich.markup import escape

    from ..io.rundir import os_error_line

    code = getattr(err, "code", 2)
    if isinstance(err, OSError):
        msg, code = os_error_line(err), 1
    else:
        msg = str(err)
    Console(stderr=True).print(f"[red]error:[/red] {escape(msg)}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


def study_cmd(
    study: str = typer.Argument(..., help="study preset (paper, paper-mini, powders) or a study TOML file"),
    out: Path | None = typer.Option(None, "--out", "-o", help="study directory (default: runs/<study name>)"),
    jobs: int = typer.Option(1, "--jobs", "-j", min=1, help="cases run in parallel processes"),
    engine: str | None = typer.Option(None, "--engine", help="native | gpu | lammps (all cases)"),
    dry_run: bool = typer.Option(False, "--dry-run", help="print the cases and their cost, run nothing"),
    no_progress: bool = typer.Option(False, "--no-progress", help="no progress bar"),
    wide: bool = typer.Option(False, "--wide", help="dry run: one table, however wide"),
    as_json: bool = typer.Option(False, "--json", help="dry run: print the cases and their cost as JSON"),
) -> None:
    """Run (or resume) a study: every case is a run directory under OUT/cases/."""
    from rich.console import Console

    from ..io.rundir import interrupt_guard
    from ..workflows import study as S

    console = Console()
    try:
        st = S.load_study(study, engine=engine)
        if dry_run:
            from ..present.tables import dry_run_text, page_width
            from ..workflows.cost import speed_for
            from ..workflows.study import dry_run_data

            data = dry_run_data(st, jobs, speed=speed_for)  # this machine's measured speed, when known
            if as_json:
                import json

                typer.echo(json.dumps(data, indent=2))
            else:
                typer.echo(dry_run_text(data, page_width(), wide))
            return
        if any(c.scenario.get("engine", {}).get("name") == "gpu" for c in st.cases):
            from ..engines.gpu import unavailable_reason

            if why := unavailable_reason():
                _fail(ValueError(why))  # _fail escapes the markup itself
        out_dir = out or Path("runs") / st.name
        with interrupt_guard():
            outcome = S.run_study(st, out_dir, jobs=jobs, show_progress=not no_progress)
    except _user_errors() as err:
        _fail(err)
    except KeyboardInterrupt:
        Console(stderr=True).print("[yellow]interrupted[/yellow]; rerun the same command to resume")
        raise typer.Exit(130) from None
    console.print(
        f"study [bold]{st.name}[/bold] in {outcome.out}: {len(outcome.skipped)} already done, "
        f"{len(outcome.done)} run now, {len(outcome.failed)} failed "
        f"({S.format_duration(outcome.elapsed_s)})"
    )
    if outcome.failed:
        from rich.markup import escape

        for nm, why in outcome.failed.items():
            console.print(f"  [red]{escape(nm)}[/red]: {escape(why)}")
        raise typer.Exit(1)
    console.print(f"next: hopperflow analyze {outcome.out} && hopperflow report {outcome.out}")


def analyze_cmd(
    path: Path = typer.Argument(..., help="a run directory or a study directory"),
    measured: Path | None = typer.Option(None, "--measured", help="measured-flow CSV (label,mean,std,unit)"),
    g: float = typer.Option(9.81, "--g", help="g in the Beverloo fits (9.8: the paper's convention)"),
    k: float = typer.Option(1.5, "--k", help="fixed Beverloo k for the C-only fit"),
    a: float = typer.Option(2.5, "--a", help="fixed Beverloo exponent"),
    threshold: float | None = typer.Option(None, "--threshold", help="criterion threshold on Π_h (default 2)"),
    wide: bool = typer.Option(False, "--wide", help="one table per kind, however wide"),
    as_json: bool = typer.Option(False, "--json", help="print the analysis as JSON (as in analysis.json)"),
) -> None:
    """Analyse a run or a study; writes analysis.json and prints the tables."""
    from ..analysis.runs import analyze, check_options, is_study_dir

    try:
        check_options(g, k, a, threshold)  # refused for a run directory too (where they are unused)
        kw = dict(measured=measured, g=g, k=k, a=a, threshold=threshold) if is_study_dir(path) else {}
        res = analyze(path, **kw).to_dict()  # typed until here; printed as analysis.json holds it
    except _user_errors() as err:
        _fail(err)
    if as_json:
        import json

        from ..io.files import json_safe

        # the same sanitised content as analysis.json (NaN/inf → null: valid JSON on stdout too)
        typer.echo(json.dumps(json_safe(res), indent=2, default=str))
        return
    from ..present.tables import analysis_text, page_width

    typer.echo(analysis_text(res, page_width(), wide))
    typer.echo(f"wrote {path / 'analysis.json'}")
    if not is_study_dir(path) and (path / "fields").is_dir():  # a run with [output] fields: its figures
        from ..present.plot_fields import plot_run_fields

        figs = plot_run_fields(path)
        if figs:
            typer.echo(f"field figures: {len(figs)} in {path / 'fields'} ({', '.join(p.name for p in figs)})")


def report_cmd(
    path: Path = typer.Argument(..., help="a study directory (or a single run directory)"),
    out: Path | None = typer.Option(None, "--out", "-o", help="where report.html/report.md go (default: PATH)"),
    measured: Path | None = typer.Option(None, "--measured", help="measured-flow CSV"),
) -> None:
    """Write report.html (self-contained) and report.md (figures beside it) for a study.

    Uses the analysis.json that `hopperflow analyze` wrote (never overwrites it); without one, or
    when it is out of date, analyses the study and writes report_analysis.json. Says which."""
    from rich.console import Console

    from ..present.report import write_report

    try:
        paths = write_report(path, out_dir=out, measured=measured)
    except _user_errors() as err:
        _fail(err)
    html, md = paths
    console = Console()
    console.print(paths.analysis, highlight=False, soft_wrap=True)
    console.print(f"wrote {html} and {md}")


def register(app: typer.Typer) -> None:
    """Add ``study``, ``analyze`` and ``report`` to the hopperflow CLI."""
    app.command("study")(study_cmd)
    app.command("analyze")(analyze_cmd)
    app.command("report")(report_cmd)


def main() -> None:  # ``python -m hopperflow.cli.study`` (tests, or before cli.py registers us)
    app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False)
    register(app)
    app()


if __name__ == "__main__":
    main()
