"""``flat``: a flat-bottomed cylindrical silo, the orifice in its floor.

A cylinder of radius ``cylinder_radius`` and height ``cylinder_height`` (m) standing on the
floor z = 0, a central orifice of diameter ``outlet_diameter`` in it (its sharp edge a rim) and,
when ``outlet_length`` > 0, an outlet pipe below. ``cone_height`` is 0 by definition (a nonzero
value is refused) and ``outlet_length`` defaults to 0: the outlet plane, where discharge is
counted, is the floor. Volume below z: π R² z above the floor (plus the pipe's π r² L).
"""

from __future__ import annotations

from ..walls import WallModel, hopper_walls
from .conical import number


def resolve(d: dict) -> dict:
    """cone_height = 0 (refused otherwise), outlet_length = 0 by default."""
    h = number(d, "cone_height")
    if h is not None and h != 0.0:
        raise ValueError(
            f"hopper.cone_height = {h:g} m: a flat-bottomed silo (hopper.shape = 'flat') has no cone; "
            "leave it out (or use shape = 'conical')"
        )
    if d.get("cone_angle") is not None:
        raise ValueError("hopper.cone_angle: a flat-bottomed silo (hopper.shape = 'flat') has no cone; leave it out")
    d["cone_height"] = 0.0
    d.setdefault("outlet_length", 0.0)
    return d


def build(h) -> WallModel:
    """Floor annulus, cylinder, the orifice's rim, the removable cap and the top cover (the
    conical builder with a cone of height 0: the same elements as
    :func:`hopperflow.model.walls.silo_walls`, plus the pipe when there is one)."""
    return hopper_walls(h)
