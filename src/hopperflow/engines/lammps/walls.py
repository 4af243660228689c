"""The wall model (:mod:`hopperflow.model.walls`) translated into LAMMPS regions.

Each :class:`~hopperflow.model.walls.Segment` becomes a region of the same surface — ``cylinder``
(r0 = r1) or ``cone`` — with its end faces ``open``; a flat annulus (z0 = z1) becomes a cone of
negligible height (1e-6 R: LAMMPS has no annulus region), the segment below it ending there. A
downward :class:`~hopperflow.model.walls.Disc` on top of a cylinder closes that cylinder's top face
(the top cover). :class:`~hopperflow.model.walls.Rim` elements need no region (a LAMMPS region wall
finds the edge itself). The removable bottom cap is not a region (the deck closes the outlet
with its own wall while filling). All regions are joined in one ``region … union``.
"""

from __future__ import annotations

from ...model.walls import Disc, Rim, Segment, WallModel

REGION_NAMES = {"cylinder": "w_cyl", "cone": "w_cone", "flat_bottom": "w_cone", "outlet_pipe": "w_pipe"}


def _g(x: float) -> str:
    return f"{x:.12g}"


def wall_regions(model: WallModel, union: str = "hopper") -> list[str]:
    """LAMMPS ``region`` commands for the model's segments, top down, and their union.

    An element this translation cannot represent is a ValueError naming it (never dropped): any
    kind but Segment, Rim and Disc; a Disc that is neither the removable bottom cap nor a top
    cover closing a cylinder's upper end; a flat annulus that faces down (a profile vessel's
    ledge under a neck, run inwards)."""
    segs = [e for e in model.elements if isinstance(e, Segment)]
    tops = [e for e in model.elements if isinstance(e, Disc) and e.facing < 0]
    for e in model.elements:
        if isinstance(e, (Segment, Rim)) or (isinstance(e, Disc) and e.removable):
            continue
        if isinstance(e, Disc) and e.facing < 0:
            if any(s.r0 == s.r1 and abs(max(s.z0, s.z1) - e.z) < 1e-12 and abs(s.r0 - e.radius) < 1e-12 for s in segs):
                continue
        raise ValueError(
            f"the LAMMPS engine cannot represent wall element {getattr(e, 'name', '?')!r} "
            f"({type(e).__name__}): it translates segments (cylinder and cone regions), rims, the "
            "removable bottom cap and a top cover on a cylinder; use --engine native or gpu"
        )
    R = max(max(s.r0, s.r1) for s in segs)
    lines, names = [], []
    z_top_shift = None  # a flat segment above moved this segment's top end down
    for k, s in enumerate(reversed(segs)):
        name = REGION_NAMES.get(s.name, f"w_{k}")
        lo_r, lo_z, hi_r, hi_z = (s.r0, s.z0, s.r1, s.z1) if s.z0 <= s.z1 else (s.r1, s.z1, s.r0, s.z0)
        if z_top_shift is not None:
            hi_z, z_top_shift = z_top_shift, None
        if s.r0 == s.r1:
            closed = any(abs(d.z - hi_z) < 1e-12 and abs(d.radius - hi_r) < 1e-12 for d in tops)
            faces = "open 1" + ("" if closed else " open 2")
            lines.append(f"region {name} cylinder z 0 0 {_g(lo_r)} {_g(lo_z)} {_g(hi_z)} side in units box {faces}")
        else:
            if lo_z == hi_z:  # flat annulus: a cone of negligible height
                if s.r1 < s.r0:  # run inwards: it faces down (a ledge under a neck), not a floor
                    raise ValueError(
                        f"the LAMMPS engine cannot represent wall element {s.name!r} (a flat annulus at "
                        f"z = {s.z0:g} m facing down, r from {s.r0:g} to {s.r1:g} m): its translation makes "
                        "upward-facing floors only; use --engine native or gpu"
                    )
                r_in, r_out = min(s.r0, s.r1), max(s.r0, s.r1)
                eps = 1e-6 * R
                lo_r, hi_r, lo_z = r_in, r_out, hi_z - eps
                z_top_shift = lo_z
            lines.append(
                f"region {name} cone z 0 0 {_g(lo_r)} {_g(hi_r)} {_g(lo_z)} {_g(hi_z)} side in units box open 1 open 2"
            )
        names.append(name)
    lines.append(f"region {union} union {len(names)} {' '.join(names)}")
    return lines
