"""``conical``: the paper's conical–cylindrical hopper with its outlet pipe (docs/spec.md §1).

Outlet pipe (length ``outlet_length``, diameter ``outlet_diameter``) → cone (height
``cone_height``) → upper cylinder (radius ``cylinder_radius``, height ``cylinder_height``);
z = 0 at the cone–cylinder junction. The cone may be given by its included angle instead of its
height (``hopper.cone_angle`` = 2θ, degrees): cone_height = (R − D/2) / tan θ.
"""

from __future__ import annotations

import math

from ..walls import WallModel, hopper_walls


def number(d: dict, key: str) -> float | None:
    """``d[key]`` as a float when it is a real number (not a bool), else None (the field's own
    validator reports a wrong type)."""
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return None
    return float(v)


def derive_cone_height(d: dict) -> dict:
    """Fill ``cone_height`` from ``cone_angle`` (the included angle 2θ, degrees, in (0, 180)):
    h = (R − r) / tan θ with R = ``cylinder_radius`` and r = ``outlet_diameter``/2 (m). A
    ``cone_height`` given as well must agree (relative 1e-9: a resolved scenario.toml carries
    both); ValueError otherwise."""
    angle, R, D = number(d, "cone_angle"), number(d, "cylinder_radius"), number(d, "outlet_diameter")
    if angle is None or R is None or D is None:
        return d
    if not 0.0 < angle < 180.0:
        raise ValueError(f"hopper.cone_angle = {angle:g} degrees: the included cone angle must be in (0, 180)")
    r = 0.5 * D
    if R <= r:  # the section's own validator says the outlet is wider than the cylinder
        return d
    h = (R - r) / math.tan(math.radians(0.5 * angle))
    given = number(d, "cone_height")
    if given is None and d.get("cone_height") is None:
        d["cone_height"] = h
    elif given is not None and not math.isclose(given, h, rel_tol=1e-9, abs_tol=1e-15):
        raise ValueError(
            f"hopper.cone_height = {given:g} m disagrees with hopper.cone_angle = {angle:g} degrees, which gives "
            f"{h:.9g} m from the orifice radius {r:g} m to hopper.cylinder_radius = {R:g} m: give one of them"
        )
    return d


def resolve(d: dict) -> dict:
    """The conical hopper's fields: its defaults are the section's; a ``cone_angle`` sets the cone's height."""
    return derive_cone_height(d) if d.get("cone_angle") is not None else d


def build(h) -> WallModel:
    """The conical–cylindrical hopper's walls (:func:`hopperflow.model.walls.hopper_walls`)."""
    return hopper_walls(h)
