"""The hopper as analytic surfaces of revolution, packed into plain arrays for the kernels.

The wall is an axisymmetric profile r(z): a polyline in the meridian half-plane (r, z) running
from the pipe exit up to the top of the cylinder (outlet pipe → cone → cylinder), plus two
discs (the bottom cap, removed at release, and the top cover). Because the closest point of a
surface of revolution to a particle lies in the particle's own meridian plane, the 3D contact
reduces to a 2D point–segment problem (exact, including wall curvature in the distance).

Wall elements (one row of ``WallSet.elements`` each, see the ``W_*`` column indices):

- SEGMENT: the frustum swept by segment A→B; contact when the particle's projection falls
  inside the segment. Cylinders (r0 = r1), cones and flat annuli (z0 = z1) are all segments.
- RIM: the circle swept by a *convex* vertex of the profile (the sharp outlet edge where the cone
  meets the pipe, and the pipe's free lower edge); contact when the particle is in the vertex's
  Voronoi wedge, i.e. beyond the end of the segment before it and before the start of the one
  after it. Concave vertices (cone–cylinder junction) need no element: a sphere there touches
  the two segments, each contact with its own history.
- DISC: a plane z = c facing up (+1) or down (−1), bounded by radius R.

Each element is one wall contact with its own tangential history slot per particle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .scenario import Hopper

SEGMENT, RIM, DISC = 0, 1, 2

# column layout of a wall element row
W_TYPE, W_ACTIVE = 0, 1
# SEGMENT: A (r0, z0), unit tangent (tr, tz), length L, inward normal (nr, nz)
W_R0, W_Z0, W_TR, W_TZ, W_LEN, W_NR, W_NZ = 2, 3, 4, 5, 6, 7, 8
# RIM: vertex (rv, zv) in W_R0, W_Z0; tangent of the segment before (W_TR, W_TZ; zero at a free
# end); tangent of the segment after in (W_T2R, W_T2Z)
W_T2R, W_T2Z = 9, 10
# DISC: plane z in W_Z0, facing in W_NZ (+1 up / −1 down), radius in W_R0
N_WALL_COLS = 11

MAX_WALL_ELEMENTS = 16  # a particle's wall-candidate set is a bit mask in an int64


@dataclass
class WallSet:
    """Packed wall elements and their names (``elements`` has shape (n, N_WALL_COLS))."""

    elements: np.ndarray
    names: list[str]
    cap_index: int

    def set_cap(self, closed: bool) -> None:
        self.elements[self.cap_index, W_ACTIVE] = 1.0 if closed else 0.0

    @property
    def cap_closed(self) -> bool:
        return bool(self.elements[self.cap_index, W_ACTIVE] > 0.5)


def profile_points(h: Hopper) -> list[tuple[float, float]]:
    """The wall profile (r, z) from the pipe exit up to the cylinder top (m)."""
    rmin, rmax = h.outlet_radius, h.cylinder_radius
    pts = []
    if h.outlet_length > 0:
        pts.append((rmin, h.z_exit))
    pts.append((rmin, -h.cone_height))
    pts.append((rmax, 0.0))
    pts.append((rmax, h.cylinder_height))
    return pts


def build_walls(h: Hopper) -> WallSet:
    pts = profile_points(h)
    rows: list[np.ndarray] = []
    names: list[str] = []
    seg_names = (["outlet_pipe"] if h.outlet_length > 0 else []) + [
        "cone" if h.cone_height > 0 else "flat_bottom",
        "cylinder",
    ]
    tangents = []
    for k in range(len(pts) - 1):
        (r0, z0), (r1, z1) = pts[k], pts[k + 1]
        L = math.hypot(r1 - r0, z1 - z0)
        tr, tz = (r1 - r0) / L, (z1 - z0) / L
        row = np.zeros(N_WALL_COLS)
        row[[W_TYPE, W_ACTIVE, W_R0, W_Z0, W_TR, W_TZ, W_LEN, W_NR, W_NZ]] = [
            SEGMENT, 1.0, r0, z0, tr, tz, L, -tz, tr,  # left normal of an upward profile
        ]
        rows.append(row)
        names.append(seg_names[k])
        tangents.append((tr, tz))
    # convex vertices: the lower free end, and interior vertices where the profile turns right
    for k in range(len(pts) - 1):
        prev_t = tangents[k - 1] if k > 0 else (0.0, 0.0)
        next_t = tangents[k]
        if k > 0:
            cross = prev_t[0] * next_t[1] - prev_t[1] * next_t[0]
            if cross >= 0.0:  # concave (or straight): covered by the two segments
                continue
        row = np.zeros(N_WALL_COLS)
        row[[W_TYPE, W_ACTIVE, W_R0, W_Z0, W_TR, W_TZ, W_T2R, W_T2Z]] = [
            RIM, 1.0, pts[k][0], pts[k][1], prev_t[0], prev_t[1], next_t[0], next_t[1],
        ]
        rows.append(row)
        names.append("outlet_edge" if k > 0 else "pipe_exit_edge")
    # bottom cap (closed while filling) and top cover
    cap = np.zeros(N_WALL_COLS)
    cap[[W_TYPE, W_ACTIVE, W_R0, W_Z0, W_NZ]] = [DISC, 1.0, pts[0][0], pts[0][1], 1.0]
    rows.append(cap)
    names.append("bottom_cap")
    cap_index = len(rows) - 1
    if h.top_cover:
        top = np.zeros(N_WALL_COLS)
        top[[W_TYPE, W_ACTIVE, W_R0, W_Z0, W_NZ]] = [DISC, 1.0, h.cylinder_radius, h.cylinder_height, -1.0]
        rows.append(top)
        names.append("top_cover")
    assert len(rows) <= MAX_WALL_ELEMENTS
    return WallSet(np.vstack(rows), names, cap_index)


# --------------------------------------------------------------------------- volumes


def frustum_volume(r0: float, r1: float, height: float) -> float:
    """Volume of a conical frustum, π h (r0² + r0 r1 + r1²) / 3 (m³)."""
    return math.pi * height * (r0 * r0 + r0 * r1 + r1 * r1) / 3.0


def wall_radius_at(h: Hopper, z: float) -> float:
    """Inner radius of the hopper at height z (m); NaN outside [z_exit, top]."""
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
