"""Particles and walls for ParaView (binary VTK XML through meshio) and the ``.pvd`` series.

Why meshio (``meshio>=5.3,<6``): pure Python on numpy (its wheel is ~160 kB; it needs only
numpy and rich, both already dependencies), well kept, and writes binary, zlib-compressed
``.vtu`` in one vectorised call. The alternatives: ``vtk`` (the reference, but a ~100 MB wheel
for a file writer), ``pyevtk`` (small, but writes raw-appended ``.vtu``/``.vtp`` only, with no
compression, and no reader to test against). Measured sizes and times for a 4×10⁵-sphere
snapshot: docs/benchmarks.md ("Particle snapshots"), ``benchmarks/bench_snapshot.py``.

- :func:`write_particles_vtu`: one snapshot, an unstructured grid of VTK_VERTEX cells with
  point data ``diameter`` (m), ``velocity`` (m/s), ``speed`` (m/s), ``angular_velocity``
  (rad/s) — float32, 7 significant digits, enough to display — and ``id`` (int32, 1-based,
  stable across snapshots when the engine provides it); positions stay float64 (m). In ParaView:
  Glyph filter, glyph type Sphere, scale array ``diameter``, scale factor 1.
- :class:`SnapshotSeries`: numbered snapshots in a folder plus ``particles.pvd``, a ParaView
  collection listing every snapshot with its simulated time (s), rewritten atomically after
  each one, so ParaView plays the discharge in simulated time.
- :func:`write_walls`: the hopper's wall surface (outlet pipe, cone, cylinder, from
  :func:`hopperflow.model.geometry.profile_points`) as a triangulated surface of revolution,
  ``walls.stl`` (binary STL) — ParaView, OVITO and any mesh viewer open it.
"""

from __future__ import annotations

import os
import re
import xml.sax.saxutils as xs
from pathlib import Path

import numpy as np

from .particles import ParticleSet

PVD_NAME = "particles.pvd"


def write_particles_vtu(
    path: str | Path, p: ParticleSet, ids: np.ndarray | None = None, compression: str | None = "zlib"
) -> Path:
    """One binary ``.vtu`` snapshot of ``p`` (see the module docstring for the fields)."""
    import meshio

    path = Path(path)
    n = len(p)
    ids = np.arange(1, n + 1, dtype=np.int32) if ids is None else np.asarray(ids, np.int32)
    f32 = np.float32  # per-sphere fields for display: 7 significant digits; positions stay float64
    mesh = meshio.Mesh(
        p.positions,
        [("vertex", np.arange(n, dtype=np.int32).reshape(-1, 1))],
        point_data={
            "diameter": p.diameters.astype(f32),
            "velocity": p.velocities.astype(f32),
            "speed": np.linalg.norm(p.velocities, axis=1).astype(f32),
            "angular_velocity": p.omegas.astype(f32),
            "id": ids,
        },
    )
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    meshio.write(tmp, mesh, file_format="vtu", binary=True, compression=compression)
    os.replace(tmp, path)
    return path


def read_particles_vtu(path: str | Path) -> dict[str, np.ndarray]:
    """A snapshot back: ``positions`` and each point-data array."""
    import meshio

    m = meshio.read(path)
    return {"positions": np.asarray(m.points, float), **{k: np.asarray(v) for k, v in m.point_data.items()}}


# --------------------------------------------------------------------------- .pvd


def read_pvd(path: str | Path) -> list[tuple[float, str]]:
    """(simulated time s, file name relative to the .pvd) of every DataSet, in time order."""
    path = Path(path)
    if not path.is_file():
        return []
    text = path.read_text()
    out = []
    for m in re.finditer(r"<DataSet\b([^>]*)/>", text):
        attrs = dict(re.findall(r'(\w+)="([^"]*)"', m.group(1)))
        out.append((float(attrs["timestep"]), xs.unescape(attrs["file"])))
    return sorted(out)


def write_pvd(path: str | Path, entries: list[tuple[float, str]]) -> Path:
    """A ParaView collection: one DataSet per (time s, relative file), rewritten atomically."""
    path = Path(path)
    lines = [
        '<?xml version="1.0"?>',
        '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
        "  <Collection>",
    ]
    for t, f in sorted(entries):
        lines.append(f'    <DataSet timestep="{t:.10g}" group="" part="0" file={xs.quoteattr(f)}/>')
    lines += ["  </Collection>", "</VTKFile>"]
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, path)
    return path


class SnapshotSeries:
    """Numbered ``.vtu`` snapshots in ``folder`` and their ``particles.pvd`` (simulated times).

    ``add(step, time, particles, ids)`` writes ``particles.<step>.vtu`` and rewrites the .pvd
    (an existing entry for the same file, e.g. after a resume, is replaced)."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.pvd = self.folder / PVD_NAME

    def add(self, step: int, time: float, p: ParticleSet, ids: np.ndarray | None = None) -> Path:
        self.folder.mkdir(parents=True, exist_ok=True)
        name = f"particles.{int(step):09d}.vtu"
        write_particles_vtu(self.folder / name, p, ids)
        entries = [(t, f) for t, f in read_pvd(self.pvd) if f != name]
        entries.append((float(time), name))
        write_pvd(self.pvd, entries)
        return self.folder / name

    def entries(self) -> list[tuple[float, Path]]:
        return [(t, self.folder / f) for t, f in read_pvd(self.pvd)]

    def retime(self, time_of_step, up_to_step: int) -> int:
        """Give every snapshot of step ≤ ``up_to_step`` the time ``time_of_step(step)`` (s) in
        the .pvd (an extended fill's snapshots, once its length is known); the count changed."""
        entries, n = [], 0
        for t, f in read_pvd(self.pvd):
            m = re.fullmatch(r"particles\.(\d+)\.vtu", f)
            if m and int(m.group(1)) <= up_to_step:
                t, n = float(time_of_step(int(m.group(1)))), n + 1
            entries.append((t, f))
        if n:
            write_pvd(self.pvd, entries)
        return n


# --------------------------------------------------------------------------- walls


def wall_surface(hopper, n_theta: int = 72) -> tuple[np.ndarray, np.ndarray]:
    """(points (P,3) m, triangles (T,3)) of the wall profile revolved about the z axis."""
    from ..model.geometry import profile_points

    prof = np.array(profile_points(hopper), float)  # (r, z) from the pipe exit up
    th = np.linspace(0.0, 2 * np.pi, n_theta, endpoint=False)
    r, z = prof[:, 0], prof[:, 1]
    pts = np.stack(
        [
            r[:, None] * np.cos(th)[None, :],
            r[:, None] * np.sin(th)[None, :],
            np.broadcast_to(z[:, None], (len(r), n_theta)),
        ],
        axis=-1,
    ).reshape(-1, 3)
    tris = []
    for i in range(len(r) - 1):
        for j in range(n_theta):
            a, b = i * n_theta + j, i * n_theta + (j + 1) % n_theta
            c, d = a + n_theta, b + n_theta
            tris += [(a, b, d), (a, d, c)]
    return pts, np.array(tris, np.int64)


def write_walls(path: str | Path, hopper, n_theta: int = 72) -> Path:
    """The wall surface as a binary STL (``walls.stl``), or ``.vtu`` when the suffix says so."""
    import meshio

    path = Path(path)
    pts, tris = wall_surface(hopper, n_theta)
    fmt = "stl" if path.suffix.lower() == ".stl" else "vtu"
    kw = {"binary": True}
    meshio.write(path, meshio.Mesh(pts, [("triangle", tris)]), file_format=fmt, **kw)
    return path
