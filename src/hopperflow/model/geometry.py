"""Hopper geometry: volumes, the wall radius r(z) and the domain box of a
:class:`~hopperflow.model.scenario.Hopper` (closed forms for the conical hopper, the vessel's
outline polyline for every other shape: :func:`outline_volume_below`, :func:`outline_radius_at`); the walls themselves are the element model of
:mod:`hopperflow.model.walls` (re-exported here: ``build_walls``, ``profile_points`` and the ``W_*``
column layout of the packed elements).
"""

from __future__ import annotations

import math

import numpy as np

from .scenario import Hopper
from .vessels import vessel_walls
from .walls import (  # noqa: F401  (the packed layout, re-exported)
    DISC,
    MAX_WALL_ELEMENTS,
    N_WALL_COLS,
    RIM,
    SEGMENT,
    W_ACTIVE,
    W_LEN,
    W_NR,
    W_NZ,
    W_R0,
    W_T2R,
    W_T2Z,
    W_TR,
    W_TYPE,
    W_TZ,
    W_Z0,
    WallSet,
    hopper_points,
    hopper_walls,
)


def profile_points(h: Hopper) -> list[tuple[float, float]]:
    """The wall profile (r, z) from the lowest point (the pipe exit) up to the top (m): the
    outline of the vessel ``h.shape`` (:func:`hopperflow.model.vessels.vessel_walls`)."""
    return [(float(p[0]), float(p[1])) for p in vessel_walls(h).outline] or hopper_points(h)


def build_walls(h: Hopper) -> WallSet:
    """The vessel's packed wall elements (:func:`hopperflow.model.vessels.vessel_walls`)."""
    return vessel_walls(h).pack()


# --------------------------------------------------------------------------- volumes


def frustum_volume(r0: float, r1: float, height: float) -> float:
    """Volume of a conical frustum, π h (r0² + r0 r1 + r1²) / 3 (m³)."""
    return math.pi * height * (r0 * r0 + r0 * r1 + r1 * r1) / 3.0


def _closed_form(h: Hopper) -> bool:
    """Whether the vessel is the conical hopper (the closed forms below); other vessels'
    volumes and radii come from their outline (exact for a polyline profile)."""
    return (h.shape or "conical") == "conical"


def outline_radius_at(outline, z: float) -> float:
    """Wall radius (m) of a profile polyline [(r, z), …] (from its lowest point up, z never
    decreasing) at height z: linear along the segment containing z (at a flat annulus, the
    segment below it); NaN outside the profile's z range."""
    pts = [(float(r), float(zz)) for r, zz in outline]
    if not pts or z < pts[0][1] or z > pts[-1][1]:
        return math.nan
    for (ra, za), (rb, zb) in zip(pts, pts[1:]):
        if za <= z <= zb and zb > za:
            return ra + (z - za) / (zb - za) * (rb - ra)
    return pts[0][0]


def outline_volume_below(outline, z: float) -> float:
    """Volume (m³) enclosed by the surface of revolution of a profile polyline [(r, z), …]
    between its lowest point and height z: Σ π Δz (r_a² + r_a r_b + r_b²) / 3 over the segment
    parts below z (frusta; a flat annulus adds nothing)."""
    pts = [(float(r), float(zz)) for r, zz in outline]
    v = 0.0
    for (ra, za), (rb, zb) in zip(pts, pts[1:]):
        if zb <= za or z <= za:
            continue
        top = min(z, zb)
        rt = ra + (top - za) / (zb - za) * (rb - ra)
        v += frustum_volume(ra, rt, top - za)
    return v


def wall_radius_at(h: Hopper, z: float) -> float:
    """Inner radius of the hopper at height z (m); NaN outside [z_exit, top]."""
    if not _closed_form(h):
        return outline_radius_at(vessel_walls(h).outline, z)
    if z < h.z_exit or z > h.cylinder_height:
        return math.nan
    if z <= -h.cone_height:
        return h.outlet_radius
    if z <= 0.0:
        f = (z + h.cone_height) / h.cone_height if h.cone_height > 0 else 1.0
        return h.outlet_radius + f * (h.cylinder_radius - h.outlet_radius)
    return h.cylinder_radius


def volume_below(h: Hopper, z: float) -> float:
    """Volume of the hopper between the pipe exit and height z (m³)."""
    z = min(max(z, h.z_exit), h.cylinder_height)
    if not _closed_form(h):
        return outline_volume_below(vessel_walls(h).outline, z)
    rmin, rmax = h.outlet_radius, h.cylinder_radius
    zc = -h.cone_height
    v = math.pi * rmin * rmin * (min(z, zc) - h.z_exit)
    if z > zc and h.cone_height > 0:
        v += frustum_volume(rmin, wall_radius_at(h, min(z, 0.0)), min(z, 0.0) - zc)
    if z > 0.0:
        v += math.pi * rmax * rmax * z
    return v


def total_volume(h: Hopper) -> float:
    return volume_below(h, h.cylinder_height)


def box_bounds(h: Hopper) -> np.ndarray:
    """Domain box [[xlo, xhi], [ylo, yhi], [zlo, zhi]] (m); particles leaving it are removed."""
    m, R = h.box_margin, h.cylinder_radius
    return np.array([[-R - m, R + m], [-R - m, R + m], [h.z_exit - m, h.cylinder_height + m]])
