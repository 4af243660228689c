"""Walls: a vessel chosen by name (``hopper.shape``, :mod:`hopperflow.model.vessels`), and an
element of a kind the engines do not know refused by every engine, never taken for a disc (the
kernels' last branch used to be ``else: # DISC``) nor dropped (the LAMMPS translation used to skip
what it did not know)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from hopperflow.engines.lammps.walls import wall_regions
from hopperflow.engines.native.simulation import Simulation
from hopperflow.model.scenario import ScenarioError, load_scenario
from hopperflow.model.vessels import register_vessel, unregister_vessel, vessel_names, vessel_walls
from hopperflow.model.walls import (
    DISC,
    N_WALL_COLS,
    W_TYPE,
    Disc,
    WallModel,
    _wall_gap,
    _wall_reach,
    check_packed,
    hopper_walls,
    silo_walls,
)


@dataclass(frozen=True)
class Sphere:
    """A kind of wall element no engine knows."""

    name: str = "ball"
    radius: float = 1.0

    def pack(self):
        row = np.zeros(N_WALL_COLS)
        row[W_TYPE] = 7.0
        return row


def test_an_unknown_element_kind_is_refused_when_packed():
    model = WallModel((*hopper_walls(load_scenario("quick").hopper).elements, Sphere()))
    with pytest.raises(ValueError, match="'ball' is a Sphere"):
        model.pack()


def test_an_unknown_kind_in_a_packed_array_is_refused_by_the_engine():
    rows = hopper_walls(load_scenario("quick").hopper).pack().elements.copy()
    rows[1, W_TYPE] = 7.0
    with pytest.raises(ValueError, match="row 1.*kind 7"):
        check_packed(rows)
    # the native engine (and the GPU engine, whose Simulation shares this set-up) checks its walls
    with pytest.raises(ValueError, match="kind 7"):
        Simulation(load_scenario("quick"), walls=rows)


def test_the_kernel_gap_has_no_fall_through_branch():
    """A row of unknown kind gives no contact and is never a neighbour-list candidate (the
    kernels' functions, called here as plain Python); a disc row still touches."""
    row = np.zeros((1, N_WALL_COLS))
    row[0, W_TYPE] = 7.0
    assert _wall_gap(row, 0, 0.0, 0.0, 0.01, 0.05)[0] is False
    assert _wall_reach(row, 0, 0.0, 0.0, 0.01) == np.inf
    disc = Disc("floor", 0.0, 1.0, 1.0).pack()[None, :]
    assert disc[0, W_TYPE] == DISC
    valid, gap, *_ = _wall_gap(disc, 0, 0.0, 0.0, 0.04, 0.05)
    assert valid and gap == pytest.approx(-0.01)


def test_lammps_refuses_an_element_it_cannot_represent():
    model = hopper_walls(load_scenario("quick").hopper)
    assert wall_regions(model)[-1].startswith("region hopper union")
    floor = WallModel((*model.elements, Disc("raised_floor", 0.3, 0.2, 1.0)))
    with pytest.raises(ValueError, match="cannot represent wall element 'raised_floor'"):
        wall_regions(floor)
    with pytest.raises(ValueError, match="'ball'"):
        wall_regions(WallModel((*model.elements, Sphere())))


def test_the_vessel_is_chosen_by_name():
    s = load_scenario("quick")
    assert s.hopper.shape is None and "conical" in vessel_names()  # unset: the conical hopper
    assert vessel_walls(s.hopper) == hopper_walls(s.hopper)
    with pytest.raises(ScenarioError, match="hopper.shape.*'conical'"):
        load_scenario("quick", ["hopper.shape='bucket'"])


def test_a_registered_vessel_is_the_one_the_engine_builds():
    def silo(h):
        return silo_walls(h.cylinder_radius, h.cylinder_height, h.outlet_diameter)

    register_vessel("toy_silo", silo)
    try:
        s = load_scenario("quick", ["hopper.shape='toy_silo'"])
        sim = Simulation(s)
        assert sim.wall_model.names == silo(s.hopper).names
        assert "flat_bottom" in sim.wallset.names and "cone" not in sim.wallset.names
    finally:
        unregister_vessel("toy_silo")
