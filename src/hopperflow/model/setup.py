"""A scenario resolved once: :func:`resolve` turns a validated scenario (and the starting bed of a
``--from`` run) into one immutable :class:`Setup` — the vessel's walls, the particle spec with its
size bounds, the contact constants per contact kind, the time step and why it was chosen, the
protocol as phases and reporters, and the output settings — that the engines, the measurements
and the writers take, instead of each deriving the same values again from the raw scenario.

Every derived value is computed here by the one function that defines it (the model layer's):
walls :func:`hopperflow.model.vessels.vessel_walls`; size bounds
:func:`hopperflow.model.psd.diameter_bounds` and :func:`~hopperflow.model.psd.number_mean_diameter`;
the run's extremes and the time step :func:`hopperflow.model.timestep.particle_extremes` and
:func:`~hopperflow.model.timestep.choose_timestep`; contact constants
:func:`hopperflow.model.contact.calibration.scenario_law_parameters` (its reference impacts
:func:`~hopperflow.model.contact.calibration.reference_impacts`) packed by the law's registry entry;
the protocol :func:`hopperflow.model.protocol.phases` and :func:`~hopperflow.model.protocol.reporters`.
So a Setup holds exactly what the old calls returned (tests/test_setup.py compares them).

Immutable: the dataclasses are frozen (assigning a field raises ``FrozenInstanceError``), the numpy
arrays are read-only (``flags.writeable = False``) and the scenario data is a read-only mapping
(:attr:`Setup.data`). :attr:`Setup.scenario` is a private deep copy of the validated scenario (for
the writers and the sections' own methods; typed by the :class:`ScenarioLike` protocol so that an
engine need not import the scenario module); the caller's later edits of its scenario do not reach
it. SI units throughout.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Protocol

import numpy as np
from pydantic import BaseModel

from .protocol import Discharge, Fill, Release, Reporter, phases, reporters
from .scenario import ScenarioError  # noqa: F401  (re-exported: what resolving and the run's checks raise)
from .timestep import TimestepInfo
from .walls import WallModel


class ScenarioLike(Protocol):
    """What a resolved setup keeps of the validated scenario (:class:`hopperflow.model.scenario.Scenario`,
    not imported by the engines): its sections, read through attributes."""

    name: str
    hopper: Any
    particles: Any
    material: Any
    contact: Any
    protocol: Any
    output: Any
    engine: Any

    def to_dict(self) -> dict[str, Any]: ...

    def to_toml(self) -> str: ...

    def write(self, path: Any) -> None: ...


class ReadOnly:
    """A read-only view of one validated scenario section (a pydantic model): its fields, properties
    and methods read through; a nested section is viewed read-only too; assigning raises
    ``AttributeError``. ``unwrap()`` gives the section itself (for the model functions that take it)."""

    __slots__ = ("_section",)

    def __init__(self, section: Any):
        object.__setattr__(self, "_section", section)

    def __getattr__(self, name: str) -> Any:
        return _readonly(getattr(object.__getattribute__(self, "_section"), name))

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"a resolved setup is read-only: cannot set {name!r} (resolve a changed scenario)")

    __delattr__ = __setattr__  # type: ignore[assignment]

    def __eq__(self, other: object) -> bool:
        return unwrap(self) == unwrap(other)

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"ReadOnly({unwrap(self)!r})"

    def unwrap(self) -> Any:
        return object.__getattribute__(self, "_section")


def unwrap(obj: Any) -> Any:
    """The section behind a :class:`ReadOnly` view (``obj`` itself otherwise)."""
    return object.__getattribute__(obj, "_section") if isinstance(obj, ReadOnly) else obj


def _readonly(value: Any) -> Any:
    if isinstance(value, BaseModel):
        return ReadOnly(value)
    if isinstance(value, list):
        return tuple(value)
    if isinstance(value, dict):
        return MappingProxyType(value)
    return value


class _Forward:
    """A frozen spec whose scenario section's raw values read through (``spec.insertion_packing``
    is ``section.insertion_packing``), read-only; its own fields are the resolved values."""

    def __getattr__(self, name: str) -> Any:
        if name == "section" or name.startswith("__"):
            raise AttributeError(name)
        return _readonly(getattr(self.section, name))  # type: ignore[attr-defined]


def _frozen_array(a) -> np.ndarray:
    """A read-only copy of ``a``."""
    out = np.array(a, dtype=float, copy=True)
    out.flags.writeable = False
    return out


def thaw(obj: Any) -> Any:
    """A read-only mapping of :class:`Setup` as plain, fresh dicts and lists (for JSON)."""
    if isinstance(obj, Mapping):
        return {k: thaw(v) for k, v in obj.items()}
    if isinstance(obj, tuple):
        return [thaw(v) for v in obj]
    return obj


def _frozen_mapping(obj: Any) -> Any:
    """A read-only view of nested dicts and lists (dicts → MappingProxyType, lists → tuples)."""
    if isinstance(obj, Mapping):
        return MappingProxyType({k: _frozen_mapping(v) for k, v in obj.items()})
    if isinstance(obj, (list, tuple)):
        return tuple(_frozen_mapping(v) for v in obj)
    return obj


@dataclass(frozen=True)
class ParticleSpec(_Forward):
    """The spheres of a run. ``section``: the scenario's ``particles`` section (what
    :func:`hopperflow.model.psd.sample_diameters` draws from). Bounds from ``particles.*``
    (:func:`~hopperflow.model.psd.diameter_bounds`, m); ``run_*``: the extremes of the spheres the run
    holds — the starting bed's when one is given, else the same as the bounds
    (:func:`hopperflow.model.timestep.particle_extremes`)."""

    section: Any
    count: int  # spheres requested (particles.count)
    run_count: int  # spheres the run holds at most: len(bed) of a run from a bed, else count
    density: float  # kg/m^3
    diameter: float  # particles.diameter, m (the nominal one of a size distribution)
    polydisperse: bool  # particles.psd is given
    min_diameter: float  # m
    max_diameter: float  # m
    number_mean_diameter: float  # m
    run_min_diameter: float  # m
    run_max_diameter: float  # m
    run_min_density: float  # kg/m^3

    @property
    def initial_velocity(self) -> np.ndarray:
        """particles.initial_velocity (m/s), a fresh array."""
        return np.asarray(self.section.initial_velocity, float)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` diameters (m) drawn from the distribution (:func:`hopperflow.model.psd.sample_diameters`)."""
        from .psd import sample_diameters

        return sample_diameters(self.section, n, rng)

    def mean_volume(self) -> float:
        """Number-mean sphere volume (m³) (:func:`hopperflow.model.psd.mean_particle_volume`)."""
        from .psd import mean_particle_volume

        return mean_particle_volume(self.section)


@dataclass(frozen=True)
class ContactKind:
    """The constants of one contact kind (particle–particle or particle–wall): the law's
    parameters (a :class:`~hopperflow.model.materials.LawParameters`, or a composed model's
    coefficient vector), ``packed`` the read-only array the kernels read, and the reference
    impact the damping is calibrated at (m* kg, R* m)."""

    name: str  # "particle_particle" | "particle_wall"
    parameters: Any
    packed: np.ndarray
    m_eff: float  # kg
    r_eff: float  # m


@dataclass(frozen=True)
class Contacts(_Forward):
    """The contact law and its constants per contact kind (docs/physics.md); ``section``: the
    scenario's ``contact`` section (its raw values read through)."""

    section: Any
    law: str  # contact.law
    entry: Any  # the law's registry entry (hopperflow.model.contact.registry.ContactLaw)
    model: Any  # a composed model's ModelChoice (hopperflow.model.contact.model), None for a preset law
    reference_speed: float  # m/s, the reference impact speed (model/timestep.reference_speed)
    reference_diameter: float  # m, the reference sphere's diameter
    particle_particle: ContactKind
    particle_wall: ContactKind

    @property
    def pp(self) -> np.ndarray:
        return self.particle_particle.packed

    @property
    def pw(self) -> np.ndarray:
        return self.particle_wall.packed


@dataclass(frozen=True)
class ProtocolSpec(_Forward):
    """The protocol as phases and reporters (:mod:`hopperflow.model.protocol`), and ``section``
    the scenario's ``protocol`` section for the settings that are not phases (max_overlap_ratio,
    fill_time, ...)."""

    fill: Fill
    release: Release
    discharge: Discharge
    reporters: tuple[Reporter, ...]
    section: Any

    def reporter(self, name: str) -> Reporter:
        """The reporter ``name`` (:func:`hopperflow.model.protocol.reporter`)."""
        for r in self.reporters:
            if r.name == name:
                return r
        raise KeyError(f"no reporter {name!r}")


@dataclass(frozen=True)
class Setup:
    """A scenario resolved once (module docstring). ``from_bed``: the run starts from a given bed
    (``--from``), whose spheres then set the time step, the reference impacts and the extremes."""

    name: str
    engine: Any  # the scenario's engine section, read-only (name, threads, ...)
    hopper: Any  # the scenario's hopper section, read-only (cylinder_height, z_exit, ...)
    material: Any  # the scenario's material section, read-only
    walls: WallModel  # the vessel's wall model (pack() gives each simulation its own packed rows)
    box: np.ndarray  # (3, 2) m, the domain box (hopperflow.model.geometry.box_bounds), read-only
    particles: ParticleSpec
    contact: Contacts
    timestep: TimestepInfo
    protocol: ProtocolSpec
    output: Any  # the scenario's output section, read-only
    from_bed: bool
    # what summary.json reports of the contacts, at the reference impact of particles.* (never of a
    # starting bed): model/contact/calibration.effective_restitution, model/contact/bond.bond_numbers
    effective_restitution: Mapping[str, Any]
    bond_numbers: Mapping[str, Any]
    data: Mapping[str, Any]  # the validated scenario as a read-only nested mapping (to_dict())
    scenario: ScenarioLike  # a private deep copy of the validated scenario, for the writers

    @property
    def dt(self) -> float:
        """The time step (s)."""
        return self.timestep.dt

    def to_dict(self) -> dict[str, Any]:
        """The scenario's data (a fresh, mutable dict: :meth:`hopperflow.model.scenario.Scenario.to_dict`)."""
        return self.scenario.to_dict()

    def to_toml(self) -> str:
        """The scenario as TOML (:meth:`hopperflow.model.scenario.Scenario.to_toml`)."""
        return self.scenario.to_toml()

    def write(self, path) -> None:
        """scenario.toml (:meth:`hopperflow.model.scenario.Scenario.write`)."""
        self.scenario.write(path)


def resolve(scenario: Any, bed=None) -> Setup:
    """The :class:`Setup` of a validated ``scenario``; ``bed``: the starting bed of a ``--from`` run
    (a :class:`hopperflow.io.particles.ParticleSet`). Raises what the model's functions raise
    (ScenarioError for a fixed time step above the stable limit, ValueError for an unknown wall
    element). Deterministic: the same scenario and bed give equal values."""
    from .contact.calibration import reference_impacts, scenario_law_parameters
    from .contact.model import choice_of
    from .contact.registry import get_law
    from .geometry import box_bounds
    from .psd import diameter_bounds, number_mean_diameter
    from .timestep import choose_timestep, particle_extremes
    from .vessels import vessel_walls

    s = scenario.model_copy(deep=True) if hasattr(scenario, "model_copy") else scenario
    ts = choose_timestep(s, bed=bed)  # first: a refused step is the first error, as in checks.check_start
    dmin, dmax = diameter_bounds(s.particles)
    run_dmin, run_dmax, run_rho = particle_extremes(s, bed)
    p = s.particles
    spec = ParticleSpec(
        section=p,
        count=int(p.count),
        run_count=len(bed) if bed is not None else int(p.count),
        density=float(p.density),
        diameter=float(p.diameter),
        polydisperse=p.psd is not None,
        min_diameter=float(dmin),
        max_diameter=float(dmax),
        number_mean_diameter=float(number_mean_diameter(p)),
        run_min_diameter=float(run_dmin),
        run_max_diameter=float(run_dmax),
        run_min_density=float(run_rho),
    )
    law = get_law(s.contact.law)
    pp, pw = scenario_law_parameters(s, bed)
    ref = reference_impacts(s, bed)
    kinds = {
        name: ContactKind(name, par, _frozen_array(law.pack(par)), float(ref[name][0]), float(ref[name][1]))
        for name, par in (("particle_particle", pp), ("particle_wall", pw))
    }
    contacts = Contacts(
        section=s.contact,
        law=s.contact.law,
        entry=law,
        model=choice_of(s.contact, s.material),
        reference_speed=float(ref["speed_m_s"]),
        reference_diameter=float(ref["diameter_m"]),
        **kinds,
    )
    from types import SimpleNamespace

    from .contact.bond import bond_numbers
    from .contact.calibration import effective_restitution

    # from the constants just resolved (a setup from a bed: calibration's own reference of particles.*)
    restitution = effective_restitution(s, SimpleNamespace(contact=contacts, particles=spec, from_bed=bed is not None))
    fill, release, discharge = phases(s, from_bed=bed is not None)
    protocol = ProtocolSpec(fill, release, discharge, reporters(s), s.protocol)
    return Setup(
        name=s.name,
        engine=ReadOnly(s.engine),
        hopper=ReadOnly(s.hopper),
        material=ReadOnly(s.material),
        walls=vessel_walls(s.hopper),
        box=_frozen_array(box_bounds(s.hopper)),
        particles=spec,
        contact=contacts,
        timestep=ts,
        protocol=protocol,
        output=ReadOnly(s.output),
        from_bed=bed is not None,
        effective_restitution=_frozen_mapping(restitution),
        bond_numbers=_frozen_mapping(bond_numbers(s, spec.min_diameter)),
        data=_frozen_mapping(s.to_dict()),
        scenario=s,
    )


# what an engine's entry point accepts: the runner's resolved Setup, or a scenario (resolved there)
SetupOrScenario = Setup | ScenarioLike


def from_data(data: dict[str, Any], source: str = "scenario", bed=None) -> Setup:
    """Validate scenario ``data`` (:func:`hopperflow.model.scenario.from_dict`) and :func:`resolve` it:
    for an engine module that builds a scenario of its own (the LAMMPS collision cross-check)."""
    from .scenario import from_dict

    return resolve(from_dict(data, source), bed)


def preset_data(name: str) -> dict[str, Any]:
    """A shipped preset's data (:func:`hopperflow.model.scenario.preset_dict`)."""
    from .scenario import preset_dict

    return preset_dict(name)


def as_setup(obj: Any, bed=None) -> Setup:
    """``obj`` itself when it is a :class:`Setup`, else :func:`resolve` of the scenario ``obj``
    (an engine called directly with a scenario, as the tests and the Python API's in-memory runs do)."""
    if isinstance(obj, Setup):
        if obj.from_bed != (bed is not None):
            raise ValueError(
                "a Setup resolved "
                + ("with" if obj.from_bed else "without")
                + " a starting bed was given "
                + ("without" if obj.from_bed else "with")
                + " one: resolve(scenario, bed) with the bed the run starts from"
            )
        return obj
    return resolve(obj, bed)
