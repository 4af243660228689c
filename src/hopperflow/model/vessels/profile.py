"""``profile``: any axisymmetric vessel from its wall profile, a list of (r, z) points (m).

``hopper.profile = [[r0, z0], [r1, z1], …]`` inline, or ``hopper.profile_file`` a CSV of two
columns r, z (m; a header line is allowed; a relative path is taken from the scenario file's
folder). The points run from the orifice up to the top rim; the points a file gives are copied
into ``hopper.profile``, so the resolved scenario.toml holds the vessel itself. The vessel is
*closed* when

- the first point is the orifice: r0 > 0 and it is the lowest point (every z ≥ z0);
- z never decreases along the profile (r(z) single valued: no overhang) and r > 0 everywhere
  (a point on the axis would close the vessel there);
- the profile ends with a vertical segment (r constant, z rising), the fill cylinder the spheres
  are inserted in, and no point lies farther from the axis than it (the domain box is that wide);
- no two segments cross or overlap, and no segment has zero length (a point between two
  segments running the same way along one line is dropped: they are one segment).

A flat annulus run inwards (a ledge facing down, under a neck) is a wall the native and GPU
engines take; the LAMMPS translation refuses it, naming it.

Anything else is refused with the field and the reason. The vessel's coordinates are shifted so
that z = 0 is the foot of the fill cylinder (as the conical hopper's cone–cylinder junction), and
the hopper fields every layer reads are derived: ``cylinder_radius`` = the fill cylinder's r,
``cylinder_height`` = its height, ``outlet_diameter`` = 2 r0, ``outlet_length`` = 0 and
``cone_height`` = the height from the orifice to the fill cylinder's foot (so z_exit is the
orifice plane). Given ones must agree. Each segment is a :class:`~hopperflow.model.walls.Segment`
(cylinder, cone or flat annulus), each convex vertex a rim: every engine represents them.
Volume below z: Σ π Δz (r_a² + r_a r_b + r_b²) / 3 over the segments (frusta).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from ..walls import WallModel, profile_walls
from .conical import number

DERIVED = ("cylinder_radius", "cylinder_height", "outlet_diameter", "outlet_length", "cone_height")


def read_profile_csv(path: str | Path) -> list[tuple[float, float]]:
    """(r, z) rows of a two-column CSV (m); a first line that is not numbers is a header.
    ValueError naming the file and the line otherwise."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise ValueError(f"hopper.profile_file = {str(path)!r}: cannot be read ({err.strerror})") from None
    pts: list[tuple[float, float]] = []
    for k, row in enumerate(csv.reader(text.splitlines()), start=1):
        cells = [c.strip() for c in row if c.strip()]
        if not cells or cells[0].startswith("#"):
            continue
        try:
            if len(cells) != 2:
                raise ValueError
            pts.append((float(cells[0]), float(cells[1])))
        except ValueError:
            if not pts and k == 1:
                continue  # the header
            raise ValueError(
                f"hopper.profile_file = {str(path)!r}, line {k}: expected two numbers r, z (m), got {row!r}"
            ) from None
    return pts


def _cross(ax, ay, bx, by) -> float:
    return ax * by - ay * bx


def _segments_meet(p1, p2, q1, q2) -> bool:
    """Whether the closed segments p1p2 and q1q2 share a point (orientation tests, collinear overlap included)."""

    def orient(a, b, c):
        v = _cross(b[0] - a[0], b[1] - a[1], c[0] - a[0], c[1] - a[1])
        scale = max(abs(b[0] - a[0]) + abs(b[1] - a[1]), 1e-300) * max(abs(c[0] - a[0]) + abs(c[1] - a[1]), 1e-300)
        return 0 if abs(v) <= 1e-12 * scale else (1 if v > 0 else -1)

    def on(a, b, c):  # c on segment ab, given collinear
        return min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])

    o1, o2, o3, o4 = orient(p1, p2, q1), orient(p1, p2, q2), orient(q1, q2, p1), orient(q1, q2, p2)
    if o1 != o2 and o3 != o4 and 0 not in (o1, o2, o3, o4):
        return True
    return (
        (o1 == 0 and on(p1, p2, q1))
        or (o2 == 0 and on(p1, p2, q2))
        or (o3 == 0 and on(q1, q2, p1))
        or (o4 == 0 and on(q1, q2, p2))
    )


def _merge_collinear(pts: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The points without those between two segments running the same way along one line (one
    segment, not two: the LAMMPS translation makes one region per segment)."""
    out = [pts[0]]
    for k in range(1, len(pts) - 1):
        a, b, c = out[-1], pts[k], pts[k + 1]
        d1, d2 = (b[0] - a[0], b[1] - a[1]), (c[0] - b[0], c[1] - b[1])
        if abs(_cross(*d1, *d2)) <= 1e-12 * math.hypot(*d1) * math.hypot(*d2) and d1[0] * d2[0] + d1[1] * d2[1] > 0:
            continue
        out.append(b)
    out.append(pts[-1])
    return out


def check_profile(points) -> list[tuple[float, float]]:
    """The profile as floats, or ValueError naming ``hopper.profile``, the point (0-based) and
    the reason it is not a closed vessel (module docstring)."""
    F = "hopper.profile"
    try:
        pts = [(float(r), float(z)) for r, z in points]
    except (TypeError, ValueError):
        raise ValueError(f"{F}: expected a list of [r, z] pairs (m)") from None
    if len(pts) < 2:
        raise ValueError(f"{F}: {len(pts)} point(s); a vessel needs at least 2 (the orifice and the top)")
    for k, (r, z) in enumerate(pts):
        if not (math.isfinite(r) and math.isfinite(z)):
            raise ValueError(f"{F}: point {k} = ({r:g}, {z:g}) is not finite")
        if r <= 0.0:
            raise ValueError(
                f"{F}: point {k} has r = {r:g} m; every r must be > 0 (a point on the axis closes the vessel there)"
            )
    r0, z0 = pts[0]
    for k in range(1, len(pts)):
        (ra, za), (rb, zb) = pts[k - 1], pts[k]
        if ra == rb and za == zb:
            raise ValueError(f"{F}: points {k - 1} and {k} coincide at ({ra:g}, {za:g}) m (a segment of zero length)")
        if zb < za:
            raise ValueError(
                f"{F}: z falls from {za:g} to {zb:g} m between points {k - 1} and {k}; z must not decrease "
                "from the orifice up (r(z) single valued: an overhang is not a vessel this shape describes)"
            )
    pts = _merge_collinear(pts)
    (ra, za), (rb, zb) = pts[-2], pts[-1]
    if ra != rb:
        raise ValueError(
            f"{F}: the last segment ({ra:g}, {za:g}) → ({rb:g}, {zb:g}) m is not vertical; the profile must end "
            "with the fill cylinder (r constant) the spheres are inserted in"
        )
    R = rb
    if r0 >= R:
        raise ValueError(
            f"{F}: the orifice radius r0 = {r0:g} m is not smaller than the fill cylinder's {R:g} m: the vessel "
            "would be an open tube"
        )
    for k, (r, _z) in enumerate(pts):
        if r > R:
            raise ValueError(
                f"{F}: point {k} has r = {r:g} m, wider than the fill cylinder (r = {R:g} m) at the top; the "
                "fill cylinder must be the widest part of the vessel"
            )
    n = len(pts) - 1
    for i in range(n):
        for j in range(i + 1, n):
            p1, p2, q1, q2 = pts[i], pts[i + 1], pts[j], pts[j + 1]
            if j == i + 1:  # neighbours share a point: they may not fold back onto each other
                d1 = (p2[0] - p1[0], p2[1] - p1[1])
                d2 = (q2[0] - q1[0], q2[1] - q1[1])
                if abs(_cross(*d1, *d2)) <= 1e-12 * math.hypot(*d1) * math.hypot(*d2) and (
                    d1[0] * d2[0] + d1[1] * d2[1] < 0
                ):
                    raise ValueError(f"{F}: segments {i} and {j} fold back onto each other at point {j}")
                continue
            if _segments_meet(p1, p2, q1, q2):
                raise ValueError(f"{F}: the profile crosses itself: segment {i} (points {i}–{i + 1}) meets segment {j}")
    return pts


def resolve(d: dict) -> dict:
    """Read ``profile_file`` into ``profile`` when given, check the profile (:func:`check_profile`)
    and derive the hopper fields from it (module docstring); a given field must agree."""
    pts_in = d.get("profile")
    if d.get("profile_file") is not None:
        from_file = read_profile_csv(d["profile_file"])
        if pts_in is not None and [tuple(map(float, p)) for p in pts_in] != from_file:
            raise ValueError("hopper.profile and hopper.profile_file give different points: give one of them")
        pts_in = from_file
    if pts_in is None:
        raise ValueError("hopper.shape = 'profile' needs hopper.profile = [[r, z], ...] (m) or hopper.profile_file")
    if d.get("cone_angle") is not None:
        raise ValueError("hopper.cone_angle: a profile vessel's walls are its points; leave it out")
    pts = check_profile(pts_in)
    d["profile"] = [list(p) for p in pts]
    z_foot = pts[-2][1]
    derived = {
        "cylinder_radius": pts[-1][0],
        "cylinder_height": pts[-1][1] - z_foot,
        "outlet_diameter": 2.0 * pts[0][0],
        "outlet_length": 0.0,
        "cone_height": z_foot - pts[0][1],
    }
    for key, value in derived.items():
        given = number(d, key)
        if given is not None and not math.isclose(given, value, rel_tol=1e-9, abs_tol=1e-15):
            raise ValueError(
                f"hopper.{key} = {given:g} m disagrees with hopper.profile, which gives {value:.9g} m "
                "(a profile vessel's dimensions come from its points: leave the field out)"
            )
        d[key] = value
    return d


def shifted_points(h) -> list[tuple[float, float]]:
    """The profile (m) shifted so that z = 0 is the foot of the fill cylinder."""
    pts = [(float(r), float(z)) for r, z in h.profile]
    z_foot = pts[-2][1]
    return [(r, z - z_foot) for r, z in pts]


def build(h) -> WallModel:
    """One segment per edge (the last one ``cylinder``; LAMMPS names the others ``w_k``), a rim at
    the orifice and at every convex vertex, the removable cap and the top cover."""
    pts = shifted_points(h)
    names = [f"wall_{k}" for k in range(len(pts) - 2)] + ["cylinder"]
    return profile_walls(pts, names, rim_names={0: "outlet_edge"}, top=h.top_cover)
