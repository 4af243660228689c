"""CLI commands ``status``, ``movie`` and ``init`` (registered into the main app by cli.py).

Thin: each calls the library (progress.py, movie.py, init_scenario.py) and only presents.
Bad input exits with status 2 and one message naming the argument and what is allowed.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer


def _fail(msg: str, code: int = 2) -> None:
    typer.echo(f"error: {msg}", err=True)
    raise typer.Exit(code)


def status_cmd(
    path: Path = typer.Argument(..., help="a run directory or a study directory"),
    as_json: bool = typer.Option(False, "--json", help="print the status as JSON"),
    wide: bool = typer.Option(False, "--wide", help="one table, however wide"),
) -> None:
    """Is a run (or study) running, finished, failed or interrupted? Where is it, how fast, ETA.

    A run whose summary.json or timeseries.csv does not read back whole (what ``analyze`` reads),
    or a study whose manifest.json does not, is "damaged", naming the file.

    Exit status: 0 finished or running, 1 failed, interrupted or damaged, 3 not started."""
    from ..io.rundir import RunDirError, dir_kind
    from ..present.progress import run_status, study_status
    from ..present.tables import page_width, status_text

    if path.exists() and not path.is_dir():
        _fail(f"{path} is a file, not a directory (expected a run or a study directory)")
    if not path.is_dir():
        _fail(f"{path}: no such directory (expected a run or a study directory)")
    try:
        kind = dir_kind(path)
    except RunDirError as err:
        _fail(str(err))
    st = study_status(path) if kind == "study" else run_status(path)
    if "cases" not in st and st["state"] == "not started" and not (path / "scenario.toml").is_file():
        _fail(f"{path}: neither a run directory (scenario.toml) nor a study directory (manifest.json)")
    if as_json:
        typer.echo(json.dumps(st, indent=2))
    else:
        typer.echo(status_text(st, page_width(), wide))
    raise typer.Exit({"finished": 0, "running": 0, "not started": 3}.get(st["state"], 1))


def movie_cmd(
    path: Path = typer.Argument(..., help="a run directory with snapshots (output.snapshot_interval)"),
    out: Path | None = typer.Option(None, "--out", "-o", help="the GIF to write (default PATH/movie.gif)"),
    max_frames: int | None = typer.Option(None, "--max-frames", help="at most this many frames (evenly spaced)"),
    fps: float = typer.Option(8.0, "--fps", help="frames per second of the GIF"),
    color_by: str = typer.Option("auto", "--color-by", help="speed, diameter, or auto (diameter for a PSD)"),
) -> None:
    """An animated GIF of the discharge: the axial section coloured by speed, with the walls,
    the simulated time and the current Q on each frame."""
    from ..present.movie import MovieError, make_movie

    if fps <= 0:
        _fail(f"--fps = {fps:g}: must be > 0")
    try:
        p = make_movie(path, out, max_frames=max_frames, fps=fps, color_by=color_by)
    except MovieError as err:
        _fail(str(err))
    typer.echo(f"wrote {p}")


def init_cmd(
    args: list[str] = typer.Argument(..., help="[PRESET] FILE.toml; PRESET: quick (default), paper-mini, paper, hall"),
    force: bool = typer.Option(False, "--force", help="overwrite FILE.toml"),
) -> None:
    """Write a complete, commented scenario (every field with unit, default and allowed range)
    that ``hopperflow run FILE.toml`` accepts unchanged."""
    from ..model.scenario import PRESETS, ScenarioError
    from ..present.init_scenario import write_scenario

    if len(args) == 1:
        preset, file = "quick", args[0]
    elif len(args) == 2:
        preset, file = args
    else:
        _fail(f"expected [PRESET] FILE.toml, got {len(args)} arguments")
    if preset not in PRESETS:
        _fail(f"unknown preset '{preset}'; presets are: {', '.join(PRESETS)}")
    if not file.endswith(".toml"):
        _fail(f"FILE = {file!r}: expected a name ending in .toml")
    try:
        p = write_scenario(file, preset, force=force)
    except (FileExistsError, ScenarioError) as err:
        _fail(str(err))
    except OSError as err:
        from ..io.rundir import os_error_line

        if isinstance(err, FileNotFoundError) and not Path(file).parent.is_dir():
            _fail(f"{file}: the directory {Path(file).parent} does not exist; create it first")
        _fail(os_error_line(err), code=1)
    typer.echo(f"wrote {p} (preset {preset}); run it with: hopperflow run {p}")


def calibrate_cmd(
    counts: str = typer.Option("2000,10000", "--counts", help="sphere counts to run, comma-separated (100 to 200000)"),
    threads: int | None = typer.Option(None, "--threads", help="CPU threads (default: all cores)"),
    law: str | None = typer.Option(None, "--law", help="contact law (default: the quick preset's)"),
) -> None:
    """Measure this machine's speed (native engine) with short runs at a few sphere counts.

    `run --dry-run` and `study --dry-run` estimate the wall time from the speeds of finished runs
    on this machine; past 3× the largest of them the estimate is an extrapolation, and the cost per
    sphere-step grows with the count. This runs the quick preset at each count (fill 1.5 s,
    discharge 1 s simulated, about a minute for the default counts) and records its speed
    (particle-steps per second) in the speed cache."""
    from ..workflows.cost import cache_path, calibrate

    try:
        ns = tuple(int(c) for c in counts.split(",") if c.strip())
    except ValueError:
        _fail(f"--counts = {counts!r}: give integers separated by commas, e.g. 2000,10000")

    def show(row: dict) -> None:
        typer.echo(
            f"{row['particles']:>9d} spheres (d = {row['diameter_m']:.3g} m): {row['particle_steps']:.3g} "
            f"particle-steps in {row['wall_s']:.1f} s, {row['particle_steps_per_s']:.3g} particle-steps/s"
        )

    try:
        calibrate(threads=threads, counts=ns, law=law, progress=show)
    except ValueError as err:
        _fail(str(err))
    typer.echo(f"recorded in {cache_path()}")


def register(app: typer.Typer) -> None:
    app.command("status")(status_cmd)
    app.command("movie")(movie_cmd)
    app.command("init")(init_cmd)
    app.command("calibrate")(calibrate_cmd)
