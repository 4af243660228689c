"""The scenario resolved once (hopperflow.model.setup): ``resolve`` gives the values the model's
own functions give (time step, size bounds, contact constants per contact kind, walls, protocol),
is deterministic and immutable, and no engine module imports the scenario module."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from hopperflow.io.particles import ParticleSet
from hopperflow.model.contact.calibration import law_constants, reference_impacts, scenario_law_parameters
from hopperflow.model.geometry import box_bounds
from hopperflow.model.protocol import phases, reporters
from hopperflow.model.psd import diameter_bounds, number_mean_diameter
from hopperflow.model.scenario import from_dict, preset_dict
from hopperflow.model.setup import Setup, as_setup, resolve, thaw
from hopperflow.model.timestep import choose_timestep, particle_extremes
from hopperflow.model.vessels import vessel_walls
from test_layers import SRC, _imports, _modules

EXAMPLES = SRC / "examples"


def _scenario(law: str = "hertz_mindlin", **sections):
    d = preset_dict("quick")
    d["contact"] = {"law": law} if law != "composed" else {"normal": "jkr", "surface_energy": 0.05}
    for k, v in sections.items():
        d[k] = {**d.get(k, {}), **v}
    return from_dict(d)


SCENARIOS = {
    "hertz_mindlin": lambda: _scenario("hertz_mindlin"),
    "hertz_history": lambda: _scenario("hertz_history"),
    "composed": lambda: _scenario("composed"),
    "psd": lambda: _scenario(
        "hertz_history",
        particles={
            "diameter": 0.004,
            "psd": {"kind": "sieve", "file": str(EXAMPLES / "psd_32-75um.csv"), "unit": "um", "scale": 80.0},
        },
    ),
}


def _bed(s) -> ParticleSet:
    """Three spheres larger and lighter than particles.* (so that a bed changes every derived value)."""
    d = 1.3 * s.particles.diameter
    pos = np.array([[0.0, 0.0, 0.5 * s.hopper.cylinder_height + k * 2 * d] for k in range(3)])
    return ParticleSet(pos, np.array([d, 1.1 * d, 1.2 * d]), np.full(3, 0.8 * s.particles.density))


def _values(x):
    """Comparable form of a Setup's values (arrays as lists)."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _values(getattr(x, f.name)) for f in dataclasses.fields(x) if f.name != "scenario"}
    if isinstance(x, np.ndarray):
        return ("array", x.dtype.str, x.shape, x.tolist())
    if isinstance(x, dict) or hasattr(x, "items"):
        return {k: _values(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_values(v) for v in x]
    if hasattr(x, "model_dump"):
        return x.model_dump()
    return x


@pytest.mark.parametrize("with_bed", [False, True])
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_resolve_gives_what_the_model_functions_give(name, with_bed):
    s = SCENARIOS[name]()
    bed = _bed(s) if with_bed else None
    st = resolve(s, bed)
    assert st.timestep == choose_timestep(s, bed=bed)
    assert st.dt == choose_timestep(s, bed=bed).dt
    dmin, dmax = diameter_bounds(s.particles)
    assert (st.particles.min_diameter, st.particles.max_diameter) == (dmin, dmax)
    assert st.particles.number_mean_diameter == number_mean_diameter(s.particles)
    ext = particle_extremes(s, bed)
    assert (st.particles.run_min_diameter, st.particles.run_max_diameter, st.particles.run_min_density) == ext
    assert st.particles.run_count == (len(bed) if bed is not None else s.particles.count)
    if with_bed:  # the bed's spheres set the step, not particles.*
        assert ext[1] == pytest.approx(1.56 * s.particles.diameter)
        assert st.timestep != choose_timestep(s)
    pp, pw = law_constants(s, bed)
    np.testing.assert_array_equal(st.contact.pp, pp)
    np.testing.assert_array_equal(st.contact.pw, pw)
    assert st.contact.pp.dtype == pp.dtype and st.contact.pw.dtype == pw.dtype
    ppar, pwpar = scenario_law_parameters(s, bed)
    assert _values(st.contact.particle_particle.parameters) == _values(ppar)
    assert _values(st.contact.particle_wall.parameters) == _values(pwpar)
    ref = reference_impacts(s, bed)
    assert st.contact.reference_speed == ref["speed_m_s"]
    assert (st.contact.particle_wall.m_eff, st.contact.particle_wall.r_eff) == ref["particle_wall"]
    assert (st.contact.model is None) == (name != "composed")
    assert st.walls == vessel_walls(s.hopper)
    np.testing.assert_array_equal(st.walls.pack().elements, vessel_walls(s.hopper).pack().elements)
    np.testing.assert_array_equal(st.box, box_bounds(s.hopper))
    fill, release, discharge = phases(s, from_bed=with_bed)
    assert (st.protocol.fill, st.protocol.release, st.protocol.discharge) == (fill, release, discharge)
    assert st.protocol.reporters == reporters(s)
    assert thaw(st.data) == s.to_dict() and st.to_dict() == s.to_dict()
    assert st.from_bed is with_bed


def test_the_law_constants_differ_between_laws_and_kinds():
    """The comparison above could not pass by comparing a value with itself: the constants of
    hertz_history are not those of hertz_mindlin, and a wall contact's differ from a pair's."""
    a, b = resolve(SCENARIOS["hertz_mindlin"]()), resolve(SCENARIOS["hertz_history"]())
    assert a.contact.law != b.contact.law and not np.array_equal(a.contact.pp, b.contact.pp)
    # hertz_history's γ_n is calibrated at the kind's reference impact: m*, R* of a wall contact are twice a pair's
    assert not np.array_equal(b.contact.pp, b.contact.pw)


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_resolve_is_deterministic(name):
    s = SCENARIOS[name]()
    assert _values(resolve(s)) == _values(resolve(s))
    bed = _bed(s)
    assert _values(resolve(s, bed)) == _values(resolve(s, bed))


def test_a_setup_is_immutable():
    s = SCENARIOS["psd"]()
    st = resolve(s)
    with pytest.raises(dataclasses.FrozenInstanceError):
        st.timestep = None  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        st.particles.max_diameter = 1.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        st.contact.particle_particle.packed = np.zeros(3)  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        st.timestep.dt = 1.0  # type: ignore[misc]
    for arr in (st.box, st.contact.pp, st.contact.pw):
        assert not arr.flags.writeable
        with pytest.raises(ValueError):
            arr[0] = 1.0
    with pytest.raises(TypeError):
        st.data["name"] = "other"  # type: ignore[index]
    with pytest.raises(TypeError):
        st.data["protocol"]["seed"] = 3  # type: ignore[index]
    # the sections' raw values read through, read-only
    assert st.protocol.insertion_packing == s.protocol.insertion_packing
    assert st.particles.psd.kind == s.particles.psd.kind and st.hopper.z_exit == s.hopper.z_exit
    assert st.engine.name == s.engine.name and st.material.particle_pair() == s.material.particle_pair()
    for section, field in ((st.hopper, "cylinder_radius"), (st.output, "sample_interval"), (st.particles.psd, "gsd")):
        with pytest.raises(AttributeError, match="read-only"):
            setattr(section, field, 1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        st.protocol.insertion_packing = 0.1  # type: ignore[misc]
    # each simulation packs its own wall rows (its cap opens and closes): the Setup's walls stay
    ws = st.walls.pack()
    ws.set_cap(False)
    assert st.walls.pack().cap_closed
    # a later edit of the caller's scenario does not reach the resolved setup
    dt = st.dt
    s.protocol.steps_per_contact = 2 * s.protocol.steps_per_contact
    assert st.dt == dt and st.scenario.protocol.steps_per_contact != s.protocol.steps_per_contact
    assert resolve(s).dt != dt  # (the edit does change a new resolution: the check above can fail)


def test_as_setup_takes_a_setup_or_a_scenario():
    s = SCENARIOS["hertz_mindlin"]()
    st = resolve(s)
    assert as_setup(st) is st
    assert isinstance(as_setup(s), Setup)
    with pytest.raises(ValueError, match="starting bed"):
        as_setup(st, _bed(s))


def test_no_engine_module_imports_the_scenario_module():
    """Type-checking and lazy imports included (an AST walk of every import statement, and the
    text of each file for a mention in an import line)."""
    mods = _modules()
    known = set(mods)
    offenders = [
        m
        for m, p in mods.items()
        if m.startswith("hopperflow.engines") and "hopperflow.model.scenario" in _imports(p, known)
    ]
    assert offenders == []
    pattern = re.compile(r"model\.scenario|from \.+scenario import")
    texts = [
        f"{p}:{k + 1}"
        for p in Path(SRC / "engines").rglob("*.py")
        for k, line in enumerate(p.read_text(encoding="utf-8").splitlines())
        if pattern.search(line)
    ]
    assert texts == []


def test_the_import_check_sees_a_type_checking_import(tmp_path, monkeypatch):
    """The AST check above can fail: a file importing the scenario module under TYPE_CHECKING is found."""
    import test_layers

    monkeypatch.setattr(test_layers, "SRC", tmp_path / "hopperflow")
    (tmp_path / "hopperflow" / "engines").mkdir(parents=True)
    f = tmp_path / "hopperflow" / "engines" / "probe.py"
    f.write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from hopperflow.model.scenario import Scenario\n"
    )
    assert "hopperflow.model.scenario" in _imports(f, {"hopperflow.model.scenario", "hopperflow.engines.probe"})


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_the_summary_values_from_the_setup_equal_the_derived_ones(name):
    """summary.json's effective restitution and Bond numbers, from the resolved setup (the runner's)
    and derived from the scenario (the old path), are equal; a setup resolved with a starting bed
    keeps the summary's reference at particles.* (as before)."""
    from hopperflow.model.contact.bond import bond_numbers
    from hopperflow.model.contact.calibration import effective_restitution

    s = SCENARIOS[name]()
    st = resolve(s)
    assert effective_restitution(s, st) == effective_restitution(s)
    assert effective_restitution(s, resolve(s, _bed(s))) == effective_restitution(s)
    assert bond_numbers(s, st.particles.min_diameter) == bond_numbers(s)
    # what resolve() keeps for the summary (summary.json reads these)
    assert thaw(st.effective_restitution) == effective_restitution(s)
    assert thaw(resolve(s, _bed(s)).effective_restitution) == effective_restitution(s)
    assert thaw(st.bond_numbers) == bond_numbers(s)
    if name == "composed":  # cohesive (jkr): the comparison is not of two empty dicts
        assert bond_numbers(s)["bond_number_smallest"] > 0
    if name == "psd":  # hertz_history over a size range: the range is reported
        assert len(effective_restitution(s, st)["particle_particle_range"]) == 2
