"""Vessels by name: ``[hopper] shape`` chooses the builder of the :class:`~hopperflow.model.walls.WallModel`.

A vessel is one builder ``f(hopper) -> WallModel`` (the scenario's ``hopper`` section in, the wall
elements out), optionally one *resolver* ``r(data) -> data`` that fills the section's fields from
the vessel's own defaults and derives the ones the vessel fixes (run on the raw ``[hopper]`` table
before it is validated), and one :func:`register_vessel` call; a plugin registers its own (the
``hopperflow.plugins`` entry points, :mod:`hopperflow.model.plugins`). Every engine builds its walls
through :func:`vessel_walls`: the native and GPU kernels read the packed elements, the LAMMPS engine
translates them into regions (and refuses, naming it, an element it cannot represent).

Built in, one module each:

- ``conical`` (:mod:`.conical`, the default): the paper's conical–cylindrical hopper with its
  outlet pipe (:func:`hopperflow.model.walls.hopper_walls`);
- ``flat`` (:mod:`.flat`): a flat-bottomed cylindrical silo, the orifice in its floor;
- ``hall`` and ``carney`` (:mod:`.funnel`): the ASTM B213 Hall and ASTM B964 Carney flowmeter
  funnels (60° cone, 2.5 mm / 5.0 mm orifice with its cylindrical throat);
- ``profile`` (:mod:`.profile`): any axisymmetric vessel from a list of (r, z) points.

Every built-in vessel expresses itself in the ``hopper`` fields every layer reads
(``cylinder_radius``, ``cylinder_height``, ``cone_height``, ``outlet_diameter``,
``outlet_length``, hence ``z_exit``): spheres are inserted in the cylinder ρ ≤ R, z ∈ [0, H]
and counted as discharged below z_exit. The volumes and the wall radius r(z) of
:mod:`hopperflow.model.geometry` follow the vessel's ``outline``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..walls import WallModel
from . import conical, flat, funnel, profile

VESSELS: dict[str, Callable[[Any], WallModel]] = {}
RESOLVERS: dict[str, Callable[[dict], dict]] = {}


def register_vessel(
    name: str, builder: Callable[[Any], WallModel], resolve: Callable[[dict], dict] | None = None
) -> None:
    """Add (or replace) the vessel ``name``: ``builder(hopper) -> WallModel`` and, optionally,
    ``resolve(data) -> data`` applied to the raw ``[hopper]`` table before validation (defaults,
    derived fields; a ValueError names the field and the reason)."""
    VESSELS[name] = builder
    RESOLVERS.pop(name, None)
    if resolve is not None:
        RESOLVERS[name] = resolve


def unregister_vessel(name: str) -> None:
    VESSELS.pop(name, None)
    RESOLVERS.pop(name, None)


def vessel_names() -> tuple[str, ...]:
    """The registered vessels' names, the plugins' included."""
    from ..plugins import load_plugins

    load_plugins()
    return tuple(VESSELS)


def resolve_hopper(data: Any) -> Any:
    """The raw ``[hopper]`` table with the vessel's defaults and derived fields filled in (its
    resolver, if it has one); anything but a dict, and an unknown shape (the field validator names
    the known ones), is returned unchanged."""
    if not isinstance(data, dict):
        return data
    shape = data.get("shape") or "conical"
    if not isinstance(shape, str) or shape not in vessel_names():
        return data
    resolver = RESOLVERS.get(shape)
    return resolver(dict(data)) if resolver is not None else data


def vessel_walls(hopper) -> WallModel:
    """The wall model of ``hopper.shape``; ValueError naming the known shapes otherwise."""
    shape = getattr(hopper, "shape", None) or "conical"
    if shape not in vessel_names():
        raise ValueError(f"hopper.shape = {shape!r}: expected one of {', '.join(repr(n) for n in VESSELS)}")
    model = VESSELS[shape](hopper)
    if not isinstance(model, WallModel):
        raise TypeError(f"vessel {shape!r}: its builder returned {type(model).__name__}, not a WallModel")
    return model


def check_orifice(scenario) -> None:
    """ValueError when the orifice ``hopper.outlet_diameter`` is not wider than the largest
    sphere the particles can produce (one diameter, or the PSD's largest after scaling): nothing
    could leave the vessel. A PSD whose file cannot be read is left to the PSD's own checks."""
    from ..psd import diameter_bounds

    D = scenario.hopper.outlet_diameter
    try:
        dmax = diameter_bounds(scenario.particles)[1]
    except (OSError, ValueError):  # an unreadable sieve file: reported where it is read
        return
    if D <= dmax:
        src = "particles.psd" if scenario.particles.psd is not None else "particles.diameter"
        raise ValueError(
            f"hopper.outlet_diameter = {D:g} m cannot pass the largest particle ({src}: d_max = {dmax:g} m): "
            "the orifice must be wider than the largest sphere (D/d_max > 1)"
        )


register_vessel("conical", conical.build, conical.resolve)
register_vessel("flat", flat.build, flat.resolve)
register_vessel("hall", funnel.build, funnel.resolve_hall)
register_vessel("carney", funnel.build, funnel.resolve_carney)
register_vessel("profile", profile.build, profile.resolve)
