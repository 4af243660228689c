"""The native simulation: a fixed model (walls, law constants, time step) and a changing state
(the particle-state table, contact lists), advanced by the numba kernels in :mod:`.kernels`.

``Simulation(state, walls, law, dt).step(n)`` needs no scenario; ``Simulation(scenario)`` (or
:meth:`Simulation.from_scenario`) builds the same from a scenario. Python only runs between
reports: insertion, removal of discharged particles with a spatial re-sort, measurements and
checkpoints. The step loop itself runs inside numba.

The per-particle arrays are declared once, in :data:`PARTICLE_FIELDS`: allocation, insertion,
the spatial re-sort, checkpoints and the bed files all follow that table. A GPU engine subclasses
:class:`Simulation` and overrides only the hot loops (:meth:`Simulation.advance` and the rebuild's
:meth:`Simulation._build_lists`), keeping the state table on the host between reports.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba
import numpy as np

from ...io.particles import ParticleSet
from ...model import materials as mat
from ...model.contact.calibration import law_constants  # noqa: F401  (re-exported)
from ...model.contact.registry import ContactLaw, get_law
from ...model.setup import Setup, as_setup
from ...model.walls import WallModel, WallSet, check_packed
from ..base import SKIN_FRACTION, SimulationError
from . import kernels as K

# --------------------------------------------------------------------------- the state table


@dataclass(frozen=True)
class ParticleField:
    """One per-particle array: name, shape after the particle axis ("walls" = one row per wall
    element), dtype, unit, how a newly added particle's row is made from the added
    :class:`ParticleSet` (``new(p, sim)``), and the key under which a bed file keeps it
    (``bed``: a ParticleSet attribute, or ``extra:<key>`` for engine state; None: not kept)."""

    name: str
    tail: tuple
    dtype: type
    unit: str
    new: Callable
    bed: str | None = None
    sort: bool = True  # permuted by the spatial re-sort (x0 is reset instead)


def _zeros(p, sim, tail, dtype=float):
    return np.zeros((len(p),) + tail, dtype)


PARTICLE_FIELDS: tuple[ParticleField, ...] = (
    ParticleField("x", (3,), float, "m", lambda p, s: p.positions, "positions"),
    ParticleField("v", (3,), float, "m/s", lambda p, s: p.velocities, "velocities"),
    ParticleField("w", (3,), float, "rad/s", lambda p, s: p.omegas, "omegas"),
    # the first half kick uses the force at rest: gravity
    ParticleField("f", (3,), float, "N", lambda p, s: p.masses[:, None] * s.gvec, "extra:forces"),
    ParticleField("tq", (3,), float, "N m", lambda p, s: _zeros(p, s, (3,)), "extra:torques"),
    ParticleField("rad", (), float, "m", lambda p, s: 0.5 * p.diameters),
    ParticleField("mass", (), float, "kg", lambda p, s: p.masses),
    ParticleField("density", (), float, "kg/m^3", lambda p, s: p.densities, "densities"),
    ParticleField(
        "inv_inertia",
        (),
        float,
        "1/(kg m^2)",
        lambda p, s: 1.0 / (0.4 * p.masses * (0.5 * p.diameters) * (0.5 * p.diameters)),
    ),
    ParticleField("alive", (), np.uint8, "1", lambda p, s: np.ones(len(p), np.uint8)),
    ParticleField("x0", (3,), float, "m", lambda p, s: p.positions, sort=False),
    ParticleField("wmask", (), np.int64, "bits", lambda p, s: _zeros(p, s, (), np.int64)),
    # "hist": 3 floats per contact for the preset laws, contact.model.N_HIST for a composed model
    ParticleField(
        "whist",
        ("walls", "hist"),
        float,
        "m",
        lambda p, s: _zeros(p, s, (s.walls.shape[0], s.hist_width)),
        "extra:wall_hist",
    ),
    ParticleField("wovl", (), float, "1", lambda p, s: _zeros(p, s, ())),
    # 1-based insertion order: a sphere's id in snapshots
    ParticleField(
        "pid",
        (),
        np.int64,
        "1",
        lambda p, s: np.arange(s.inserted_count + 1, s.inserted_count + len(p) + 1, dtype=np.int64),
    ),
)
PARTICLE_FIELD_NAMES = tuple(fd.name for fd in PARTICLE_FIELDS)
# what a checkpoint keeps besides the particle table (contact lists, walls, overlap maxima)
LIST_ARRAYS = ("off", "nbr", "hist", "chunks", "walls", "ovl")


def history_rows(h: np.ndarray, width: int) -> np.ndarray:
    """Contact history rows (..., w) as rows of ``width`` floats: a bed saved by a preset law
    (3 floats, the tangential slip) loaded by a composed model (contact.model.N_HIST: the slip
    in the first 3, the touch flag set for the contacts that hold one) or the other way round
    (the slip kept)."""
    w = h.shape[-1]
    if w == width:
        return h
    out = np.zeros(h.shape[:-1] + (width,))
    k = min(3, w, width)
    out[..., :k] = h[..., :k]
    if width > 3 and w == 3:
        from ...model.contact.model import H_TOUCH

        out[..., H_TOUCH] = np.any(h != 0.0, axis=-1)
    return out


def _tail(fd: ParticleField, nw: int, hw: int = 3) -> tuple:
    return tuple(nw if d == "walls" else hw if d == "hist" else d for d in fd.tail)


@dataclass(frozen=True)
class LawSetup:
    """The contact law of a simulation: the registry entry and its packed constants
    particle–particle (``pp``) and particle–wall (``pw``)."""

    law: ContactLaw
    pp: np.ndarray
    pw: np.ndarray
    model: object = None  # a composed model's contact.model.ModelChoice (docs/physics.md, contact sub-models)

    @classmethod
    def from_scenario(cls, s, bed: ParticleSet | None = None) -> LawSetup:
        """The scenario's law at its reference impacts (``bed``: the starting bed of a run); ``s``:
        a resolved :class:`~hopperflow.model.setup.Setup` or a scenario (resolved here)."""
        return cls.from_setup(as_setup(s, bed))

    @classmethod
    def from_setup(cls, setup: Setup) -> LawSetup:
        """The resolved setup's law and its constants per contact kind (writeable copies: the
        kernels take plain arrays, the setup's are read-only)."""
        c = setup.contact
        return cls(c.entry, np.array(c.pp), np.array(c.pw), c.model)

    @classmethod
    def from_material(cls, name: str, material, *, reference: dict | None = None, contact=None) -> LawSetup:
        """From a scenario's ``material`` section (particle and wall values); ``reference``:
        {"particle_particle": {m_eff, r_eff, impact_speed}, "particle_wall": {...}} for a law that
        calibrates its damping at a reference impact (hertz_history without contact.gamma_n)."""
        law = get_law(name)
        ref = reference or {}
        pp = law.parameters(material.particle_pair(), ref.get("particle_particle"), contact)
        pw = law.parameters(material.wall_pair(), ref.get("particle_wall"), contact)
        return cls(law, law.pack(pp), law.pack(pw))


def _outside_reach(model, z_exit: float) -> float:
    """The height (m) up to which a sphere outside the vessel may have come round the outlet's
    free end along the outer face of the outlet pipe: the top of the outline's lowest segment
    when that segment is vertical (a pipe or throat), else the exit ``z_exit``."""
    outline = getattr(model, "outline", None)
    if outline is not None and len(outline) >= 2:
        (r0, z0), (r1, z1) = outline[0], outline[1]
        if abs(float(r1) - float(r0)) <= 1e-12 * max(abs(float(r0)), 1.0) and float(z1) > float(z0):
            return float(z1)
    return z_exit


class Simulation:
    """State arrays (see :data:`PARTICLE_FIELDS` and the kernels module docstring for shapes and
    units) and the stepping loop."""

    max_overlap_ratio = 0.35  # check_health's default limit (overlap / diameter)
    engine_name = "native"  # the run's info["engine"] (a subclass for another backend renames it)

    if TYPE_CHECKING:  # for mypy only: the PARTICLE_FIELDS arrays (x, v, rad, ...) are set by setattr

        def __getattr__(self, name: str) -> np.ndarray: ...

    def __init__(
        self,
        state=None,
        walls=None,
        law: LawSetup | None = None,
        dt: float | None = None,
        *,
        box: np.ndarray | None = None,
        skin: float | None = None,
        gravity=None,
        threads: int | None = None,
        max_diameter: float | None = None,
        expected_count: int | None = None,
        margin: float = 0.1,
        bed: ParticleSet | None = None,
    ):
        """``state``: the particles to start from (a :class:`ParticleSet`, may be None = none yet);
        ``walls``: a :class:`WallModel` (or a packed :class:`WallSet` / (n, N_WALL_COLS) array);
        ``law``: a :class:`LawSetup`; ``dt``: time step (s). ``box`` (3, 2) m defaults to the
        walls' outline plus ``margin``; ``skin`` (m) to SKIN_FRACTION × ``max_diameter`` (default:
        the largest sphere of ``state``); ``gravity`` (3,) m/s² to (0, 0, −9.81).

        ``Simulation(scenario, threads=..., walls=array, gravity=..., bed=...)`` is the scenario
        form (:meth:`from_scenario`); there ``walls`` replaces the hopper's walls (physics tests)
        and ``bed``, the starting bed of a run (``--from``), sizes the time step, the law's
        reference impacts and the neighbour cells with its diameters and count, not
        ``particles.*``."""
        if isinstance(state, Setup) or hasattr(state, "hopper"):  # a resolved setup, or a scenario
            self._init_scenario(as_setup(state, bed), threads=threads, walls=walls, gravity=gravity, bed=bed)
            return
        if law is None or dt is None or walls is None:
            raise TypeError("Simulation(state, walls, law, dt): walls, law and dt are required")
        p = state if state is not None else ParticleSet(np.zeros((0, 3)), np.zeros(0), np.zeros(0))
        dmax = max_diameter if max_diameter is not None else float(np.max(p.diameters, initial=0.0))
        if not dmax > 0:
            raise ValueError("Simulation: give max_diameter (m) when starting without particles")
        model = walls if isinstance(walls, WallModel) else None
        if box is None:
            if model is None:
                raise ValueError("Simulation: give box (3, 2) m with packed walls")
            box = model.bounds(margin)
        self._setup(
            walls=walls,
            law=law,
            dt=dt,
            box=np.asarray(box, float),
            skin=SKIN_FRACTION * dmax if skin is None else skin,
            dmax=dmax,
            count=expected_count if expected_count is not None else max(len(p), 1),
            gravity=gravity,
            threads=threads,
        )
        self.wall_model = model
        # discharge is counted below the lowest point of the walls (else the box's floor + margin)
        self.z_exit = (
            float(np.min(np.asarray(model.outline)[:, 1]))
            if model is not None and model.outline
            else float(self.box_lo[2] + margin)
        )
        if len(p):
            self.add_particles(p)

    @classmethod
    def from_scenario(
        cls, scenario, threads: int | None = None, *, walls=None, gravity=None, bed: ParticleSet | None = None
    ):
        """``scenario``: a resolved :class:`~hopperflow.model.setup.Setup`, or a scenario (resolved here)."""
        return cls(scenario, threads=threads, walls=walls, gravity=gravity, bed=bed)

    def _init_scenario(self, setup: Setup, threads=None, walls=None, gravity=None, bed=None) -> None:
        """The scenario form: every value from the resolved ``setup`` (time step, the run's largest
        sphere and count, the walls, the law's constants, the box), none derived here."""
        self.scenario = setup
        self.ts = setup.timestep
        dmax = setup.particles.run_max_diameter
        model = setup.walls
        wallset = model.pack()  # this simulation's own rows (its cap opens and closes)
        if walls is not None:  # (then wall_model is None, below)
            wallset = WallSet(np.ascontiguousarray(walls, dtype=float), [], -1)
        self._setup(
            walls=wallset,
            law=LawSetup.from_setup(setup),
            dt=self.ts.dt,
            box=np.array(setup.box),
            skin=SKIN_FRACTION * dmax,
            dmax=dmax,
            count=setup.particles.run_count,
            gravity=gravity,
            threads=threads,
        )
        self.wall_model = model if walls is None else None
        self.hopper_model = model
        self.z_exit = setup.hopper.z_exit
        self.max_overlap_ratio = setup.protocol.max_overlap_ratio

    def _setup(
        self,
        *,
        walls,
        law: LawSetup,
        dt: float,
        box: np.ndarray,
        skin: float,
        dmax: float,
        count: int,
        gravity,
        threads,
    ) -> None:
        # numba's thread count is process-wide: set it every time (threads falsy = every core,
        # NUMBA_NUM_THREADS), or a run after one with threads=1 in the same process would inherit 1
        every = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]  # set at import
        numba.set_num_threads(min(threads, every) if threads else every)
        self.nchunk = numba.get_num_threads()
        self.dt = float(dt)
        self.g = mat.GRAVITY
        self.gvec = np.array([0.0, 0.0, -self.g]) if gravity is None else np.asarray(gravity, float)
        self.law = law
        self.pp, self.pw = law.pp, law.pw
        # a law with its own scalar force function gets kernels compiled for it; a composed
        # model (docs/physics.md, contact sub-models) its own force kernels, with history rows of N_HIST floats
        self.hist_width = 3
        if law.model is not None:
            from ...model.contact.model import N_HIST
            from . import kernels_model

            self.kernels = kernels_model.specialise(law.model)
            self.hist_width = N_HIST
        else:
            self.kernels = K if law.law.scalar is None else K.specialise(law.law.scalar)
        if isinstance(walls, WallModel):
            walls = walls.pack()
        elif not isinstance(walls, WallSet):
            walls = WallSet(np.ascontiguousarray(walls, dtype=float), [], -1)
        check_packed(walls.elements, walls.names)  # an unknown element kind is an error, never a disc
        self.wallset = walls
        self.walls = self.wallset.elements
        self.box_lo = np.ascontiguousarray(box[:, 0])
        self.box_hi = np.ascontiguousarray(box[:, 1])
        self.skin = skin
        cell = dmax + self.skin
        # no more than ~4 cells per requested particle: a huge, nearly empty grid costs more
        # to sweep than the extra candidate pairs of a coarser one
        box_volume = float(np.prod(self.box_hi - self.box_lo))
        cell = max(cell, (box_volume / (4.0 * count + 1000.0)) ** (1.0 / 3.0))
        self.dims = np.maximum(1, np.floor((self.box_hi - self.box_lo) / cell)).astype(np.int64)
        # cubic cells at least `cell` wide in every direction
        self.inv_cell = float(np.min(self.dims / (self.box_hi - self.box_lo)))
        self.time = 0.0
        self.steps = 0
        self.rebuilds = 0
        self.particle_steps = 0
        self.inserted_mass = 0.0
        self.inserted_count = 0
        self._alloc(0)

    # ------------------------------------------------------------------ arrays
    def _alloc(self, n: int) -> None:
        nw = self.walls.shape[0]
        for fd in PARTICLE_FIELDS:
            setattr(self, fd.name, np.zeros((n,) + _tail(fd, nw, self.hist_width), fd.dtype))
        self.off = np.zeros(n + 1, np.int64)
        self.nbr = np.zeros(1, np.int64)
        self.hist = np.zeros((1, self.hist_width))
        self.chunks = np.zeros(self.nchunk + 1, np.int64)
        self.fbuf = np.zeros((self.nchunk, n, 3))
        self.tbuf = np.zeros((self.nchunk, n, 3))
        self.spill_hi = np.zeros(self.nchunk, np.int64)
        self.ovl = np.zeros(self.nchunk)

    @property
    def n(self) -> int:
        return self.x.shape[0]

    def add_particles(self, p: ParticleSet) -> None:
        """Append spheres (they start with no contact history) and rebuild."""
        k = len(p)
        if k == 0:
            return
        n0 = self.n
        nw = self.walls.shape[0]
        for fd in PARTICLE_FIELDS:
            new: np.ndarray = np.asarray(fd.new(p, self), fd.dtype).reshape((k,) + _tail(fd, nw, self.hist_width))
            setattr(self, fd.name, np.concatenate([getattr(self, fd.name), new]))
        self.off = np.concatenate([self.off, np.full(k, self.off[-1])])
        self.inserted_mass += float(p.masses.sum())
        self.inserted_count += k
        if "pair_i" in p.extra and n0 == 0:
            self._restore_pairs(p.extra)
        self.full_rebuild()

    def _restore_pairs(self, extra: dict) -> None:
        """Contact history saved with a bed: pairs (i, j, s) and wall histories."""
        i = extra["pair_i"].astype(np.int64)
        j = extra["pair_j"].astype(np.int64)
        s = history_rows(np.asarray(extra["pair_hist"], float).reshape(len(i), -1), self.hist_width)
        order = np.lexsort((j, i))
        i, j, s = i[order], j[order], s[order]
        counts = np.bincount(i, minlength=self.n)
        self.off = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self.nbr = j.copy() if len(j) else np.zeros(1, np.int64)
        self.hist = s.copy() if len(s) else np.zeros((1, self.hist_width))
        for fd in PARTICLE_FIELDS:  # engine state the bed kept (forces, torques, wall histories)
            if fd.bed and fd.bed.startswith("extra:"):
                a = extra.get(fd.bed[len("extra:") :])
                if a is not None and fd.name == "whist" and a.ndim == 3:
                    a = history_rows(a, self.hist_width)  # a bed of another law's history width
                if a is not None and a.shape == getattr(self, fd.name).shape:
                    getattr(self, fd.name)[:] = a
                    if fd.name == "whist":
                        self.wmask[:] = (1 << self.walls.shape[0]) - 1

    def full_rebuild(self) -> None:
        """Drop particles that left the box, sort the rest by cell (memory locality), rebuild the
        lists and carry every contact history over."""
        K.kill_escaped(self.x, self.alive, self.box_lo, self.box_hi)
        keep = np.nonzero(self.alive)[0]
        cell = np.floor((self.x[keep] - self.box_lo) * self.inv_cell).astype(np.int64)
        cell = np.clip(cell, 0, self.dims - 1)
        key = (cell[:, 2] * self.dims[1] + cell[:, 1]) * self.dims[0] + cell[:, 0]
        perm = keep[np.argsort(key, kind="stable")].astype(np.int64)
        old_off, old_nbr, old_hist = self.off, self.nbr, self.hist
        for fd in PARTICLE_FIELDS:
            if fd.sort:
                setattr(self, fd.name, np.ascontiguousarray(getattr(self, fd.name)[perm]))
        n = len(perm)
        self.x0 = self.x.copy()
        self.fbuf = np.zeros((self.nchunk, n, 3))
        self.tbuf = np.zeros((self.nchunk, n, 3))
        self._build_lists(old_off, old_nbr, old_hist, perm)
        self.rebuilds += 1

    def _build_lists(self, old_off, old_nbr, old_hist, perm) -> None:
        """Neighbour list, carried pair histories, wall candidates and chunks (a hot loop: a GPU
        subclass overrides it)."""
        k = self.kernels
        self.off, self.nbr = k.build_neighbors(
            self.x, self.rad, self.alive, self.skin, self.box_lo, self.inv_cell, self.dims
        )
        self.hist = k.transfer_history(self.off, self.nbr, old_off, old_nbr, old_hist, perm)
        k.wall_candidates(self.x, self.rad, self.alive, self.walls, self.skin, self.wmask, self.whist)
        self.chunks = k.balance_chunks(self.off, self.nchunk)

    # ------------------------------------------------------------------ stepping
    def step(self, nsteps: int) -> None:
        """Advance ``nsteps`` time steps (alias of :meth:`advance`)."""
        self.advance(nsteps)

    def advance(self, nsteps: int) -> None:
        """Advance ``nsteps`` time steps (the hot loop: a GPU subclass overrides it)."""
        if nsteps <= 0:
            return
        if self.n == 0:
            self.time += nsteps * self.dt
            self.steps += nsteps
            return
        ident = np.arange(self.n, dtype=np.int64)
        state = (
            self.x,
            self.v,
            self.w,
            self.f,
            self.tq,
            self.rad,
            self.mass,
            self.inv_inertia,
            self.alive,
            self.x0,
            self.wmask,
            self.whist,
        )
        nlist = (self.off, self.nbr, self.hist, self.chunks)
        grid = (self.skin, self.box_lo, self.box_hi, self.inv_cell, self.dims)
        scratch = (self.fbuf, self.tbuf, self.spill_hi, self.ovl, self.wovl, ident)
        nlist, nreb, lost = self.kernels.run_steps(
            nsteps, self.dt, self.gvec, state, nlist, self.walls, (self.pp, self.pw), grid, scratch
        )
        self.off, self.nbr, self.hist, self.chunks = nlist
        self.rebuilds += int(nreb)
        self.steps += nsteps
        self.particle_steps += nsteps * self.n
        self.time += nsteps * self.dt
        if lost:
            raise SimulationError(
                f"{lost} particle(s) left the domain box through its sides or top at t = "
                f"{self.time:.4g} s: the walls did not hold them (time step too large or overlaps "
                f"too deep); {self.step_advice()}"
            )

    def step_advice(self) -> str:
        """What to change after a blow-up: a fixed step → 'auto'; the automatic one → more steps
        per contact (a smaller step), or a starting bed whose overlaps are too deep."""
        if getattr(self.scenario.protocol, "timestep", "auto") != "auto":
            return f"use protocol.timestep = 'auto' (now {self.dt:.3g} s)"
        return (
            f"the step is already 'auto' ({self.dt:.3g} s): use a larger protocol.steps_per_contact (a smaller step), "
            "or check the starting bed for spheres that overlap deeply"
        )

    def engine_info(self) -> dict:
        """Backend-specific entries of a run's info (the GPU engine: its device)."""
        return {}

    # ------------------------------------------------------------------ measurements
    def in_hopper(self) -> np.ndarray:
        return (self.alive == 1) & (self.x[:, 2] >= self.z_exit)

    def discharged_mass(self) -> float:
        return self.inserted_mass - float(self.mass[self.in_hopper()].sum())

    def kinetic_energy(self) -> float:
        a = self.alive == 1
        m = self.mass[a]
        trans = 0.5 * float(np.sum(m * np.einsum("ij,ij->i", self.v[a], self.v[a])))
        rot = 0.5 * float(np.sum(np.einsum("ij,ij->i", self.w[a], self.w[a]) / self.inv_inertia[a]))
        return trans + rot

    def take_max_overlap(self) -> float:
        """Largest overlap / diameter since the last call (and reset)."""
        o = max(float(self.ovl.max(initial=0.0)), float(self.wovl.max(initial=0.0)))
        self.ovl[:] = 0.0
        self.wovl[:] = 0.0
        return o

    def check_health(self, max_overlap: float, limit: float | None = None) -> None:
        """Raise SimulationError with a diagnosis when the state is not physical (``limit``:
        largest overlap / diameter, default ``max_overlap_ratio``)."""
        if not (np.all(np.isfinite(self.x)) and np.all(np.isfinite(self.v))):
            bad = int(np.sum(~np.isfinite(self.x).all(axis=1) | ~np.isfinite(self.v).all(axis=1)))
            raise SimulationError(
                f"non-finite positions or velocities for {bad} particle(s) at t = {self.time:.4g} s: "
                f"the integration blew up; {self.step_advice()}"
            )
        if limit is None:
            limit = self.max_overlap_ratio
        if max_overlap > limit:
            raise SimulationError(
                f"an overlap reached {max_overlap:.3g} of a particle diameter at t = {self.time:.4g} s "
                f"(limit protocol.max_overlap_ratio = {limit:g}): the material is too soft for the "
                f"loads or the time step ({self.dt:.3g} s) too large"
            )
        model = getattr(self, "hopper_model", None) or self.wall_model
        a = self.in_hopper()
        if model is not None and a.any():
            z = self.x[a, 2]
            rho = np.hypot(self.x[a, 0], self.x[a, 1])
            rw = model.radius_at(z)  # the wall radius r(z), piecewise linear
            out = rho > rw + 0.5 * self.rad[a] * 2.0
            # a wall element is a thin shell touched from both sides (model/walls.py): a sphere
            # may go round the outlet's free end onto the outer face of the outlet pipe (adhesion
            # carries it there, and cohesive spheres stack up along it), which is no passage
            # through the wall; so the test leaves out the outside of the outlet pipe (the lowest
            # outline segment when it is vertical) and two of the largest diameters above it
            out &= z > _outside_reach(model, self.z_exit) + 4.0 * float(self.rad[a].max())
            if out.any():
                raise SimulationError(
                    f"{int(out.sum())} particle(s) passed through the hopper wall by t = {self.time:.4g} s "
                    f"(first at r = {rho[out][0]:.4g} m, z = {z[out][0]:.4g} m): the time step is too large "
                    f"or the walls too soft"
                )

    def particles(self) -> ParticleSet:
        """The spheres still in the domain box."""
        a = self.alive == 1
        return ParticleSet(
            self.x[a].copy(), 2 * self.rad[a], self.density[a].copy(), self.v[a].copy(), self.w[a].copy()
        )

    def particle_ids(self) -> np.ndarray:
        """Ids (1-based insertion order) of the spheres :meth:`particles` returns, in its order."""
        return self.pid[self.alive == 1].copy()

    def bed_with_history(self) -> ParticleSet:
        """Particles plus their contact history (pairs in this set's indices), for bed.npz."""
        a = np.nonzero(self.alive == 1)[0]
        newidx = -np.ones(self.n, np.int64)
        newidx[a] = np.arange(len(a))
        counts = np.diff(self.off)
        ii = np.repeat(np.arange(self.n), counts)
        jj = self.nbr[: len(ii)]
        hh = self.hist[: len(ii)]
        touching = np.any(hh != 0.0, axis=1)
        keep = touching & (newidx[ii] >= 0) & (newidx[jj] >= 0)
        p = self.particles()
        p.extra = {"pair_i": newidx[ii[keep]], "pair_j": newidx[jj[keep]], "pair_hist": hh[keep]}
        for fd in PARTICLE_FIELDS:  # the engine state a bed keeps, from the state table
            if fd.bed and fd.bed.startswith("extra:"):
                p.extra[fd.bed[len("extra:") :]] = getattr(self, fd.name)[a].copy()
        return p

    # ------------------------------------------------------------------ checkpoint state
    STATE_ARRAYS = PARTICLE_FIELD_NAMES + LIST_ARRAYS

    def state(self) -> dict:
        d = {k: getattr(self, k) for k in self.STATE_ARRAYS}
        d.update(
            time=self.time,
            steps=self.steps,
            rebuilds=self.rebuilds,
            particle_steps=self.particle_steps,
            inserted_mass=self.inserted_mass,
            inserted_count=self.inserted_count,
            nchunk=self.nchunk,
        )
        return d

    def load_state(self, d: dict) -> None:
        for k in self.STATE_ARRAYS:
            if k == "pid" and k not in d:  # a checkpoint from before ids: number them now
                self.pid = np.arange(1, len(d["x"]) + 1, dtype=np.int64)
                continue
            setattr(self, k, np.ascontiguousarray(d[k]))
        self.wallset.elements = self.walls
        self.time = float(d["time"])
        self.steps = int(d["steps"])
        self.rebuilds = int(d["rebuilds"])
        self.particle_steps = int(d["particle_steps"])
        self.inserted_mass = float(d["inserted_mass"])
        self.inserted_count = int(d["inserted_count"])
        n = self.n
        if int(d["nchunk"]) != self.nchunk:
            self.chunks = K.balance_chunks(self.off, self.nchunk)
            self.ovl = np.zeros(self.nchunk)
        self.fbuf = np.zeros((self.nchunk, n, 3))
        self.tbuf = np.zeros((self.nchunk, n, 3))


def steps_for(duration: float, dt: float) -> int:
    return max(0, int(math.floor(duration / dt + 1e-9)))
