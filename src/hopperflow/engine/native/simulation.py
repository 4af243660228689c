"""The native simulation: a fixed model (scenario, walls, law constants) and a changing state
(particle arrays, contact lists), advanced by the numba kernels in :mod:`.kernels`.

Python only runs between reports: insertion, removal of discharged particles with a spatial
re-sort, measurements and checkpoints. The step loop itself runs inside numba.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ... import materials as mat
from ...geometry import box_bounds, build_walls, profile_points
from ...io.particles import ParticleSet
from ...scenario import Scenario
from ...timestep import choose_timestep, particle_extremes
from ..base import SimulationError
from . import kernels as K

SKIN_FRACTION = 0.2  # neighbour skin / largest diameter


def law_constants(s: Scenario, bed: ParticleSet | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Packed (particle–particle, particle–wall) law parameters for the kernels (the scenario's
    constants from :func:`hopperflow.contact.calibration.scenario_law_parameters`, as LAMMPS gets;
    the reference sphere from ``bed`` when a run starts from one)."""
    from ...contact.calibration import scenario_law_parameters

    pp, pw = scenario_law_parameters(s, bed)
    return pp.pack(), pw.pack()


class Simulation:
    """State arrays (see kernels module docstring for shapes and units) and the stepping loop."""

    def __init__(self, scenario: Scenario, threads: int | None = None, *, walls: np.ndarray | None = None,
                 gravity: np.ndarray | None = None, bed: ParticleSet | None = None):
        """``walls`` (n, N_WALL_COLS) replaces the hopper's walls and ``gravity`` (3,) m/s² the
        default (0, 0, −9.81): used by the physics tests (inclined planes, closed boxes).
        ``bed``: the starting bed of a run (``--from``): its diameters and count, not
        ``particles.*``, size the time step and the neighbour cells."""
        self.scenario = scenario
        if threads:
            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        self.nchunk = numba.get_num_threads()
        self.ts = choose_timestep(scenario, bed=bed)
        self.dt = self.ts.dt
        self.g = mat.GRAVITY
        self.gvec = np.array([0.0, 0.0, -self.g]) if gravity is None else np.asarray(gravity, float)
        self.pp, self.pw = law_constants(scenario, bed)
        self.wallset = build_walls(scenario.hopper)
        if walls is not None:
            self.wallset.elements = np.ascontiguousarray(walls, dtype=float)
            self.wallset.cap_index = -1
        self.walls = self.wallset.elements
        box = box_bounds(scenario.hopper)
        self.box_lo = np.ascontiguousarray(box[:, 0])
        self.box_hi = np.ascontiguousarray(box[:, 1])
        _, dmax, _ = particle_extremes(scenario, bed)
        count = len(bed) if bed is not None else scenario.particles.count
        self.skin = SKIN_FRACTION * dmax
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
        self.x = np.zeros((n, 3))
        self.v = np.zeros((n, 3))
        self.w = np.zeros((n, 3))
        self.f = np.zeros((n, 3))
        self.tq = np.zeros((n, 3))
        self.rad = np.zeros(n)
        self.mass = np.zeros(n)
        self.density = np.zeros(n)
        self.inv_inertia = np.zeros(n)
        self.alive = np.zeros(n, np.uint8)
        self.pid = np.zeros(n, np.int64)  # 1-based insertion order: a sphere's id in snapshots
        self.x0 = np.zeros((n, 3))
        self.off = np.zeros(n + 1, np.int64)
        self.nbr = np.zeros(1, np.int64)
        self.hist = np.zeros((1, 3))
        self.chunks = np.zeros(self.nchunk + 1, np.int64)
        self.wmask = np.zeros(n, np.int64)
        self.whist = np.zeros((n, nw, 3))
        self.fbuf = np.zeros((self.nchunk, n, 3))
        self.tbuf = np.zeros((self.nchunk, n, 3))
        self.spill_hi = np.zeros(self.nchunk, np.int64)
        self.ovl = np.zeros(self.nchunk)
        self.wovl = np.zeros(n)

    @property
    def n(self) -> int:
        return self.x.shape[0]

    def add_particles(self, p: ParticleSet) -> None:
        """Append spheres (they start with no contact history) and rebuild."""
        k = len(p)
        if k == 0:
            return
        n0 = self.n
        rad = 0.5 * p.diameters
        mass = p.masses
        cat = np.concatenate
        self.x = cat([self.x, p.positions])
        self.v = cat([self.v, p.velocities])
        self.w = cat([self.w, p.omegas])
        self.f = cat([self.f, np.zeros((k, 3))])
        self.tq = cat([self.tq, np.zeros((k, 3))])
        self.f[n0:] = mass[:, None] * self.gvec  # first half-kick uses the force at rest: gravity
        self.rad = cat([self.rad, rad])
        self.mass = cat([self.mass, mass])
        self.density = cat([self.density, p.densities])
        self.inv_inertia = cat([self.inv_inertia, 1.0 / (0.4 * mass * rad * rad)])
        self.alive = cat([self.alive, np.ones(k, np.uint8)])
        self.pid = cat([self.pid, np.arange(self.inserted_count + 1, self.inserted_count + k + 1, dtype=np.int64)])
        self.x0 = cat([self.x0, p.positions])
        self.off = cat([self.off, np.full(k, self.off[-1])])
        self.wmask = cat([self.wmask, np.zeros(k, np.int64)])
        self.whist = cat([self.whist, np.zeros((k,) + self.whist.shape[1:])])
        self.wovl = cat([self.wovl, np.zeros(k)])
        self.inserted_mass += float(mass.sum())
        self.inserted_count += k
        if "pair_i" in p.extra and n0 == 0:
            self._restore_pairs(p.extra)
        self.full_rebuild()

    def _restore_pairs(self, extra: dict) -> None:
        """Contact history saved with a bed: pairs (i, j, s) and wall histories."""
        i = extra["pair_i"].astype(np.int64)
        j = extra["pair_j"].astype(np.int64)
        s = extra["pair_hist"].reshape(-1, 3)
        order = np.lexsort((j, i))
        i, j, s = i[order], j[order], s[order]
        counts = np.bincount(i, minlength=self.n)
        self.off = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self.nbr = j.copy() if len(j) else np.zeros(1, np.int64)
        self.hist = s.copy() if len(s) else np.zeros((1, 3))
        if "forces" in extra and extra["forces"].shape == self.f.shape:
            self.f[:] = extra["forces"]
            self.tq[:] = extra["torques"]
        if "wall_hist" in extra and extra["wall_hist"].shape == self.whist.shape:
            self.whist[:] = extra["wall_hist"]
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
        for name in ("x", "v", "w", "f", "tq", "rad", "mass", "density", "inv_inertia", "alive",
                     "wmask", "whist", "wovl", "pid"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[perm]))
        n = len(perm)
        self.x0 = self.x.copy()
        self.fbuf = np.zeros((self.nchunk, n, 3))
        self.tbuf = np.zeros((self.nchunk, n, 3))
        self.off, self.nbr = K.build_neighbors(self.x, self.rad, self.alive, self.skin, self.box_lo,
                                               self.inv_cell, self.dims)
        self.hist = K.transfer_history(self.off, self.nbr, old_off, old_nbr, old_hist, perm)
        K.wall_candidates(self.x, self.rad, self.alive, self.walls, self.skin, self.wmask, self.whist)
        self.chunks = K.balance_chunks(self.off, self.nchunk)
        self.rebuilds += 1

    # ------------------------------------------------------------------ stepping
    def advance(self, nsteps: int) -> None:
        if nsteps <= 0:
            return
        if self.n == 0:
            self.time += nsteps * self.dt
            self.steps += nsteps
            return
        ident = np.arange(self.n, dtype=np.int64)
        out = K.run_steps(
            nsteps, self.dt, self.gvec, self.x, self.v, self.w, self.f, self.tq, self.rad, self.mass,
            self.inv_inertia, self.alive, self.x0, self.off, self.nbr, self.hist, self.chunks,
            self.wmask, self.whist, self.walls, self.fbuf, self.tbuf, self.spill_hi, self.pp, self.pw, self.skin,
            self.box_lo, self.box_hi, self.inv_cell, self.dims, self.ovl, self.wovl, ident,
        )
        self.off, self.nbr, self.hist, self.chunks, nreb, lost = out
        self.rebuilds += int(nreb)
        self.steps += nsteps
        self.particle_steps += nsteps * self.n
        self.time += nsteps * self.dt
        if lost:
            raise SimulationError(
                f"{lost} particle(s) left the domain box through its sides or top at t = "
                f"{self.time:.4g} s: the walls did not hold them (time step too large or overlaps "
                f"too deep); try protocol.timestep = 'auto' or a larger protocol.steps_per_contact (a smaller step)"
            )

    # ------------------------------------------------------------------ measurements
    def in_hopper(self) -> np.ndarray:
        return (self.alive == 1) & (self.x[:, 2] >= self.scenario.hopper.z_exit)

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

    def check_health(self, max_overlap: float) -> None:
        """Raise SimulationError with a diagnosis when the state is not physical."""
        if not (np.all(np.isfinite(self.x)) and np.all(np.isfinite(self.v))):
            bad = int(np.sum(~np.isfinite(self.x).all(axis=1) | ~np.isfinite(self.v).all(axis=1)))
            raise SimulationError(
                f"non-finite positions or velocities for {bad} particle(s) at t = {self.time:.4g} s: "
                f"the integration blew up; use protocol.timestep = 'auto' (now {self.dt:.3g} s)"
            )
        limit = self.scenario.protocol.max_overlap_ratio
        if max_overlap > limit:
            raise SimulationError(
                f"an overlap reached {max_overlap:.3g} of a particle diameter at t = {self.time:.4g} s "
                f"(limit protocol.max_overlap_ratio = {limit:g}): the material is too soft for the "
                f"loads or the time step ({self.dt:.3g} s) too large"
            )
        h = self.scenario.hopper
        a = self.in_hopper()
        if a.any():
            z = self.x[a, 2]
            rho = np.hypot(self.x[a, 0], self.x[a, 1])
            prof = np.array(profile_points(h))
            rw = np.interp(z, prof[:, 1], prof[:, 0])  # the wall radius r(z), piecewise linear
            out = rho > rw + 0.5 * self.rad[a] * 2.0
            if out.any():
                raise SimulationError(
                    f"{int(out.sum())} particle(s) passed through the hopper wall by t = {self.time:.4g} s "
                    f"(first at r = {rho[out][0]:.4g} m, z = {z[out][0]:.4g} m): the time step is too large "
                    f"or the walls too soft"
                )

    def particles(self) -> ParticleSet:
        """The spheres still in the domain box."""
        a = self.alive == 1
        return ParticleSet(self.x[a].copy(), 2 * self.rad[a], self.density[a].copy(),
                           self.v[a].copy(), self.w[a].copy())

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
        p.extra = {
            "pair_i": newidx[ii[keep]], "pair_j": newidx[jj[keep]], "pair_hist": hh[keep],
            "wall_hist": self.whist[a].copy(), "forces": self.f[a].copy(), "torques": self.tq[a].copy(),
        }
        return p

    # ------------------------------------------------------------------ checkpoint state
    STATE_ARRAYS = ("x", "v", "w", "f", "tq", "rad", "mass", "density", "inv_inertia", "alive", "x0",
                    "off", "nbr", "hist", "chunks", "wmask", "whist", "walls", "ovl", "wovl", "pid")

    def state(self) -> dict:
        d = {k: getattr(self, k) for k in self.STATE_ARRAYS}
        d.update(time=self.time, steps=self.steps, rebuilds=self.rebuilds,
                 particle_steps=self.particle_steps, inserted_mass=self.inserted_mass,
                 inserted_count=self.inserted_count, nchunk=self.nchunk)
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
