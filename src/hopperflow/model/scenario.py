"""The scenario: a typed, validated description of one hopper discharge (docs/spec.md §1–5).

Everything is in SI units. A scenario is read from TOML (a preset name or a file), may be
overridden field by field (``section.field=value``), and is written back fully resolved into
every run directory so the run can be reproduced from that file alone.

Sections
--------
hopper     the vessel: upper cylinder, cone, outlet pipe, box margin
particles  count, diameter (or a particle size distribution), density
material   elastic constants, restitution, friction (particles, and walls when they differ)
contact    the force law and, for ``hertz_history``, optional explicit stiffness / damping
protocol   time step, fill and discharge durations, stopping rules, seed
output     sampling interval of the time series, snapshots, checkpoints
engine     which engine runs it and with how many threads / ranks
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import tomli_w
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, field_validator, model_validator

PRESETS = ("quick", "paper-mini", "paper", "hall")
COARSE_GRAIN_MAX = 1000.0  # particles.coarse_grain: a sphere standing for 10^9 real ones at most


class ScenarioError(ValueError):
    """Bad input: the message names the field, the value and what is allowed."""


class _Section(BaseModel):
    # allow_inf_nan=False: inf, nan and overflowing literals (1e400) are refused in every field
    model_config = ConfigDict(extra="forbid", validate_assignment=True, allow_inf_nan=False)


class Hopper(_Section):
    """Conical–cylindrical hopper with an outlet pipe (docs/spec.md §1). z = 0 is the cone–cylinder junction.

    The upper cylinder spans z ∈ [0, cylinder_height]; the cone runs from radius
    ``outlet_diameter/2`` at z = −cone_height up to ``cylinder_radius`` at z = 0; the outlet pipe
    spans z ∈ [−cone_height − outlet_length, −cone_height]. A bottom cap closes the pipe's lower
    end while filling; a top cover closes the cylinder. All lengths in m.
    """

    cylinder_radius: float = Field(5.0, gt=0, description="R_max, m")
    cylinder_height: float = Field(15.0, gt=0, description="height of the upper cylinder, m")
    cone_height: float = Field(6.0, ge=0, description="height of the cone, m (0: flat-bottomed silo)")
    outlet_diameter: float = Field(1.0, gt=0, description="D = 2 R_min, m")
    outlet_length: float = Field(4.0, ge=0, description="length of the outlet pipe below the cone, m")
    box_margin: float = Field(0.1, gt=0, description="margin of the domain box around the hopper, m")
    top_cover: bool = Field(True, description="close the cylinder's top with a wall")
    # None (the default) is "conical": a scenario that does not name its vessel keeps the
    # fingerprint and scenario.toml it had before vessels had names
    shape: str | None = Field(
        None,
        description="the vessel, by name (hopperflow.model.vessels): unset = 'conical', 'flat', 'hall', "
        "'carney', 'profile', or a plugin's",
    )
    cone_angle: float | None = Field(
        None, description="included cone angle 2 theta, degrees (sets cone_height; hall/carney: 60)"
    )
    profile: list[tuple[float, float]] | None = Field(
        None, description="shape = 'profile': the wall's (r, z) points from the orifice up, m"
    )
    profile_file: str | None = Field(None, description="shape = 'profile': a CSV of r, z (m) instead")

    @model_validator(mode="before")
    @classmethod
    def _vessel_fields(cls, data):
        # the vessel's defaults and derived fields (hall: the standard's funnel; profile: from its points)
        from .vessels import resolve_hopper

        return resolve_hopper(data)

    @field_validator("shape")
    @classmethod
    def _known_shape(cls, v):
        from .vessels import vessel_names

        if v is None:
            return v
        names = vessel_names()  # the plugins' vessels included
        if v not in names:
            raise ValueError(f"expected one of {', '.join(repr(n) for n in names)}")
        return v

    @model_validator(mode="after")
    def _outlet_fits(self) -> Hopper:
        if self.outlet_diameter >= 2.0 * self.cylinder_radius:
            raise ValueError(
                f"hopper.outlet_diameter = {self.outlet_diameter:g} m must be smaller than the "
                f"cylinder diameter 2*hopper.cylinder_radius = {2 * self.cylinder_radius:g} m"
            )
        return self

    @property
    def outlet_radius(self) -> float:
        return 0.5 * self.outlet_diameter

    @property
    def z_exit(self) -> float:
        """z of the pipe exit plane, where discharge is counted (m)."""
        return -(self.cone_height + self.outlet_length)


class PSD(_Section):
    """A particle size distribution to sample diameters from (by number; :mod:`hopperflow.model.psd`).

    ``kind = "sieve"``: a CSV of sieve classes (``file``, openings in ``unit``); ``kind = "laser"``:
    a laser-diffraction table (``file``: columns lower, upper, volume_percent); ``kind = "quantiles"``:
    ``d10``, ``d50``, ``d90`` (m, of the ``basis``: "volume" as laser diffraction reports them, or
    "number"), fitted by a lognormal or a Rosin–Rammler distribution (``fit``; the fit and its
    residuals are in summary.json); ``kind = "lognormal"``: number-based lognormal with ``median``
    (m) and geometric standard deviation ``gsd``. The drawn diameters are multiplied by ``scale``
    (a scaled hopper, docs/spec.md §6), or, when ``scale`` is ``"auto"``, scaled so that their
    number-mean equals ``particles.diameter``.
    """

    kind: Literal["sieve", "lognormal", "quantiles", "laser"] = "sieve"
    file: str | None = Field(None, description="sieve-analysis CSV (kind = sieve) or laser table (kind = laser)")
    unit: Literal["m", "mm", "um"] = Field("um", description="unit of the sizes in the file")
    median: float | None = Field(None, gt=0, description="lognormal number median, m (kind = lognormal)")
    gsd: float | None = Field(None, gt=1, description="lognormal geometric standard deviation (> 1)")
    d10: float | None = Field(None, description="10 % finer than this, m (kind = quantiles)")
    d50: float | None = Field(None, description="50 % finer than this, m (kind = quantiles)")
    d90: float | None = Field(None, description="90 % finer than this, m (kind = quantiles)")
    basis: Literal["volume", "number"] | None = Field(None, description="d10/d50/d90 by volume (default) or number")
    fit: Literal["lognormal", "rosin_rammler"] | None = Field(None, description="fitted to d10/d50/d90 (lognormal)")
    min_diameter: float | None = Field(None, gt=0, description="truncate the lognormal below, m")
    max_diameter: float | None = Field(None, gt=0, description="truncate the lognormal above, m")
    scale: float | Literal["auto"] = Field("auto", description="factor applied to drawn diameters")
    label: str = ""

    @model_validator(mode="after")
    def _complete(self) -> PSD:
        if self.kind in ("sieve", "laser") and not self.file:
            raise ValueError(f"particles.psd.file is required when particles.psd.kind = {self.kind!r}")
        if self.kind == "lognormal" and (self.median is None or self.gsd is None):
            raise ValueError("particles.psd.median and particles.psd.gsd are required for a lognormal PSD")
        given = [k for k in ("d10", "d50", "d90", "basis", "fit") if getattr(self, k) is not None]
        if self.kind != "quantiles" and given:
            raise ValueError(f"particles.psd.{given[0]} is used only with particles.psd.kind = 'quantiles'")
        if self.kind == "quantiles":
            from .psd import check_quantiles

            check_quantiles(self.d10, self.d50, self.d90)
        if isinstance(self.scale, float) and self.scale <= 0:
            raise ValueError(f"particles.psd.scale = {self.scale:g} must be > 0 or 'auto'")
        return self


class Particles(_Section):
    """Spheres to insert (docs/spec.md §2). ``diameter`` is the monodisperse diameter, or the number-mean
    diameter a PSD is scaled to (m); ``density`` is the solid density (kg/m³). With ``coarse_grain``
    = α > 1 these are the real powder's sizes and the engines simulate ``count`` spheres α times
    larger (:mod:`hopperflow.model.coarse`)."""

    count: int = Field(400_000, gt=0, description="number of spheres requested")
    diameter: float = Field(0.1, gt=0, description="diameter d, m")
    density: float = Field(3000.0, gt=0, description="solid density rho, kg/m^3")
    psd: PSD | None = None
    initial_velocity: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="m/s")
    # None (the default) is 1: a scenario without it keeps its fingerprint and scenario.toml
    coarse_grain: float | None = Field(
        None,
        description="alpha >= 1: each simulated sphere stands for alpha^3 real ones of diameter d/alpha "
        "(diameter / psd are the real sizes; hopperflow.model.coarse, docs/physics.md)",
    )

    @field_validator("coarse_grain")
    @classmethod
    def _coarse_grain_range(cls, v):
        if v is not None and not (1.0 <= v <= COARSE_GRAIN_MAX):
            raise ValueError(
                f"allowed range 1 <= particles.coarse_grain <= {COARSE_GRAIN_MAX:g} (1: no coarse-graining; "
                "< 1 would make the simulated spheres smaller than the real ones)"
            )
        return v


class Material(_Section):
    """Elastic and frictional constants (docs/spec.md §3). Walls are of the particle's material unless
    ``wall_*`` fields are set."""

    youngs_modulus: float = Field(7.1e7, gt=0, description="E, Pa")
    poisson_ratio: float = Field(0.33, gt=-1.0, lt=0.5, description="nu, in (-1, 0.5)")
    restitution: float = Field(0.5, gt=0.0, le=1.0, description="normal restitution e, in (0, 1]")
    friction: float = Field(0.5, ge=0.0, le=1.0e4, description="Coulomb friction mu")
    wall_youngs_modulus: float | None = Field(None, gt=0, description="Pa; None = particle's")
    wall_poisson_ratio: float | None = Field(None, gt=-1.0, lt=0.5)
    wall_friction: float | None = Field(None, ge=0.0, le=1.0e4)
    wall_restitution: float | None = Field(None, gt=0.0, le=1.0)
    # the sub-models' wall values (docs/physics.md, contact sub-models; ranges checked with the sub-models, model/contact/model.py)
    wall_surface_energy: float | None = Field(None, description="J/m^2; None = contact.surface_energy")
    wall_cohesion_energy_density: float | None = Field(None, description="J/m^3; None = the particles'")
    wall_rolling_friction: float | None = Field(None, description="mu_r at walls; None = the particles'")
    wall_rolling_stiffness: float | None = Field(None, description="N/m; None = the particles'")
    wall_rolling_damping: float | None = Field(None, description="None = the particles'")
    wall_twisting_stiffness: float | None = Field(None, description="N m/rad; None = the particles'")
    wall_twisting_damping: float | None = Field(None, description="None = the particles'")
    wall_twisting_friction: float | None = Field(None, description="m; None = the particles'")

    def wall_values(self) -> tuple[float, float, float, float]:
        """(E_wall Pa, ν_wall, e_wall, μ_wall): the wall's value where set, else the particle's —
        resolved here once for every engine."""
        return (
            self.wall_youngs_modulus if self.wall_youngs_modulus is not None else self.youngs_modulus,
            self.wall_poisson_ratio if self.wall_poisson_ratio is not None else self.poisson_ratio,
            self.wall_restitution if self.wall_restitution is not None else self.restitution,
            self.wall_friction if self.wall_friction is not None else self.friction,
        )

    def particle_pair(self):
        """Particle against particle (:class:`hopperflow.model.materials.MaterialPair`)."""
        from .materials import MaterialPair

        E, nu = self.youngs_modulus, self.poisson_ratio
        return MaterialPair(E, nu, self.restitution, self.friction, E, nu)

    def wall_pair(self):
        """Particle against wall (:class:`hopperflow.model.materials.MaterialPair`)."""
        from .materials import MaterialPair

        Ew, nuw, ew, muw = self.wall_values()
        return MaterialPair(self.youngs_modulus, self.poisson_ratio, ew, muw, Ew, nuw)


SUBMODEL_KINDS = ("normal", "damping", "tangential", "rolling", "twisting", "cohesion")

KT_RANGE = (
    "allowed range: kt > 0 Pa (omit it for the derived 4G/(2 - nu)); kt = 0 is refused because "
    "gran/hertz/history divides by kt in its Coulomb rescale, so a sliding contact would have no "
    "defined tangential history (LAMMPS: 0/0)"
)


class Contact(_Section):
    """Force law (docs/spec.md §3).

    ``hertz_mindlin``: Hertz normal force with Mindlin no-slip tangential stiffness, damping
    from ``material.restitution`` (the recommended default).
    ``hertz_history``: LAMMPS ``gran/hertz/history``; ``kn``, ``kt`` (Pa), ``gamma_n``,
    ``gamma_t`` (1/(m·s)) are derived from the material when None (docs/spec.md §3.1).
    """

    law: str = Field("hertz_mindlin", description="a registered law (hopperflow.model.contact.registry)")
    kn: float | None = Field(None, gt=0, description="hertz_history normal stiffness, Pa")
    kt: float | None = Field(None, description="hertz_history tangential stiffness, Pa (> 0)")
    gamma_n: float | None = Field(None, ge=0, description="hertz_history normal damping, 1/(m s)")
    gamma_t: float | None = Field(None, ge=0, description="hertz_history tangential damping, 1/(m s)")
    tangential_damping: bool = Field(True, description="LAMMPS dampflag")
    # docs/physics.md, contact sub-models: a model composed of sub-models (LAMMPS pair_style granular's names); setting any
    # of these makes law = "composed" (model/contact/model.py, contact/submodels/)
    normal: str | None = Field(None, description="hooke, hertz, hertz/material, dmt, jkr")
    damping: str | None = Field(None, description="velocity, mass_velocity, viscoelastic, tsuji, coeff_restitution")
    tangential: str | None = Field(None, description="linear_nohistory, linear_history, mindlin, mindlin_rescale")
    rolling: str | None = Field(None, description="none, sds, epsd")
    twisting: str | None = Field(None, description="none, marshall, sds")
    cohesion: str | None = Field(None, description="none, sjkr")
    surface_energy: float | None = Field(
        None, description="gamma, J/m^2 (JKR pull-off 3 pi gamma R*, DMT 4 pi gamma R*)"
    )
    cohesion_energy_density: float | None = Field(None, description="sjkr k_coh, J/m^3")
    rolling_friction: float | None = Field(None, description="mu_r (rolling torque <= mu_r R* F_n)")
    rolling_stiffness: float | None = Field(None, description="sds k_r, N/m")
    rolling_damping: float | None = Field(None, description="sds gamma_r kg/s; epsd N m s")
    twisting_stiffness: float | None = Field(None, description="sds k_tw, N m/rad")
    twisting_damping: float | None = Field(None, description="sds gamma_tw, N m s/rad")
    twisting_friction: float | None = Field(None, description="sds mu_tw, m")
    normal_stiffness: float | None = Field(None, description="hooke k_n N/m, hertz k_n Pa")
    normal_damping: float | None = Field(None, description="velocity kg/s, mass_velocity 1/s, viscoelastic 1/(m s)")
    tangential_stiffness: float | None = Field(None, description="linear_history N/m, mindlin Pa (unset: 8 G*)")
    tangential_damping_ratio: float | None = Field(None, description="x_gamma_t: gamma_t = x gamma_n (default 0.5)")
    parameters: dict[str, float] | None = Field(None, description="a plugin sub-model's own parameters, by name")
    # the scenario's particles section, set by the scenario's validation: choice_of scales γ and
    # k_coh by its coarse_grain (hopperflow.model.coarse), also after s.particles.coarse_grain = α;
    # not a field, so never written to scenario.toml
    _particles: Any = PrivateAttr(None)

    @model_validator(mode="before")
    @classmethod
    def _composed(cls, data):
        # a sub-model (or a sub-model parameter) given without a law, or over the default
        # hertz_mindlin (whose decomposition is the composed defaults: hertz/material,
        # coeff_restitution, mindlin), composes a model
        from .contact.model import PARAMETER_FIELDS

        if (
            isinstance(data, dict)
            and data.get("law", "hertz_mindlin") == "hertz_mindlin"
            and (any(data.get(k) is not None for k in SUBMODEL_KINDS + PARAMETER_FIELDS) or data.get("parameters"))
        ):
            data = dict(data, law="composed")
        return data

    @model_validator(mode="after")
    def _submodels(self) -> Contact:
        from .contact.model import check_contact_section

        check_contact_section(self)
        return self

    @field_validator("law")
    @classmethod
    def _registered(cls, v):
        from .contact.registry import law_names

        names = law_names()  # the plugins' laws included (hopperflow.plugins)
        if v not in names:
            raise ValueError(f"expected one of {', '.join(repr(n) for n in names)}")
        return v

    @field_validator("kt")
    @classmethod
    def _kt_positive(cls, v):
        # gran/hertz/history (LAMMPS and ours) rescales the stored tangential displacement at the
        # Coulomb limit by dividing by kt: with kt = 0 a sliding contact has no defined history
        # (LAMMPS: 0/0), so kt = 0 is refused rather than given a tangential force of 0
        if v is not None and not v > 0:
            raise ValueError(KT_RANGE)
        return v


class Protocol(_Section):
    """Fill, release and stop (docs/spec.md §4–5). Times in s."""

    timestep: float | Literal["auto"] = Field("auto", description="s, or 'auto'")
    force_timestep: bool = Field(False, description="accept a fixed timestep above the stable limit")
    steps_per_contact: float = Field(20.0, ge=10.0, description="auto: Hertz contact time / dt")
    fill_time: float = Field(10.0, ge=0, description="duration of the fill (insert + settle), s")
    max_fill_time: float | None = Field(
        None,
        gt=0,
        description="a fill not complete (all spheres in, bed settled) at fill_time goes on "
        "up to this, s (default 3 × fill_time; = fill_time: never longer)",
    )
    settle_kinetic_energy: float | None = Field(
        None, gt=0, description="end the fill early below this kinetic energy per particle, J"
    )
    insertion_interval: float | Literal["auto"] = Field("auto", description="s between insertion waves")
    insertion_packing: float = Field(0.4, gt=0.0, le=0.5, description="solid fraction of an insertion wave")
    run_time: float = Field(100.0, gt=0, description="duration of the discharge, s")
    stop_when_empty: bool = True
    clog_time: float | None = Field(None, gt=0, description="stop when nothing is discharged for this long, s")
    seed: int = Field(12345, ge=0)
    max_overlap_ratio: float = Field(0.35, gt=0.0, le=1.0, description="abort above this overlap / d")

    @field_validator("timestep", "insertion_interval")
    @classmethod
    def _positive_or_auto(cls, v, info):
        if isinstance(v, float) and v <= 0:
            raise ValueError(f"protocol.{info.field_name} = {v:g} must be > 0 s or 'auto'")
        return v

    @model_validator(mode="after")
    def _fill_cap(self) -> Protocol:
        if self.max_fill_time is not None and self.max_fill_time < self.fill_time:
            raise ValueError(
                f"protocol.max_fill_time = {self.max_fill_time:g} s must be >= protocol.fill_time "
                f"= {self.fill_time:g} s"
            )
        return self

    @property
    def fill_cap(self) -> float:
        """The longest fill, s: max_fill_time, or 3 × fill_time when not given."""
        return self.max_fill_time if self.max_fill_time is not None else 3.0 * self.fill_time


class Output(_Section):
    sample_interval: float = Field(0.05, gt=0, description="time-series row interval (flow-rate bin), s")
    snapshot_interval: float | None = Field(None, gt=0, description="particle snapshots every, s")
    checkpoint_interval: float = Field(60.0, gt=0, description="wall-clock seconds between checkpoints")
    vtk: bool = True
    lammps_dump: bool = True
    movie: bool = Field(
        False, description="make movie.gif of the discharge from the snapshots at the end (needs snapshot_interval)"
    )
    # coarse-grained fields (docs/fields.md, hopperflow.measure.fields_run); None = off / the default
    fields: bool | None = Field(None, description="record CG fields, wall stress, p_outlet (default off)")
    fields_interval: float | None = Field(None, gt=0, description="s between field samples (10 x sample_interval)")
    fields_width: float | None = Field(None, gt=0, description="CG kernel width, m (mean diameter)")
    fields_kernel: Literal["gauss", "lucy"] | None = Field(None, description="CG kernel (gauss)")
    fields_window: float | None = Field(None, gt=0, description="length of the discharge windows, s (1.0)")
    fields_windows: list[tuple[float, float]] | None = Field(None, description="explicit windows [[t0, t1], ...], s")


class Engine(_Section):
    name: str = Field("native", description="a registered engine (hopperflow.engines.registry)")
    threads: int = Field(0, ge=0, description="CPU threads (0 = all cores)")
    ranks: int = Field(1, ge=1, description="MPI ranks (lammps)")
    lammps_command: str | None = Field(None, description="site LAMMPS command, e.g. 'srun lmp'")


class Scenario(_Section):
    name: str = "scenario"
    hopper: Hopper = Hopper()
    particles: Particles = Particles()
    material: Material = Material()
    contact: Contact = Contact()
    protocol: Protocol = Protocol()
    output: Output = Output()
    engine: Engine = Engine()

    @field_validator("name")
    @classmethod
    def _safe_name(cls, v: str) -> str:
        from .names import check_name

        return check_name(v, "name", segments=True)  # it names the default directory runs/<name>

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        d = self.particles.diameter
        D = self.hopper.outlet_diameter
        if self.particles.psd is None and D <= d:
            raise ValueError(
                f"hopper.outlet_diameter = {D:g} m cannot pass a particle of particles.diameter = "
                f"{d:g} m: the outlet must be wider than one particle (D/d > 1)"
            )
        from .contact.model import check_wall_values

        check_wall_values(self)
        if 2 * self.hopper.cylinder_radius <= 2 * d:
            raise ValueError(
                f"hopper.cylinder_radius = {self.hopper.cylinder_radius:g} m is too small for "
                f"particles.diameter = {d:g} m"
            )
        o = self.output
        if o.fields or o.fields_width is not None or o.fields_windows:  # (docs/fields.md)
            from .fieldspec import check_fields

            check_fields(self)
        return self

    @model_validator(mode="after")
    def _coarse_grained(self) -> Scenario:
        # α ≥ 1 checked (orifice, unscalable parameters) and handed to the contact model
        # (hopperflow.model.coarse): init and run both refuse a bad one
        from .coarse import check_coarse_grain

        check_coarse_grain(self)
        self.contact._particles = self.particles
        return self

    @model_validator(mode="after")
    def _orifice_passes(self) -> Scenario:
        from .vessels import check_orifice

        check_orifice(self)  # the orifice wider than the largest sphere, a PSD's included
        return self

    @model_validator(mode="after")
    def _physical(self) -> Scenario:
        # every physical field within a range a real simulation can have (checks.PHYSICAL_RANGES)
        from .ranges import range_problems

        if problems := range_problems(self):
            raise ValueError("; ".join(problems))
        return self

    # ------------------------------------------------------------------ I/O
    def to_dict(self) -> dict[str, Any]:
        return _drop_none(self.model_dump(mode="json"))

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())

    def write(self, path: str | Path) -> None:
        Path(path).write_text(self.to_toml())


def _drop_none(obj):
    """TOML has no null: fields left at None are omitted (and so read back as None)."""
    if isinstance(obj, dict):
        return {k: _drop_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, (list, tuple)):
        return [_drop_none(v) for v in obj]
    return obj


def short(value: Any, limit: int = 80) -> str:
    """``repr(value)``, cut to ``limit`` characters (a 100 000-character value is not echoed)."""
    r = repr(value)
    return r if len(r) <= limit else f"{r[: limit - 20]}... ({len(r)} characters)"


def _format_validation_error(err: ValidationError, source: str) -> str:
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"] if not str(p).startswith("function-after"))
        msg = e["msg"].removeprefix("Value error, ")
        value = e.get("input")
        if e["type"] == "finite_number":
            lines.append(
                f"{source}: {loc} = {short(value)}: must be a finite number (inf, nan and numbers "
                "beyond ±1.8e308 are refused)"
            )
        elif e["type"] == "extra_forbidden":
            lines.append(f"{source}: unknown field '{loc}' (value {short(value)}); check the spelling")
        elif isinstance(value, dict):
            lines.append(f"{source}: {msg}" if not loc else f"{source}: {loc}: {msg}")
        else:
            lines.append(f"{source}: {loc} = {short(value)}: {msg}")
    return "\n".join(lines)


def from_dict(data: dict[str, Any], source: str = "scenario") -> Scenario:
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(_format_validation_error(err, source)) from None


def preset_dict(name: str) -> dict[str, Any]:
    if name not in PRESETS:
        raise ScenarioError(f"unknown preset '{name}'; presets are: {', '.join(PRESETS)}")
    text = resources.files("hopperflow.presets").joinpath(f"{name}.toml").read_text()
    return tomllib.loads(text)


def parse_override(item: str) -> tuple[list[str], Any]:
    """``section.field=value`` → (path, value); the value is read as a TOML literal when it is one."""
    if "=" not in item:
        raise ScenarioError(f"--set {short(item)}: expected section.field=value")
    key, raw = item.split("=", 1)
    path = [p for p in key.strip().split(".") if p]
    if not path:
        raise ScenarioError(f"--set {short(item)}: empty field name")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return path, value


def set_dotted(data: dict[str, Any], path: list[str], value: Any) -> None:
    """data[path[0]][path[1]]... = value, creating sections; ValueError names a path element
    that is a value, not a section."""
    node = data
    for p in path[:-1]:
        child = node.get(p)
        if child is None:
            child = node[p] = {}
        if not isinstance(child, dict):
            raise ValueError(f"'{p}' is a value, not a section")
        node = child
    node[path[-1]] = value


def apply_overrides(data: dict[str, Any], overrides: list[str] | tuple[str, ...] | str) -> dict[str, Any]:
    if isinstance(overrides, str):  # one override, not a sequence of one-character ones
        overrides = [overrides]
    for item in overrides:
        if not isinstance(item, str):
            raise ScenarioError(f"override {short(item)}: expected a string section.field=value")
        path, value = parse_override(item)
        try:
            set_dotted(data, path, value)
        except ValueError as err:
            raise ScenarioError(f"--set {short(item)}: {err}") from None
    return data


def load_scenario(spec: str | Path, overrides: list[str] | tuple[str, ...] | str = ()) -> Scenario:
    """A preset name or a TOML path, with ``section.field=value`` overrides applied (a list of
    them, or one string)."""
    if not isinstance(spec, (str, Path)):
        raise ScenarioError(f"scenario: expected a preset name or a TOML path, got {type(spec).__name__}")
    spec = str(spec)
    if spec in PRESETS:
        data, source = preset_dict(spec), f"preset '{spec}'"
    else:
        path = Path(spec)
        if not path.is_file():
            raise ScenarioError(f"scenario '{spec}' is neither a preset ({', '.join(PRESETS)}) nor a TOML file")
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as err:
            raise ScenarioError(f"{path}: not valid TOML: {err}") from None
        except UnicodeDecodeError as err:
            raise ScenarioError(f"{path}: not a UTF-8 text file ({err.reason} at byte {err.start})") from None
        except OSError as err:
            raise ScenarioError(f"{path}: cannot be read ({err.strerror})") from None
        source = str(path)
        # a sieve file named relative to the scenario file
        psd = data.get("particles", {}).get("psd")
        if isinstance(psd, dict) and psd.get("file") and not Path(psd["file"]).is_absolute():
            cand = path.parent / psd["file"]
            if cand.exists():
                psd["file"] = str(cand.resolve())
        hop = data.get("hopper", {})  # a vessel profile file, too
        if isinstance(hop, dict) and hop.get("profile_file") and not Path(hop["profile_file"]).is_absolute():
            cand = path.parent / hop["profile_file"]
            if cand.exists():
                hop["profile_file"] = str(cand.resolve())
    data = apply_overrides(data, overrides)
    return from_dict(data, source)
