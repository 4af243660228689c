"""The GPU simulation: the native :class:`~hopperflow.engine.native.simulation.Simulation` with
its state on the device and its hot loops (:mod:`.kernels`) replaced.

The particle arrays live on the device between samples. The attributes the protocol driver and
the native measurement methods read (``x``, ``v``, ``alive``, ``mass`` ..., and the native half
list ``off``, ``nbr``, ``hist``) are lazy, read-only host views: the first read after the device
state changed copies that one array to the host, later reads reuse the copy. So a sample
interval costs one copy of the arrays it actually reads, and the protocol code, the
measurements (``in_hopper``, ``kinetic_energy``, ``check_health``, ``particles``,
``bed_with_history``) and the checkpoint format are the native engine's, unchanged: a GPU
checkpoint or bed resumes on the native engine and back.

Overridden: ``_alloc``, ``add_particles``, ``full_rebuild``, ``advance``, ``take_max_overlap``,
``state``, ``load_state`` (the hot loops and what owns device memory); everything else is
inherited.
"""

from __future__ import annotations

import numpy as np
from numba import cuda

from ...io.particles import ParticleSet
from ...scenario import Scenario
from ..base import SimulationError
from ..native.simulation import Simulation
from . import kernels as GK

# per-particle arrays: name -> dtype (and trailing shape is taken from the data)
PARTICLE_ARRAYS = {
    "x": np.float64, "v": np.float64, "w": np.float64, "f": np.float64, "tq": np.float64,
    "rad": np.float64, "mass": np.float64, "density": np.float64, "inv_inertia": np.float64,
    "alive": np.uint8, "x0": np.float64, "wmask": np.int64, "whist": np.float64, "wovl": np.float64,
    "povl": np.float64,
}


class _Mirror:
    """A per-particle array kept on the device; reading gives a cached read-only host copy."""

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, obj, typ=None):
        if obj is None:
            return self
        return obj._host(self.name)

    def __set__(self, obj, value):
        obj._put(self.name, value)


def device_name() -> str:
    """The CUDA device's name ('CUDA simulator' under NUMBA_ENABLE_CUDASIM)."""
    if GK.SIMULATOR:
        return "CUDA simulator"
    dev = cuda.get_current_device()
    name = dev.name
    return name.decode() if isinstance(name, bytes) else str(name)


class GpuSimulation(Simulation):
    """Same interface as the native Simulation; state on the device (see the module docstring)."""

    x = _Mirror()
    v = _Mirror()
    w = _Mirror()
    f = _Mirror()
    tq = _Mirror()
    rad = _Mirror()
    mass = _Mirror()
    density = _Mirror()
    inv_inertia = _Mirror()
    alive = _Mirror()
    x0 = _Mirror()
    wmask = _Mirror()
    whist = _Mirror()
    wovl = _Mirror()

    def __init__(self, scenario: Scenario, threads: int | None = None, *, walls: np.ndarray | None = None,
                 gravity: np.ndarray | None = None, half_list: bool = False):
        """As the native Simulation (``threads`` is ignored). ``half_list``: the alternative
        pair loop (half list, reactions by atomics; not bit-reproducible on a device)."""
        self.half_list = bool(half_list)
        self.d: dict = {}
        self._empty: dict = {}
        self._cache: dict = {}
        self._epoch = 0
        self._n = 0
        self.lists: GK.Lists | None = None
        self.spare_lists: GK.Lists | None = None  # the previous list's memory, reused
        self.scratch: dict = {}  # binning buffers, reused
        self._pending_half = None
        self._ovl_carry = 0.0
        self._walls_sent = None
        super().__init__(scenario, None, walls=walls, gravity=gravity)
        self.nchunk = 1
        self.ncell = int(np.prod(self.dims))
        self.d_box_lo = cuda.to_device(self.box_lo)
        self.d_box_hi = cuda.to_device(self.box_hi)
        self.d_dims = cuda.to_device(np.ascontiguousarray(self.dims, np.int64))
        self.d_pp = cuda.to_device(np.ascontiguousarray(self.pp, np.float64))
        self.d_pw = cuda.to_device(np.ascontiguousarray(self.pw, np.float64))
        self.d_gvec = cuda.to_device(np.ascontiguousarray(self.gvec, np.float64))
        self.d_ident = None
        self._send_walls()

    # ------------------------------------------------------------------ device <-> host
    def _touch(self) -> None:
        """The device state changed: host copies are stale."""
        self._epoch += 1

    def _put(self, name: str, value) -> None:
        a = np.ascontiguousarray(value, dtype=PARTICLE_ARRAYS[name])
        self._cache.pop(name, None)
        if a.shape[0] == 0:
            self.d[name] = None
            self._empty[name] = a
        else:
            self.d[name] = cuda.to_device(a)

    def _host(self, name: str) -> np.ndarray:
        c = self._cache.get(name)
        if c is not None and c[0] == self._epoch:
            return c[1]
        dev = self.d.get(name)
        a = self._empty[name].copy() if dev is None else dev.copy_to_host()
        a.flags.writeable = False  # a view: writing to it would not reach the device
        self._cache[name] = (self._epoch, a)
        return a

    def _send_walls(self) -> None:
        if self._walls_sent is None or not np.array_equal(self._walls_sent, self.walls):
            self._walls_sent = np.array(self.walls, dtype=np.float64, copy=True)
            self.d_walls = cuda.to_device(self._walls_sent)

    def _set_n(self, n: int) -> None:
        self._n = n
        self.d_ident = cuda.to_device(np.arange(max(n, 1), dtype=np.int64))

    @property
    def n(self) -> int:
        return self._n

    # the native half list (CSR, pairs under their lower index), derived from the full list
    def _half_list(self):
        c = self._cache.get("_half")
        if c is not None and c[0] == self._epoch:
            return c[1]
        n = self._n
        if self.lists is None or n == 0:
            out = (np.zeros(n + 1, np.int64), np.zeros(1, np.int64), np.zeros((1, 3)))
        else:
            L = self.lists
            nbr = L.nbr.copy_to_host()[:, :n].T  # (n, cap): row-major = grouped by i
            cnt = L.cnt.copy_to_host()[:n].astype(np.int64)
            hist = L.hist.copy_to_host()[:, :, :n].transpose(2, 1, 0)  # (n, cap, 3)
            k = np.arange(nbr.shape[1])[None, :]
            keep = (k < cnt[:, None]) & (nbr > np.arange(n)[:, None])
            off = np.zeros(n + 1, np.int64)
            np.cumsum(keep.sum(axis=1), out=off[1:])
            nb = nbr[keep].astype(np.int64)
            hh = np.ascontiguousarray(hist[keep])
            if len(nb) == 0:
                nb, hh = np.zeros(1, np.int64), np.zeros((1, 3))
            out = (off, nb, hh)
        for a in out:
            a.flags.writeable = False
        self._cache["_half"] = (self._epoch, out)
        return out

    @property
    def off(self):
        return self._half_list()[0]

    @property
    def nbr(self):
        return self._half_list()[1]

    @property
    def hist(self):
        return self._half_list()[2]

    @property
    def chunks(self):
        return np.array([0, self._n], np.int64)

    @property
    def ovl(self):
        """The largest pair overlap ratio since the last take_max_overlap (one 'chunk')."""
        p = self._host("povl")
        return np.array([max(self._ovl_carry, float(p.max(initial=0.0)))])

    # ------------------------------------------------------------------ arrays
    def _alloc(self, n: int) -> None:
        nw = self.walls.shape[0]
        for name, dt in PARTICLE_ARRAYS.items():
            shape = {"x": (n, 3), "v": (n, 3), "w": (n, 3), "f": (n, 3), "tq": (n, 3), "x0": (n, 3),
                     "whist": (n, nw, 3)}.get(name, (n,))
            self._put(name, np.zeros(shape, dt))
        self.lists = None
        self._set_n(n)
        self._touch()

    def add_particles(self, p: ParticleSet) -> None:
        """Append spheres (no contact history, unless a bed's history comes with them into an
        empty simulation) and re-sort; the device list keeps the old particles' histories."""
        k = len(p)
        if k == 0:
            return
        n0 = self._n
        rad = 0.5 * p.diameters
        mass = p.masses
        nw = self.walls.shape[0]
        new = {
            "x": p.positions, "v": p.velocities, "w": p.omegas, "f": mass[:, None] * self.gvec,
            "tq": np.zeros((k, 3)), "rad": rad, "mass": mass, "density": p.densities,
            "inv_inertia": 1.0 / (0.4 * mass * rad * rad), "alive": np.ones(k, np.uint8),
            "x0": p.positions, "wmask": np.zeros(k, np.int64), "whist": np.zeros((k, nw, 3)),
            "wovl": np.zeros(k), "povl": np.zeros(k),
        }
        if "pair_i" in p.extra and n0 == 0:
            extra = p.extra
            if "forces" in extra and extra["forces"].shape == (k, 3):
                new["f"] = extra["forces"]
                new["tq"] = extra["torques"]
            if "wall_hist" in extra and extra["wall_hist"].shape == (k, nw, 3):
                new["whist"] = extra["wall_hist"]
                new["wmask"] = np.full(k, (1 << nw) - 1, np.int64)
            self._pending_half = self._half_from_pairs(extra, k)
        for name in PARTICLE_ARRAYS:
            old = self._host(name)
            self._put(name, np.concatenate([old, np.asarray(new[name], dtype=PARTICLE_ARRAYS[name])]))
        self._set_n(n0 + k)
        self.inserted_mass += float(mass.sum())
        self.inserted_count += k
        self._touch()
        self.full_rebuild()

    @staticmethod
    def _half_from_pairs(extra: dict, n: int):
        """A bed's saved pairs (i, j, s) as a native half list on the device."""
        i = extra["pair_i"].astype(np.int64)
        j = extra["pair_j"].astype(np.int64)
        s = extra["pair_hist"].reshape(-1, 3)
        order = np.lexsort((j, i))
        i, j, s = i[order], j[order], s[order]
        off = np.concatenate([[0], np.cumsum(np.bincount(i, minlength=n))]).astype(np.int64)
        nbr = j.copy() if len(j) else np.zeros(1, np.int64)
        hist = np.ascontiguousarray(s) if len(s) else np.zeros((1, 3))
        return cuda.to_device(off), cuda.to_device(nbr), cuda.to_device(hist), n

    def full_rebuild(self) -> None:
        """Drop particles that left the box, sort the rest by cell, rebuild the lists and carry
        every contact history over -- all on the device."""
        self._send_walls()
        n_old = self._n
        if n_old == 0:
            self.rebuilds += 1
            return
        GK.kill_escaped(self)
        perm, n_new = GK.resort(self)
        for name in PARTICLE_ARRAYS:
            if n_new == 0:
                self._put(name, self._host(name)[:0])
            else:
                self.d[name] = GK.gather(self.d[name], perm, n_new)
                self._cache.pop(name, None)
        self._set_n(n_new)
        half, self._pending_half = self._pending_half, None
        if n_new == 0:
            self.lists = None
        elif half is not None:
            GK.rebuild_lists(self, perm=perm, n_old=half[3], half=half[:3])
        else:
            GK.rebuild_lists(self, perm=perm, n_old=n_old)
        self.rebuilds += 1
        self._touch()

    # ------------------------------------------------------------------ stepping
    def advance(self, nsteps: int) -> None:
        if nsteps <= 0:
            return
        if self._n == 0:
            self.time += nsteps * self.dt
            self.steps += nsteps
            return
        self._send_walls()
        nreb, lost = GK.run_steps(self, nsteps)
        self._touch()
        self.rebuilds += int(nreb)
        self.steps += nsteps
        self.particle_steps += nsteps * self._n
        self.time += nsteps * self.dt
        if lost:
            raise SimulationError(
                f"{lost} particle(s) left the domain box through its sides or top at t = "
                f"{self.time:.4g} s: the walls did not hold them (time step too large or overlaps "
                f"too deep); try protocol.timestep = 'auto' or a smaller protocol.steps_per_contact"
            )

    def take_max_overlap(self) -> float:
        """Largest overlap / diameter since the last call (and reset)."""
        o = max(float(self.ovl[0]), float(self._host("wovl").max(initial=0.0)))
        self._ovl_carry = 0.0
        self._put("povl", np.zeros(self._n))
        self._put("wovl", np.zeros(self._n))
        return o

    # ------------------------------------------------------------------ checkpoint state
    def state(self) -> dict:
        """The native checkpoint state (half list, one chunk), from the device."""
        return super().state()

    def load_state(self, d: dict) -> None:
        """Native or GPU checkpoint state: arrays to the device; the full list rebuilt at the
        saved build positions x0 (the same list the run had) with the saved pair histories."""
        for k in PARTICLE_ARRAYS:
            if k in d:
                self._put(k, d[k])
        n = int(np.asarray(d["x"]).shape[0])
        self._put("povl", np.zeros(n))
        self.walls = np.ascontiguousarray(d["walls"])
        self.wallset.elements = self.walls
        self._send_walls()
        self.time = float(d["time"])
        self.steps = int(d["steps"])
        self.rebuilds = int(d["rebuilds"])
        self.particle_steps = int(d["particle_steps"])
        self.inserted_mass = float(d["inserted_mass"])
        self.inserted_count = int(d["inserted_count"])
        self._ovl_carry = float(np.max(d["ovl"], initial=0.0))
        self._set_n(n)
        self.lists = None
        self.spare_lists = None
        if n:
            L = GK.build_full_list(self, n, GK.INITIAL_CAP, xs=self.d["x0"])
            half = (cuda.to_device(np.ascontiguousarray(d["off"], np.int64)),
                    cuda.to_device(np.ascontiguousarray(d["nbr"], np.int64)),
                    cuda.to_device(np.ascontiguousarray(d["hist"], np.float64).reshape(-1, 3)))
            GK.k_transfer_half[GK.blocks(n), GK.TPB](L.nbr, L.cnt, half[0], half[1], half[2], self.d_ident,
                                                      n, L.hist)
            self.lists = L
        self._touch()
