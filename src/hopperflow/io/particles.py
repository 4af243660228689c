"""Particle sets in and out: hopperflow's own bed files (NPZ), CSV, LAMMPS data (atom style
sphere), LAMMPS dump text and legacy VTK (both open in ParaView and OVITO). SI units."""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .files import atomic_write


class ParticleFileError(ValueError):
    """A particle file that cannot be read: the message names the file, the line and the field."""


@dataclass
class ParticleSet:
    """Spheres: positions (N,3) m, velocities (N,3) m/s, angular velocities (N,3) rad/s,
    diameters (N,) m, densities (N,) kg/m³. ``extra`` may carry engine state (contact history)."""

    positions: np.ndarray
    diameters: np.ndarray
    densities: np.ndarray
    # None (the default) becomes zeros in __post_init__, so afterwards both are always arrays
    velocities: np.ndarray = None  # type: ignore[assignment]
    omegas: np.ndarray = None  # type: ignore[assignment]
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        n = len(self.positions)
        self.positions = np.ascontiguousarray(self.positions, dtype=np.float64).reshape(n, 3)
        self.diameters = np.ascontiguousarray(self.diameters, dtype=np.float64).reshape(n)
        self.densities = np.broadcast_to(np.asarray(self.densities, dtype=np.float64), (n,)).copy()
        self.velocities = (
            np.zeros((n, 3)) if self.velocities is None else np.asarray(self.velocities, float).reshape(n, 3)
        )
        self.omegas = np.zeros((n, 3)) if self.omegas is None else np.asarray(self.omegas, float).reshape(n, 3)

    def __len__(self) -> int:
        return len(self.positions)

    @property
    def masses(self) -> np.ndarray:
        return self.densities * np.pi / 6.0 * self.diameters**3

    def select(self, mask: np.ndarray) -> ParticleSet:
        return ParticleSet(
            self.positions[mask],
            self.diameters[mask],
            self.densities[mask],
            self.velocities[mask],
            self.omegas[mask],
        )


# --------------------------------------------------------------------------- bed files (npz)


def save_bed(path: str | Path, p: ParticleSet, **meta) -> None:
    """hopperflow's own bed: all particle arrays plus any engine state in ``p.extra``."""
    arrays: dict[str, Any] = {  # Any: numpy stubs type savez **kwds against allow_pickle
        "positions": p.positions,
        "velocities": p.velocities,
        "omegas": p.omegas,
        "diameters": p.diameters,
        "densities": p.densities,
    }
    for k, v in p.extra.items():
        arrays[f"extra_{k}"] = np.asarray(v)
    for k, v in meta.items():
        arrays[f"meta_{k}"] = np.asarray(v)
    atomic_write(path, lambda tmp: np.savez_compressed(tmp, **arrays), suffix=".tmp.npz")


BED_ARRAYS = ("positions", "diameters", "densities", "velocities", "omegas")


def load_bed(path: str | Path) -> ParticleSet:
    """A bed written by :func:`save_bed`; ParticleFileError names the file and what is wrong."""
    import zipfile

    path = Path(path)
    if not zipfile.is_zipfile(path):
        raise ParticleFileError(
            f"{path}: not an .npz archive (an empty, truncated or other kind of file); a bed .npz is "
            "written by hopperflow run (bed.npz) or numpy.savez with arrays " + ", ".join(BED_ARRAYS)
        )
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in BED_ARRAYS if k not in z.files]
            if missing:
                raise ParticleFileError(f"{path}: not a hopperflow bed: missing array(s) {', '.join(missing)}")
            extra = {k[6:]: z[k] for k in z.files if k.startswith("extra_")}
            p = ParticleSet(z["positions"], z["diameters"], z["densities"], z["velocities"], z["omegas"])
            p.extra = extra
            return p
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as err:
        if isinstance(err, ParticleFileError):
            raise
        raise ParticleFileError(f"{path}: damaged .npz archive ({type(err).__name__}: {err})") from None


# --------------------------------------------------------------------------- CSV


def read_csv(path: str | Path, default_density: float) -> ParticleSet:
    """CSV with a header naming at least x, y, z, diameter (m); optional vx, vy, vz (m/s),
    density (kg/m³)."""
    path = Path(path)
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames is None:
            raise ParticleFileError(f"{path}: empty file; expected a header x,y,z,diameter[,vx,vy,vz]")
        names = [n.strip() for n in reader.fieldnames]
        missing = [c for c in ("x", "y", "z", "diameter") if c not in names]
        if missing:
            raise ParticleFileError(f"{path}, line 1: missing column(s) {', '.join(missing)}")
        rows = []
        has_v = all(c in names for c in ("vx", "vy", "vz"))
        for lineno, row in enumerate(reader, start=2):
            row = {k.strip(): v for k, v in row.items() if k is not None}
            try:
                vals = [float(row[c]) for c in ("x", "y", "z", "diameter")]
                vals += [float(row[c]) for c in ("vx", "vy", "vz")] if has_v else [0.0, 0.0, 0.0]
                vals.append(float(row["density"]) if row.get("density") not in (None, "") else default_density)
            except (TypeError, ValueError) as err:
                raise ParticleFileError(f"{path}, line {lineno}: {err}") from None
            if vals[3] <= 0:
                raise ParticleFileError(f"{path}, line {lineno}: diameter = {vals[3]} must be > 0")
            rows.append(vals)
    if not rows:
        raise ParticleFileError(f"{path}: no particles")
    a = np.array(rows)
    return ParticleSet(a[:, 0:3], a[:, 3], a[:, 7], a[:, 4:7])


def write_csv(path: str | Path, p: ParticleSet) -> None:
    a = np.column_stack([p.positions, p.diameters, p.velocities, p.densities])
    np.savetxt(path, a, delimiter=",", header="x,y,z,diameter,vx,vy,vz,density", comments="", fmt="%.10g")


# --------------------------------------------------------------------------- LAMMPS data


def write_lammps_data(path: str | Path, p: ParticleSet, box: np.ndarray, title: str = "hopperflow") -> None:
    """LAMMPS data file, atom style sphere: ``id type diameter density x y z``, plus Velocities."""
    n = len(p)
    lines = [f"# {title}", "", f"{n} atoms", "1 atom types", ""]
    for k, ax in enumerate("xyz"):
        lines.append(f"{box[k, 0]:.10g} {box[k, 1]:.10g} {ax}lo {ax}hi")
    lines += ["", "Atoms # sphere", ""]
    for i in range(n):
        x, y, z = p.positions[i]
        lines.append(f"{i + 1} 1 {p.diameters[i]:.12g} {p.densities[i]:.12g} {x:.12g} {y:.12g} {z:.12g}")
    lines += ["", "Velocities", ""]
    for i in range(n):
        v, w = p.velocities[i], p.omegas[i]
        lines.append(f"{i + 1} {v[0]:.12g} {v[1]:.12g} {v[2]:.12g} {w[0]:.12g} {w[1]:.12g} {w[2]:.12g}")
    Path(path).write_text("\n".join(lines) + "\n")


def read_lammps_data(path: str | Path) -> ParticleSet:
    """Read a LAMMPS data file of atom style sphere (``id type diameter density x y z``)."""
    path = Path(path)
    text = path.read_text().splitlines()
    natoms = None
    atoms: dict[int, list[float]] = {}
    vels: dict[int, list[float]] = {}
    section = None
    for lineno, raw in enumerate(text, start=1):
        line = raw.split("#", 1)[0].strip() if not raw.strip().startswith("Atoms") else raw.strip()
        if not line:
            continue
        if line.endswith("atoms") and natoms is None and section is None:
            natoms = int(line.split()[0])
            continue
        head = line.split()[0]
        if head in ("Atoms", "Velocities", "Masses", "Bonds", "Angles"):
            section = head
            if head == "Atoms" and "#" in raw and "sphere" not in raw:
                raise ParticleFileError(f"{path}, line {lineno}: atom style must be sphere, got '{raw.strip()}'")
            continue
        if section == "Atoms":
            f = line.split()
            if len(f) not in (7, 10):  # id type diameter density x y z [ix iy iz]
                raise ParticleFileError(
                    f"{path}, line {lineno}: {len(f)} columns; atom style sphere has 7 "
                    "('id type diameter density x y z') or 10 (with image flags ix iy iz)"
                )
            try:
                atoms[int(f[0])] = [float(f[2]), float(f[3]), float(f[4]), float(f[5]), float(f[6])]
            except (IndexError, ValueError):
                raise ParticleFileError(
                    f"{path}, line {lineno}: expected 'id type diameter density x y z' (atom style sphere)"
                ) from None
        elif section == "Velocities":
            f = line.split()
            try:
                vels[int(f[0])] = [float(v) for v in f[1:7]]
            except ValueError:
                raise ParticleFileError(f"{path}, line {lineno}: expected 'id vx vy vz wx wy wz'") from None
    if not atoms:
        raise ParticleFileError(f"{path}: no Atoms section found")
    if natoms is not None and natoms != len(atoms):
        raise ParticleFileError(f"{path}: header says {natoms} atoms, the Atoms section has {len(atoms)}")
    ids = sorted(atoms)
    a = np.array([atoms[i] for i in ids])
    v = np.array([(vels.get(i, [0.0] * 6) + [0.0] * 6)[:6] for i in ids])
    return ParticleSet(a[:, 2:5], a[:, 0], a[:, 1], v[:, 0:3], v[:, 3:6])


def read_particles(path: str | Path, default_density: float) -> ParticleSet:
    """A bed from a run (``bed.npz``), a CSV, or a LAMMPS data file, by extension/content."""
    path = Path(path)
    if not path.is_file():
        raise ParticleFileError(f"{path}: no such file")
    if path.suffix == ".npz":
        return load_bed(path)
    if path.suffix.lower() == ".csv":
        return read_csv(path, default_density)
    return read_lammps_data(path)


# --------------------------------------------------------------------------- dumps


def write_lammps_dump(path: str | Path, p: ParticleSet, box: np.ndarray, timestep: int = 0, time: float = 0.0) -> None:
    """LAMMPS dump text (ITEM: ATOMS id type x y z vx vy vz radius diameter mass), OVITO-readable."""
    n = len(p)
    head = [
        "ITEM: TIME",
        f"{time:.10g}",
        "ITEM: TIMESTEP",
        str(timestep),
        "ITEM: NUMBER OF ATOMS",
        str(n),
        "ITEM: BOX BOUNDS ff ff ff",
    ]
    head += [f"{box[k, 0]:.10g} {box[k, 1]:.10g}" for k in range(3)]
    head.append("ITEM: ATOMS id type x y z vx vy vz wx wy wz radius diameter mass")
    a = np.column_stack(
        [
            np.arange(1, n + 1),
            np.ones(n),
            p.positions,
            p.velocities,
            p.omegas,
            0.5 * p.diameters,
            p.diameters,
            p.masses,
        ]
    )
    with open(path, "w") as fh:
        fh.write("\n".join(head) + "\n")
        np.savetxt(fh, a, fmt=["%d", "%d"] + ["%.9g"] * 12)


def set_dump_time(path: str | Path, time: float) -> None:
    """Rewrite the ``ITEM: TIME`` value (s) of a dump written by :func:`write_lammps_dump`."""
    from .files import atomic_write_text

    path = Path(path)
    lines = path.read_text().split("\n")
    if len(lines) < 2 or lines[0] != "ITEM: TIME":
        raise ParticleFileError(f"{path}: no ITEM: TIME block at the top")
    lines[1] = f"{time:.10g}"
    atomic_write_text(path, "\n".join(lines))


@dataclass
class LammpsDump:
    """One frame of a LAMMPS dump text file: the spheres sorted by ``ids`` (1-based), the
    header's ``timestep`` and simulated ``time`` (s; NaN without an ``ITEM: TIME`` block)."""

    particles: ParticleSet
    ids: np.ndarray
    timestep: int
    time: float


_OMEGA_COLUMNS = (("omegax", "omegay", "omegaz"), ("wx", "wy", "wz"))  # LAMMPS's names, then ours


def read_lammps_dump(path: str | Path) -> LammpsDump:
    """A single-frame ``ITEM: ATOMS`` dump: :func:`write_lammps_dump`'s (``… wx wy wz radius
    diameter mass``) or LAMMPS's own ``dump custom`` / ``write_dump`` (``… omegax omegay omegaz …``).
    Needs the columns id, x, y, z and diameter (m); velocities (m/s) and angular velocities (rad/s)
    default to 0, densities (kg/m³) come from ``mass`` (NaN without it). ParticleFileError names
    the file and what is missing."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as err:
        raise ParticleFileError(f"{path}: LAMMPS dump missing ({err})") from None

    def item(name: str) -> str | None:
        k = next((i for i, s in enumerate(lines) if s.strip() == f"ITEM: {name}"), None)
        return lines[k + 1].strip() if k is not None and k + 1 < len(lines) else None

    k = next((i for i, s in enumerate(lines) if s.startswith("ITEM: ATOMS")), None)
    if k is None:
        raise ParticleFileError(f"{path}: not a LAMMPS dump (no 'ITEM: ATOMS' line)")
    cols = lines[k].split()[2:]
    missing = [c for c in ("id", "x", "y", "z", "diameter") if c not in cols]
    if missing:
        raise ParticleFileError(f"{path}, line {k + 1}: missing column(s) {', '.join(missing)}")
    t, step = item("TIME"), item("TIMESTEP")
    body = [s for s in lines[k + 1 :] if s.strip()]
    a = np.loadtxt(body, ndmin=2) if body else np.zeros((0, len(cols)))
    c = {name: a[:, i] for i, name in enumerate(cols)}
    order = np.argsort(c["id"], kind="stable")
    n = len(order)

    def vec(names) -> np.ndarray:
        return np.column_stack([c[x] for x in names])[order] if all(x in c for x in names) else np.zeros((n, 3))

    om = next((vec(names) for names in _OMEGA_COLUMNS if all(x in c for x in names)), np.zeros((n, 3)))
    d = c["diameter"][order]
    rho = c["mass"][order] / (np.pi / 6.0 * d**3) if "mass" in c else np.full(n, np.nan)
    p = ParticleSet(vec(("x", "y", "z")), d, rho, vec(("vx", "vy", "vz")), om)
    return LammpsDump(
        p,
        c["id"][order].astype(np.int64),
        int(step) if step is not None else 0,
        float(t) if t is not None else float("nan"),
    )


def write_vtk(path: str | Path, p: ParticleSet) -> None:
    """Legacy VTK POLYDATA (ASCII) with vertex cells and point data: diameter, radius, velocity,
    angular_velocity, speed. ParaView: apply a Glyph filter (sphere, scale by diameter)."""
    n = len(p)
    out = ["# vtk DataFile Version 3.0", "hopperflow particles", "ASCII", "DATASET POLYDATA", f"POINTS {n} double"]
    out += [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in p.positions]
    out.append(f"VERTICES {n} {2 * n}")
    out += [f"1 {i}" for i in range(n)]
    out.append(f"POINT_DATA {n}")
    for name, arr in (
        ("diameter", p.diameters),
        ("radius", 0.5 * p.diameters),
        ("speed", np.linalg.norm(p.velocities, axis=1)),
        ("mass", p.masses),
    ):
        out += [f"SCALARS {name} double 1", "LOOKUP_TABLE default"]
        out += [f"{v:.9g}" for v in arr]
    for name, arr in (("velocity", p.velocities), ("angular_velocity", p.omegas)):
        out.append(f"VECTORS {name} double")
        out += [f"{a:.9g} {b:.9g} {c:.9g}" for a, b, c in arr]
    Path(path).write_text("\n".join(out) + "\n")
