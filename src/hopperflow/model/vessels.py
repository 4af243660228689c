"""Vessels by name: ``[hopper] shape`` chooses the builder of the :class:`~hopperflow.model.walls.WallModel`.

A vessel is one builder ``f(hopper) -> WallModel`` (the scenario's ``hopper`` section in, the wall
elements out) and one :func:`register_vessel` call; a plugin registers its own (the
``hopperflow.plugins`` entry points, :mod:`hopperflow.model.plugins`). Every engine builds its walls
through :func:`vessel_walls`: the native and GPU kernels read the packed elements, the LAMMPS engine
translates them into regions (and refuses, naming it, an element it cannot represent).

Built in: ``conical`` — the paper's conical–cylindrical hopper with its outlet pipe
(:func:`hopperflow.model.walls.hopper_walls`). The volumes and the wall radius r(z) of
:mod:`hopperflow.model.geometry` are those of the conical hopper; a registered vessel supplies its
profile through the WallModel's ``outline``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .walls import WallModel, hopper_walls

VESSELS: dict[str, Callable[[Any], WallModel]] = {}


def register_vessel(name: str, builder: Callable[[Any], WallModel]) -> None:
    """Add (or replace) the vessel ``name``: ``builder(hopper) -> WallModel``."""
    VESSELS[name] = builder


def unregister_vessel(name: str) -> None:
    VESSELS.pop(name, None)


def vessel_names() -> tuple[str, ...]:
    """The registered vessels' names, the plugins' included."""
    from .plugins import load_plugins

    load_plugins()
    return tuple(VESSELS)


def vessel_walls(hopper) -> WallModel:
    """The wall model of ``hopper.shape``; ValueError naming the known shapes otherwise."""
    shape = getattr(hopper, "shape", None) or "conical"
    if shape not in vessel_names():
        raise ValueError(f"hopper.shape = {shape!r}: expected one of {', '.join(repr(n) for n in VESSELS)}")
    model = VESSELS[shape](hopper)
    if not isinstance(model, WallModel):
        raise TypeError(f"vessel {shape!r}: its builder returned {type(model).__name__}, not a WallModel")
    return model


register_vessel("conical", hopper_walls)
