"""``hopperflow movie DIR``: an animated GIF of the discharge, from a run's snapshots.

Each frame is the axial section of the hopper (spheres with |y| < one mean diameter, drawn to
scale as their section by the plane y = 0) coloured by speed |v| (m/s) — or by diameter (m)
for a polydisperse bed — with the wall profile, the simulated time t (s) and the current flow
rate Q (kg/s, the slope of the discharged mass of ``timeseries.csv`` over ±``q_window`` s;
negative t is the fill, the outlet opens at t = 0).

Why GIF with matplotlib + Pillow: both are already dependencies (nothing to install, no
ffmpeg binary), a GIF plays in every browser as a plain ``<img>`` (the study report embeds one
inline) and in every slide tool; the price is a 256-colour palette, fine for this picture.
An MP4 through imageio-ffmpeg would be smaller for long movies but needs a 30–60 MB binary.

Snapshots are read from ``snapshots/particles.pvd`` (binary .vtu, :mod:`hopperflow.io.vtk`)
or, failing that, the numbered LAMMPS dumps ``snapshots/particles.*.dump``.
"""

from __future__ import annotations

import io
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np


class MovieError(ValueError):
    """No snapshots to make a movie from, or a bad option (the message says which)."""


def _read_dump(path: Path) -> tuple[float, dict]:
    """(time s, arrays) of one LAMMPS dump (:func:`hopperflow.io.particles.read_lammps_dump`)."""
    from ..io.particles import read_lammps_dump

    d = read_lammps_dump(path)
    p = d.particles
    return d.time, {"positions": p.positions, "diameter": p.diameters, "speed": np.linalg.norm(p.velocities, axis=1)}


def snapshot_frames(run_dir: str | Path) -> list[tuple[float, Path]]:
    """(simulated time s, file) of every snapshot of a run, in time order."""
    from ..io.vtk import PVD_NAME, read_pvd

    d = Path(run_dir) / "snapshots"
    ent = read_pvd(d / PVD_NAME)
    if ent:
        return [(t, d / f) for t, f in ent if (d / f).is_file()]
    dumps = sorted(d.glob("particles.*.dump"), key=lambda p: int(re.findall(r"\d+", p.name)[-1]))
    out = []
    for p in dumps:
        with p.open() as fh:
            head = [fh.readline().strip() for _ in range(2)]
        out.append((float(head[1]) if head[0] == "ITEM: TIME" else float("nan"), p))
    return out


def _load(path: Path) -> dict:
    if path.suffix == ".vtu":
        from ..io.vtk import read_particles_vtu

        return read_particles_vtu(path)
    return _read_dump(path)[1]


def _flow_rate(run_dir: Path, window: float):
    """Q(t) (kg/s) from timeseries.csv: slope of the discharged mass over [t − w, t + w]."""
    p = run_dir / "timeseries.csv"
    if not p.is_file():
        return lambda t: None
    from ..io.files import read_timeseries

    ts = read_timeseries(p)
    tt, mm = ts["time_s"], ts["discharged_mass_kg"]
    if len(tt) < 2:
        return lambda t: None

    def q(t: float):
        if t < 0 or t > tt[-1] + 1e-9:
            return 0.0 if t < 0 else None
        a, b = max(t - window, tt[0]), min(t + window, tt[-1])
        if b <= a:
            return None
        return float((np.interp(b, tt, mm) - np.interp(a, tt, mm)) / (b - a))

    return q


@dataclass(frozen=True)
class _MovieStyle:
    """How the frames are drawn: the colour quantity ("speed" or "diameter") and its range, the
    figure's width (inch) and resolution (dpi)."""

    color_by: str
    vmin: float
    vmax: float
    width_in: float
    dpi: int

    @property
    def label(self) -> str:
        return "speed |v| (m/s)" if self.color_by == "speed" else "diameter d (m)"


def make_movie(
    run_dir: str | Path,
    out: str | Path | None = None,
    *,
    max_frames: int | None = None,
    fps: float = 8.0,
    color_by: str = "auto",
    dpi: int = 80,
    q_window: float = 0.25,
    width_in: float = 4.0,
) -> Path:
    """Write ``out`` (default ``run_dir/movie.gif``) from the run's snapshots; returns its path.

    ``max_frames``: keep at most this many snapshots, evenly spaced (first and last kept);
    ``color_by``: "speed", "diameter" or "auto" (diameter when the scenario has a PSD).
    The GIF has exactly one frame per snapshot kept."""
    run_dir = Path(run_dir)
    frames = _movie_frames(run_dir, max_frames, color_by)
    scenario = _movie_scenario(run_dir)
    if color_by == "auto":
        color_by = "diameter" if scenario.particles.psd is not None else "speed"
    data = _read_snapshots(run_dir, frames)
    vmin, vmax = _colour_range(data, color_by)
    style = _MovieStyle(color_by, vmin, vmax, width_in, dpi)
    images = _draw_frames(data, scenario.hopper, style, _flow_rate(run_dir, q_window))
    out = Path(out) if out is not None else run_dir / "movie.gif"
    images[0].save(
        out,
        save_all=True,
        append_images=images[1:],
        duration=int(round(1000 / fps)),
        loop=0,
        optimize=False,
        disposal=1,
    )
    return out


def _movie_frames(run_dir: Path, max_frames: int | None, color_by: str) -> list[tuple[float, Path]]:
    """The snapshots the movie shows (at most ``max_frames``, evenly spaced, first and last kept),
    after checking the run directory and the options."""
    if not (run_dir / "scenario.toml").is_file():
        raise MovieError(f"{run_dir}: not a run directory (no scenario.toml)")
    frames = snapshot_frames(run_dir)
    if not frames:
        raise MovieError(
            f"{run_dir}: no snapshots; run with output.snapshot_interval set (e.g. --set output.snapshot_interval=0.2)"
        )
    if color_by not in ("auto", "speed", "diameter"):
        raise MovieError(f"--color-by = {color_by!r}: expected auto, speed or diameter")
    if max_frames is not None:
        if max_frames < 1:
            raise MovieError(f"--max-frames = {max_frames}: must be >= 1")
        if len(frames) > max_frames:
            idx = np.unique(np.round(np.linspace(0, len(frames) - 1, max_frames)).astype(int))
            frames = [frames[i] for i in idx]
    return frames


def _movie_scenario(run_dir: Path):
    """The run's scenario (for the wall profile and whether it has a PSD)."""
    from ..model.scenario import from_dict

    try:
        return from_dict(tomllib.loads((run_dir / "scenario.toml").read_text()), str(run_dir / "scenario.toml"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, ValueError) as err:
        raise MovieError(f"{run_dir / 'scenario.toml'} is unreadable ({err})") from None


def _read_snapshots(run_dir: Path, frames: list[tuple[float, Path]]) -> list[tuple[float, dict]]:
    """(time s, arrays) of every snapshot that can be read; the damaged ones are named in one
    warning on stderr (one damaged snapshot must not lose the movie)."""
    data, skipped = [], []
    for t, p in frames:
        try:
            data.append((t, _load(p)))
        except Exception as err:  # noqa: BLE001  (one damaged snapshot must not lose the movie)
            skipped.append(f"{p.name} ({type(err).__name__}: {err})")
    if skipped:
        import sys

        shown = "; ".join(skipped[:3]) + (f" and {len(skipped) - 3} more" if len(skipped) > 3 else "")
        print(f"warning: {len(skipped)} unreadable snapshot(s) left out of the movie: {shown}", file=sys.stderr)
    if not data:
        raise MovieError(f"{run_dir}: no snapshot could be read ({len(skipped)} damaged)")
    return data


def _colour_range(data: list[tuple[float, dict]], color_by: str) -> tuple[float, float]:
    """The colour scale over every frame: speed from 0 to its 99th percentile (m/s), or the
    diameters' minimum to maximum (m)."""
    values = np.concatenate([d["speed"] if color_by == "speed" else d["diameter"] for _, d in data] or [np.zeros(1)])
    vmin, vmax = (
        (0.0, float(np.percentile(values, 99)) if values.size else 1.0)
        if color_by == "speed"
        else (float(values.min()) if values.size else 0.0, float(values.max()) if values.size else 1.0)
    )
    if vmax <= vmin:
        vmax = vmin + 1e-12
    return vmin, vmax


def _draw_frames(data: list[tuple[float, dict]], hopper, style: _MovieStyle, flow_rate_at) -> list:
    """One palette image per snapshot: the wall profile, the spheres of the axial section |y| < d̄
    drawn as their section by y = 0 and coloured by ``style``, with t and Q(t) in the title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    from ..model.geometry import profile_points

    profile = np.array(profile_points(hopper))
    radius, height, z_exit = hopper.cylinder_radius, hopper.cylinder_height, hopper.z_exit
    aspect = (height - z_exit) * 1.08 / (2.5 * radius)
    fig, ax = plt.subplots(
        figsize=(style.width_in, max(2.5, style.width_in * aspect * 0.9)), dpi=style.dpi, constrained_layout=True
    )
    cmap = plt.get_cmap("viridis")
    images = []
    mappable = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(style.vmin, style.vmax))
    fig.colorbar(mappable, ax=ax, shrink=0.6, label=style.label)
    for t, arrays in data:
        ax.clear()
        for sgn in (-1, 1):
            ax.plot(sgn * profile[:, 0], profile[:, 1], color="k", lw=1.5)
        _draw_section(ax, arrays, style.color_by, cmap, mappable.norm)
        q = flow_rate_at(t)
        ax.set_title(f"t = {t:.2f} s   Q = " + ("-" if q is None else f"{q:.3g} kg/s"), fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlim(-1.1 * radius, 1.1 * radius)
        ax.set_ylim(z_exit - 0.05 * (height - z_exit), height * 1.03)
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_ylabel("z (m)", fontsize=8)
        ax.tick_params(labelsize=7)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=style.dpi)
        buf.seek(0)
        images.append(Image.open(buf).convert("RGB").convert("P", palette=Image.Palette.ADAPTIVE))
    plt.close(fig)
    return images


def _draw_section(ax, arrays: dict, color_by: str, cmap, norm) -> None:
    """The spheres with |y| < their mean diameter, each drawn as its circle of section by the plane
    y = 0, radius √((d/2)² − y²) (m)."""
    from matplotlib.collections import EllipseCollection

    pos, dia = arrays["positions"], np.asarray(arrays["diameter"], float)
    slab = float(np.mean(dia)) if len(dia) else 0.0
    sel = np.abs(pos[:, 1]) < slab if len(pos) else np.zeros(0, bool)
    if not sel.any():
        return
    r = np.sqrt(np.clip((dia[sel] / 2) ** 2 - pos[sel, 1] ** 2, 0, None))
    colour = (arrays["speed"] if color_by == "speed" else dia)[sel]
    circles = EllipseCollection(
        2 * r,
        2 * r,
        np.zeros(len(r)),
        units="xy",
        offsets=pos[sel][:, [0, 2]],
        offset_transform=ax.transData,
        cmap=cmap,
        norm=norm,
    )
    circles.set_array(np.asarray(colour, float))
    ax.add_collection(circles)
