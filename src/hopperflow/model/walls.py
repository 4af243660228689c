"""Walls as one geometric model that every backend translates (as HOOMD-blue's ``hoomd/wall.py``).

A :class:`WallModel` is an ordered tuple of immutable wall *elements* of an axisymmetric vessel
(the axis is z). Each element has

- ``gap(x, y, z, r)``: the NumPy signed gap (m) between spheres and the element, with the unit
  normal from the wall to the sphere and a validity mask (the sphere lies in the element's face
  region) — used by tests, measurements and plots;
- ``pack()``: one row of the float array the kernels read (column layout ``W_*`` below);
- a LAMMPS translation (:mod:`hopperflow.engines.lammps.walls`).

Elements:

- :class:`Segment`: the frustum swept by the meridian segment A → B; cylinders (r0 = r1), cones
  and flat annuli (z0 = z1) are all segments. Contact when the particle's projection falls inside
  the segment. The closest point of a surface of revolution lies in the particle's own meridian
  plane, so the 3D contact reduces to a 2D point–segment problem (exact, wall curvature included).
- :class:`Rim`: the circle swept by a *convex* vertex of the profile (the sharp outlet edge, the
  pipe's free lower edge): contact in the vertex's Voronoi wedge. Concave vertices need no element.
- :class:`Disc`: a plane z = c facing up (+1) or down (−1), bounded by a radius.

Builders make models: :func:`hopper_walls` (the scenario's conical–cylindrical hopper with its
outlet pipe), :func:`silo_walls` (a flat-bottomed silo with an orifice), :func:`profile_walls`
(any profile r(z) given as a polyline). A new wall shape is one builder (and, for a new kind of
surface, one element class plus a branch of :func:`_wall_gap`).

The kernel-side functions are :func:`_wall_gap` (the contact gap) and :func:`_wall_reach` (the
distance to an element's closed extent: the neighbour-list candidate rule): scalars in and out,
so the same source compiles with ``numba.njit`` for the CPU and ``numba.cuda.jit(device=True)``
for the GPU (:func:`compile_for`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np

from . import jitcache  # noqa: F401  (before any cache=True kernel: the cache notices inlined sources)

SEGMENT, RIM, DISC = 0, 1, 2
ELEMENT_KINDS = {SEGMENT: "segment", RIM: "rim", DISC: "disc"}  # what the kernels' branches know

# column layout of a packed wall element row
W_TYPE, W_ACTIVE = 0, 1
# SEGMENT: A (r0, z0), unit tangent (tr, tz), length L, inward normal (nr, nz)
W_R0, W_Z0, W_TR, W_TZ, W_LEN, W_NR, W_NZ = 2, 3, 4, 5, 6, 7, 8
# RIM: vertex (rv, zv) in W_R0, W_Z0; tangent of the segment before (W_TR, W_TZ; zero at a free
# end); tangent of the segment after in (W_T2R, W_T2Z)
W_T2R, W_T2Z = 9, 10
# DISC: plane z in W_Z0, facing in W_NZ (+1 up / −1 down), radius in W_R0
N_WALL_COLS = 11

MAX_WALL_ELEMENTS = 16  # a particle's wall-candidate set is a bit mask in an int64


# --------------------------------------------------------------------------- kernel gap (portable)


def _wall_gap(walls, e, x, y, z, r):
    """Signed gap (m) between a sphere (centre x, y, z; radius r) and packed wall element e, and
    the unit normal from the wall to the sphere. valid = False when the sphere is outside the
    element's face region (another element is the closest feature) or farther than r from the
    face's plane. A segment or disc is a thin shell touched from either side: a centre behind
    the face (signed distance s < 0, the side a sphere reaches only round a free end, such as
    the outlet's bottom rim) touches the back face, gap = |s| − r with the normal reversed;
    read as a contact of the front face, it would be an overlap r − s near a whole diameter
    and a push through the wall. Returns (valid, gap, nx, ny, nz)."""
    typ = walls[e, W_TYPE]
    rho = math.sqrt(x * x + y * y)
    if rho > 1e-300:
        erx = x / rho
        ery = y / rho
    else:
        erx = 1.0
        ery = 0.0
    if typ == SEGMENT:
        dr = rho - walls[e, W_R0]
        dz = z - walls[e, W_Z0]
        t = dr * walls[e, W_TR] + dz * walls[e, W_TZ]
        if t < 0.0 or t > walls[e, W_LEN]:
            return False, 0.0, 0.0, 0.0, 0.0
        nr = walls[e, W_NR]
        nz = walls[e, W_NZ]
        s = dr * nr + dz * nz
        if s <= -r:
            return False, 0.0, 0.0, 0.0, 0.0
        if s < 0.0:  # the back face
            return True, -s - r, -nr * erx, -nr * ery, -nz
        return True, s - r, nr * erx, nr * ery, nz
    elif typ == RIM:
        dr = rho - walls[e, W_R0]
        dz = z - walls[e, W_Z0]
        if dr * walls[e, W_TR] + dz * walls[e, W_TZ] < 0.0:
            return False, 0.0, 0.0, 0.0, 0.0
        if dr * walls[e, W_T2R] + dz * walls[e, W_T2Z] >= 0.0:
            return False, 0.0, 0.0, 0.0, 0.0
        dist = math.sqrt(dr * dr + dz * dz)
        if dist <= 1e-300:
            return False, 0.0, 0.0, 0.0, 0.0
        nr = dr / dist
        nz = dz / dist
        return True, dist - r, nr * erx, nr * ery, nz
    elif typ == DISC:
        if rho > walls[e, W_R0]:
            return False, 0.0, 0.0, 0.0, 0.0
        nz = walls[e, W_NZ]
        s = (z - walls[e, W_Z0]) * nz
        if s <= -r:
            return False, 0.0, 0.0, 0.0, 0.0
        if s < 0.0:  # the back face
            return True, -s - r, 0.0, 0.0, -nz
        return True, s - r, 0.0, 0.0, nz
    # an unknown kind never gets here (WallModel.pack and check_packed refuse it): no contact
    return False, 0.0, 0.0, 0.0, 0.0


def _wall_reach(walls, e, x, y, z):
    """Distance (m) from a point (x, y, z) to the *closed* extent of wall element e: to the
    nearest point of the segment's frustum including its end circles, of the rim circle, of the
    disc including its edge. It is 1-Lipschitz in the point, and a sphere of radius r can only
    touch element e (in wall_gap's sense) where wall_reach < r; so a sphere whose centre has
    moved less than skin/2 since a build where wall_reach >= r + skin cannot touch e."""
    rho = math.sqrt(x * x + y * y)
    typ = walls[e, W_TYPE]
    if typ == SEGMENT:
        dr = rho - walls[e, W_R0]
        dz = z - walls[e, W_Z0]
        t = dr * walls[e, W_TR] + dz * walls[e, W_TZ]
        t = min(max(t, 0.0), walls[e, W_LEN])
        pr = dr - t * walls[e, W_TR]
        pz = dz - t * walls[e, W_TZ]
        return math.sqrt(pr * pr + pz * pz)
    elif typ == RIM:
        dr = rho - walls[e, W_R0]
        dz = z - walls[e, W_Z0]
        return math.sqrt(dr * dr + dz * dz)
    elif typ == DISC:
        dr = max(rho - walls[e, W_R0], 0.0)
        dz = z - walls[e, W_Z0]
        return math.sqrt(dr * dr + dz * dz)
    # an unknown kind never gets here (WallModel.pack and check_packed refuse it): never a candidate
    return math.inf


def compile_for(decorator, which: str = "gap"):
    """Compile the wall gap (``which = "gap"``) or the wall reach (``"reach"``: the candidate
    rule) with ``decorator`` (``numba.njit(...)`` or ``numba.cuda.jit(device=True)``)."""
    return decorator({"gap": _wall_gap, "reach": _wall_reach}[which])


_JIT: dict[str, Any] = dict(cache=True, inline="always", error_model="numpy", fastmath=True)
wall_gap = numba.njit(**_JIT)(_wall_gap)
wall_reach = numba.njit(**_JIT)(_wall_reach)


# --------------------------------------------------------------------------- elements (NumPy side)


def _radial(x, y):
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    rho = np.hypot(x, y)
    safe = rho > 1e-300
    erx = np.where(safe, x / np.where(safe, rho, 1.0), 1.0)
    ery = np.where(safe, y / np.where(safe, rho, 1.0), 0.0)
    return rho, erx, ery


def _result(valid, gap, nr, nz, erx, ery):
    n = np.stack([nr * erx, nr * ery, np.broadcast_to(nz, np.shape(gap))], axis=-1)
    return valid, np.where(valid, gap, np.nan), np.where(valid[..., None], n, 0.0)


@dataclass(frozen=True)
class Segment:
    """The frustum swept by the meridian segment (r0, z0) → (r1, z1) (m), facing left of the
    direction of travel (inwards for a profile run upwards)."""

    name: str
    r0: float
    z0: float
    r1: float
    z1: float
    kind: int = field(default=SEGMENT, init=False)

    @property
    def tangent(self) -> tuple[float, float]:
        L = math.hypot(self.r1 - self.r0, self.z1 - self.z0)
        return (self.r1 - self.r0) / L, (self.z1 - self.z0) / L

    def pack(self) -> np.ndarray:
        L = math.hypot(self.r1 - self.r0, self.z1 - self.z0)
        tr, tz = (self.r1 - self.r0) / L, (self.z1 - self.z0) / L
        row = np.zeros(N_WALL_COLS)
        row[[W_TYPE, W_ACTIVE, W_R0, W_Z0, W_TR, W_TZ, W_LEN, W_NR, W_NZ]] = [
            SEGMENT,
            1.0,
            self.r0,
            self.z0,
            tr,
            tz,
            L,
            -tz,
            tr,  # left normal of an upward profile
        ]
        return row

    def gap(self, x, y, z, r):
        """(valid (M,), gap (M,) m, normal (M, 3)) for spheres at (x, y, z) of radius r."""
        rho, erx, ery = _radial(x, y)
        L = math.hypot(self.r1 - self.r0, self.z1 - self.z0)
        tr, tz = (self.r1 - self.r0) / L, (self.z1 - self.z0) / L
        dr, dz = rho - self.r0, np.asarray(z, float) - self.z0
        t = dr * tr + dz * tz
        s = dr * (-tz) + dz * tr
        valid = (t >= 0.0) & (t <= L) & (s > -np.asarray(r, float))
        side = np.where(s < 0.0, -1.0, 1.0)  # a centre behind the face touches the back face (_wall_gap)
        return _result(valid, np.abs(s) - r, -tz * side, tr * side, erx, ery)


@dataclass(frozen=True)
class Rim:
    """The circle swept by the convex profile vertex (r, z) (m); ``before``/``after`` are the unit
    tangents of the segments meeting there ((0, 0) before at a free lower end)."""

    name: str
    r: float
    z: float
    before: tuple[float, float]
    after: tuple[float, float]
    kind: int = field(default=RIM, init=False)

    def pack(self) -> np.ndarray:
        row = np.zeros(N_WALL_COLS)
        row[[W_TYPE, W_ACTIVE, W_R0, W_Z0, W_TR, W_TZ, W_T2R, W_T2Z]] = [
            RIM,
            1.0,
            self.r,
            self.z,
            self.before[0],
            self.before[1],
            self.after[0],
            self.after[1],
        ]
        return row

    def gap(self, x, y, z, r):
        rho, erx, ery = _radial(x, y)
        dr, dz = rho - self.r, np.asarray(z, float) - self.z
        dist = np.hypot(dr, dz)
        valid = (
            ((dr * self.before[0] + dz * self.before[1]) >= 0.0)
            & ((dr * self.after[0] + dz * self.after[1]) < 0.0)
            & (dist > 1e-300)
        )
        safe = np.where(dist > 1e-300, dist, 1.0)
        return _result(valid, dist - r, dr / safe, dz / safe, erx, ery)


@dataclass(frozen=True)
class Disc:
    """The plane z (m) facing up (facing = +1) or down (−1), bounded by ``radius`` (m).
    ``removable``: the bottom cap, closed while filling and removed at the release."""

    name: str
    z: float
    radius: float
    facing: float = 1.0
    removable: bool = False
    kind: int = field(default=DISC, init=False)

    def pack(self) -> np.ndarray:
        row = np.zeros(N_WALL_COLS)
        row[[W_TYPE, W_ACTIVE, W_R0, W_Z0, W_NZ]] = [DISC, 1.0, self.radius, self.z, self.facing]
        return row

    def gap(self, x, y, z, r):
        rho, erx, ery = _radial(x, y)
        s = (np.asarray(z, float) - self.z) * self.facing
        valid = (rho <= self.radius) & (s > -np.asarray(r, float))
        side = np.where(s < 0.0, -1.0, 1.0)  # the back face (_wall_gap)
        return _result(valid, np.abs(s) - r, 0.0, self.facing * side, erx, ery)


WallElement = Segment | Rim | Disc


@dataclass
class WallSet:
    """Packed wall elements for the kernels (``elements`` (n, N_WALL_COLS)), their names and
    the row of the removable bottom cap (−1: none)."""

    elements: np.ndarray
    names: list[str]
    cap_index: int

    def set_cap(self, closed: bool) -> None:
        if self.cap_index >= 0:
            self.elements[self.cap_index, W_ACTIVE] = 1.0 if closed else 0.0

    @property
    def cap_closed(self) -> bool:
        return self.cap_index >= 0 and bool(self.elements[self.cap_index, W_ACTIVE] > 0.5)


@dataclass(frozen=True)
class WallModel:
    """An axisymmetric vessel: its elements and its profile polyline ``outline`` [(r, z), …] (m)
    from the lowest point up (used for the wall radius r(z), plots and the domain box)."""

    elements: tuple[WallElement, ...]
    outline: tuple[tuple[float, float], ...] = ()

    @property
    def names(self) -> list[str]:
        return [e.name for e in self.elements]

    def element(self, name: str) -> WallElement:
        return self.elements[self.names.index(name)]

    def pack(self) -> WallSet:
        """The rows the kernels read; ValueError for more than MAX_WALL_ELEMENTS elements or an
        element of a kind the kernels do not know (never silently taken for another kind)."""
        if len(self.elements) > MAX_WALL_ELEMENTS:
            raise ValueError(f"{len(self.elements)} wall elements: at most {MAX_WALL_ELEMENTS} are supported")
        for e in self.elements:
            if not isinstance(e, (Segment, Rim, Disc)):
                raise ValueError(
                    f"wall element {getattr(e, 'name', '?')!r} is a {type(e).__name__}: the engines know "
                    f"{', '.join(ELEMENT_KINDS.values())} elements (a new kind of surface needs its branch in "
                    "_wall_gap and _wall_reach, and its LAMMPS translation)"
                )
        rows = [e.pack() for e in self.elements]
        cap = next((k for k, e in enumerate(self.elements) if isinstance(e, Disc) and e.removable), -1)
        packed = WallSet(np.vstack(rows) if rows else np.zeros((0, N_WALL_COLS)), self.names, cap)
        check_packed(packed.elements, packed.names)
        return packed

    def gap(self, x, y, z, r, *, include_removable: bool = True):
        """Smallest valid gap (m) over the elements, per sphere (NaN where none is valid)."""
        best = np.full(np.shape(np.asarray(x, float)), np.nan)
        for e in self.elements:
            if not include_removable and isinstance(e, Disc) and e.removable:
                continue
            valid, g, _ = e.gap(x, y, z, r)
            best = np.where(valid & ~(g >= best), g, best)
        return best

    def radius_at(self, z) -> np.ndarray:
        """Wall radius r(z) (m) of the profile, piecewise linear in z (clamped at its ends)."""
        prof = np.asarray(self.outline, float)
        return np.interp(z, prof[:, 1], prof[:, 0])

    def bounds(self, margin: float) -> np.ndarray:
        """Domain box [[xlo, xhi], [ylo, yhi], [zlo, zhi]] (m) around the outline plus ``margin``."""
        prof = np.asarray(self.outline, float)
        R = float(prof[:, 0].max())
        return np.array(
            [
                [-R - margin, R + margin],
                [-R - margin, R + margin],
                [float(prof[:, 1].min()) - margin, float(prof[:, 1].max()) + margin],
            ]
        )


def check_packed(elements: np.ndarray, names=None) -> None:
    """ValueError naming the row of a packed wall array whose kind (column W_TYPE) the kernels do
    not know, or whose shape is not (n ≤ MAX_WALL_ELEMENTS, N_WALL_COLS): every engine checks
    the array it is given before the first step."""
    a = np.asarray(elements)
    if a.ndim != 2 or a.shape[1] != N_WALL_COLS or a.shape[0] > MAX_WALL_ELEMENTS:
        raise ValueError(f"packed walls of shape {a.shape}: expected (n <= {MAX_WALL_ELEMENTS}, {N_WALL_COLS})")
    for k, kind in enumerate(a[:, W_TYPE]):
        if kind not in ELEMENT_KINDS:
            name = names[k] if names is not None and k < len(names) else f"row {k}"
            raise ValueError(
                f"wall element {name!r} has kind {kind:g}: the kernels know "
                + ", ".join(f"{v} ({c})" for c, v in ELEMENT_KINDS.items())
            )


# --------------------------------------------------------------------------- builders


def profile_walls(points, names, *, rim_names=None, cap: bool = True, top: bool = False) -> WallModel:
    """Walls of the profile r(z) given as a polyline ``points`` [(r, z), …] from the lowest point
    up (m): one :class:`Segment` per edge (``names``), a :class:`Rim` at the lower free end and at
    every convex vertex (``rim_names``: {vertex index: name}), a removable bottom cap disc at the
    lowest point (``cap``) and a downward top cover at the highest (``top``)."""
    pts = [(float(r), float(z)) for r, z in points]
    elems: list[WallElement] = []
    tangents = []
    for k in range(len(pts) - 1):
        seg = Segment(names[k], *pts[k], *pts[k + 1])
        elems.append(seg)
        tangents.append(seg.tangent)
    rim_names = rim_names or {}
    for k in range(len(pts) - 1):
        prev_t = tangents[k - 1] if k > 0 else (0.0, 0.0)
        next_t = tangents[k]
        if k > 0:
            cross = prev_t[0] * next_t[1] - prev_t[1] * next_t[0]
            if cross >= 0.0:  # concave (or straight): covered by the two segments
                continue
        name = rim_names.get(k, "pipe_exit_edge" if k == 0 else f"edge_{k}")
        elems.append(Rim(name, pts[k][0], pts[k][1], prev_t, next_t))
    if cap:
        elems.append(Disc("bottom_cap", pts[0][1], pts[0][0], 1.0, removable=True))
    if top:
        elems.append(Disc("top_cover", pts[-1][1], pts[-1][0], -1.0))
    return WallModel(tuple(elems), tuple(pts))


def hopper_points(h) -> list[tuple[float, float]]:
    """The profile (r, z) of a :class:`hopperflow.model.scenario.Hopper` from the pipe exit up to the
    cylinder top (m): outlet pipe → cone → cylinder."""
    rmin, rmax = h.outlet_radius, h.cylinder_radius
    pts = []
    if h.outlet_length > 0:
        pts.append((rmin, h.z_exit))
    pts.append((rmin, -h.cone_height))
    pts.append((rmax, 0.0))
    pts.append((rmax, h.cylinder_height))
    return pts


def hopper_walls(h) -> WallModel:
    """The conical–cylindrical hopper with its outlet pipe (scenario section ``hopper``)."""
    names = (["outlet_pipe"] if h.outlet_length > 0 else []) + [
        "cone" if h.cone_height > 0 else "flat_bottom",
        "cylinder",
    ]
    pts = hopper_points(h)
    rims = {k: "outlet_edge" for k in range(1, len(pts))}
    return profile_walls(pts, names, rim_names=rims, top=h.top_cover)


def silo_walls(radius: float, height: float, outlet_diameter: float, *, top_cover: bool = True) -> WallModel:
    """A flat-bottomed cylindrical silo of ``radius`` and ``height`` (m) with a central orifice of
    ``outlet_diameter`` (m) in its floor z = 0: floor annulus, cylinder, the orifice's sharp edge
    (a rim), the removable cap over the orifice and the top cover."""
    if not 0.0 < outlet_diameter < 2.0 * radius:
        raise ValueError(f"outlet_diameter = {outlet_diameter:g} m must be in (0, {2 * radius:g}) m")
    pts = [(0.5 * outlet_diameter, 0.0), (radius, 0.0), (radius, height)]
    return profile_walls(pts, ["flat_bottom", "cylinder"], rim_names={0: "outlet_edge"}, top=top_cover)
