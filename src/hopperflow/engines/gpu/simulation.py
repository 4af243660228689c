"""The GPU simulation: the native :class:`~hopperflow.engines.native.simulation.Simulation` with
its state on the device and its hot loops (:mod:`.kernels`) replaced.

The per-particle arrays are the native state table's, :data:`PARTICLE_FIELDS` (names, shapes,
dtypes, how an added sphere's row is made, what a bed keeps), plus one device-only scratch
array ``povl`` (the largest pair overlap ratio of each sphere since the last sample). They live
on the device between samples. Every table field is an attribute that reads as a lazy,
read-only host view: the first read after the device state changed copies that one array to
the host, later reads reuse the copy; assigning one uploads it. The native half list (``off``,
``nbr``, ``hist``) is derived from the device's full list the same way. So a sample interval
costs one copy of the arrays it actually reads, and the protocol (the native driver, with this
class swapped in), the measurements (``in_hopper``, ``kinetic_energy``, ``check_health``,
``particles``, ``particle_ids``, ``bed_with_history``) and the checkpoint format
(``STATE_ARRAYS``, ``state``) are the native engine's, inherited: a GPU checkpoint or bed
resumes on the native engine and back.

Overridden (the GPU boundary): the hot loops ``advance`` and ``_build_lists``, and what owns
device memory -- ``_setup`` (device constants), ``_alloc``, ``add_particles`` (rows from the
table, uploaded), ``full_rebuild`` (kill, re-sort and gather on the device), ``take_max_overlap``
and ``load_state`` (arrays to the device; the full list rebuilt at the saved build positions).
"""

from __future__ import annotations

import os

import numpy as np
from numba import cuda

from ...io.particles import ParticleSet
from ..base import SimulationError
from ..native.simulation import PARTICLE_FIELD_NAMES, PARTICLE_FIELDS, Simulation, _tail, history_rows
from . import kernels as GK
from . import memory as GM

# the precision option (docs/gpu.md): float64 everywhere, or the pair histories stored in float32
PRECISIONS = ("float64", "mixed")
PRECISION_ENV = "HOPPERFLOW_GPU_PRECISION"
# device-only per-particle scratch beside the state table: largest pair overlap ratio
DEVICE_SCRATCH = {"povl": np.float64}
# per-particle arrays on the device: the state table's dtypes, then the scratch
PARTICLE_ARRAYS: dict = {fd.name: np.dtype(fd.dtype).type for fd in PARTICLE_FIELDS} | DEVICE_SCRATCH


class _Mirror:
    """A per-particle array kept on the device; reading gives a cached read-only host copy."""

    def __init__(self, name: str):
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
    """Same interface as the native Simulation (both constructor forms:
    ``GpuSimulation(state, walls, law, dt, ...)`` and ``GpuSimulation(scenario, ...)``); the
    state table on the device (see the module docstring). ``threads`` is ignored."""

    engine_name = "gpu"

    def __init__(self, *args, half_list: bool = False, precision: str | None = None, **kwargs):
        """As the native Simulation. ``half_list``: the alternative pair loop (half list,
        reactions by atomics; not bit-reproducible on a device). ``precision``: "float64" (the
        default) or "mixed" (experimental, off by default: the pair histories stored in float32,
        every contact still computed in float64 -- 12 instead of 24 bytes per list entry, the
        largest array; see docs/gpu.md); None reads HOPPERFLOW_GPU_PRECISION (default
        float64)."""
        self.half_list = bool(half_list)
        if precision is None:
            precision = os.environ.get(PRECISION_ENV, "") or "float64"
        if precision not in PRECISIONS:
            raise SimulationError(
                f"GPU precision = {precision!r} (from the argument or {PRECISION_ENV}): expected one of "
                f"{', '.join(PRECISIONS)}"
            )
        self.precision = precision
        self.hist_dtype = np.float32 if precision == "mixed" else np.float64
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
        self.step_stats: dict = {}  # the step loop's host reads of the gate (kernels.run_steps)
        super().__init__(*args, **kwargs)

    def _setup(self, **kw) -> None:
        law = kw["law"]
        if law.law.scalar is not None:
            raise SimulationError(
                f"contact.law = {law.law.name!r}: the GPU engine's kernels are compiled for the "
                f"built-in laws only (a registered law's own scalar needs --engine native)"
            )
        super()._setup(**kw)  # (a composed model: hist_width = contact.model.N_HIST)
        # a model composed of sub-models (docs/physics.md, contact sub-models): its own pair and
        # finish kernels, compiled for its sub-models (engines/gpu/kernels_model.py)
        self.model_kernels = None
        if getattr(law, "model", None) is not None:
            from . import kernels_model as GKM

            self.model_kernels = GKM.specialise(law.model)
        self.nchunk = 1
        self.ncell = int(np.prod(self.dims))
        # a scenario larger than the device's free memory: refused before the fill (docs/gpu.md)
        why = GM.refusal(
            int(kw["count"]),
            int(self.walls.shape[0]),
            self.ncell,
            GM.free_device_memory(),
            hist_bytes=np.dtype(self.hist_dtype).itemsize,
            hist_floats=self.hist_width,
        )
        if why:
            raise SimulationError(why)
        self.d_box_lo = cuda.to_device(self.box_lo)
        self.d_box_hi = cuda.to_device(self.box_hi)
        self.d_dims = cuda.to_device(np.ascontiguousarray(self.dims, np.int64))
        self.d_pp = cuda.to_device(np.ascontiguousarray(self.pp, np.float64))
        self.d_pw = cuda.to_device(np.ascontiguousarray(self.pw, np.float64))
        self.d_gvec = cuda.to_device(np.ascontiguousarray(self.gvec, np.float64))
        self._send_walls()

    def engine_info(self) -> dict:
        info = {"device": device_name()}
        if self.precision != "float64":
            info["precision"] = self.precision
        return info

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
        hw = self.hist_width
        if self.lists is None or n == 0:
            out = (np.zeros(n + 1, np.int64), np.zeros(1, np.int64), np.zeros((1, hw)))
        else:
            L = self.lists
            nbr = L.nbr.copy_to_host()[:, :n].T  # (n, cap): row-major = grouped by i
            cnt = L.cnt.copy_to_host()[:n].astype(np.int64)
            hist = L.hist.copy_to_host()[:, :, :n].transpose(2, 1, 0).astype(np.float64)  # (n, cap, hw)
            k = np.arange(nbr.shape[1])[None, :]
            keep = (k < cnt[:, None]) & (nbr > np.arange(n)[:, None])
            off = np.zeros(n + 1, np.int64)
            np.cumsum(keep.sum(axis=1), out=off[1:])
            nb = nbr[keep].astype(np.int64)
            hh = np.ascontiguousarray(hist[keep])
            if len(nb) == 0:
                nb, hh = np.zeros(1, np.int64), np.zeros((1, hw))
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
        for fd in PARTICLE_FIELDS:
            self._put(fd.name, np.zeros((n,) + _tail(fd, nw, self.hist_width), fd.dtype))
        for name, dt in DEVICE_SCRATCH.items():
            self._put(name, np.zeros(n, dt))
        self.lists = None
        self._set_n(n)
        self._touch()

    def add_particles(self, p: ParticleSet) -> None:
        """Append spheres (rows made by the state table; no contact history, unless a bed's
        history comes with them into an empty simulation) and re-sort; the device list keeps
        the old particles' histories."""
        k = len(p)
        if k == 0:
            return
        n0 = self._n
        nw = self.walls.shape[0]
        hw = self.hist_width
        new = {
            fd.name: np.asarray(fd.new(p, self), fd.dtype).reshape((k,) + _tail(fd, nw, hw)) for fd in PARTICLE_FIELDS
        }
        new.update({name: np.zeros(k, dt) for name, dt in DEVICE_SCRATCH.items()})
        if "pair_i" in p.extra and n0 == 0:
            for fd in PARTICLE_FIELDS:  # engine state the bed kept (forces, torques, wall histories)
                if fd.bed and fd.bed.startswith("extra:"):
                    a = p.extra.get(fd.bed[len("extra:") :])
                    if a is not None and fd.name == "whist" and a.ndim == 3:
                        a = history_rows(a, hw)  # a bed of another law's history width (as native)
                    if a is not None and a.shape == new[fd.name].shape:
                        new[fd.name] = np.asarray(a, fd.dtype)
                        if fd.name == "whist":
                            new["wmask"] = np.full(k, (1 << nw) - 1, np.int64)
            self._pending_half = self._half_from_pairs(p.extra, k, hw)
        for name, dt in PARTICLE_ARRAYS.items():
            self._put(name, np.concatenate([self._host(name), np.asarray(new[name], dtype=dt)]))
        self._set_n(n0 + k)
        self.inserted_mass += float(p.masses.sum())
        self.inserted_count += k
        self._touch()
        self.full_rebuild()

    @staticmethod
    def _half_from_pairs(extra: dict, n: int, width: int = 3):
        """A bed's saved pairs (i, j, s) as a native half list on the device, rows of ``width``
        floats (a bed of another history width converted as the native engine does)."""
        i = extra["pair_i"].astype(np.int64)
        j = extra["pair_j"].astype(np.int64)
        s = history_rows(np.asarray(extra["pair_hist"], float).reshape(len(i), -1), width)
        order = np.lexsort((j, i))
        i, j, s = i[order], j[order], s[order]
        off = np.concatenate([[0], np.cumsum(np.bincount(i, minlength=n))]).astype(np.int64)
        nbr = j.copy() if len(j) else np.zeros(1, np.int64)
        hist = np.ascontiguousarray(s) if len(s) else np.zeros((1, width))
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
        else:
            self._build_lists(half, n_old, None, perm)
        self.rebuilds += 1
        self._touch()

    def _build_lists(self, old_half, n_old, _unused, perm) -> None:
        """The hot loop of a rebuild, on the device: the full neighbour list, the pair
        histories carried over (from the device list, or from ``old_half``, a bed's native half
        list on the device), the wall candidates (closed extent, as native), x0 ← x."""
        if old_half is not None:
            GK.rebuild_lists(self, perm=perm, n_old=old_half[3], half=old_half[:3])
        else:
            GK.rebuild_lists(self, perm=perm, n_old=n_old)

    # ------------------------------------------------------------------ stepping
    def advance(self, nsteps: int) -> None:
        if nsteps <= 0:
            return
        if self._n == 0:
            self.time += nsteps * self.dt
            self.steps += nsteps
            return
        self._send_walls()
        nreb, lost = GK.run_steps(self, nsteps, self.step_stats)
        self._touch()
        self.rebuilds += int(nreb)
        self.steps += nsteps
        self.particle_steps += nsteps * self._n
        self.time += nsteps * self.dt
        if lost:
            raise SimulationError(
                f"{lost} particle(s) left the domain box through its sides or top at t = "
                f"{self.time:.4g} s: the walls did not hold them (time step too large or overlaps "
                f"too deep); {self.step_advice()}"
            )

    def take_max_overlap(self) -> float:
        """Largest overlap / diameter since the last call (and reset)."""
        o = max(float(self.ovl[0]), float(self._host("wovl").max(initial=0.0)))
        self._ovl_carry = 0.0
        self._put("povl", np.zeros(self._n))
        self._put("wovl", np.zeros(self._n))
        return o

    # ------------------------------------------------------------------ checkpoint state
    def load_state(self, d: dict) -> None:
        """Native or GPU checkpoint state: arrays to the device; the full list rebuilt at the
        saved build positions x0 (the same list the run had) with the saved pair histories."""
        n = int(np.asarray(d["x"]).shape[0])
        for k in PARTICLE_FIELD_NAMES:
            if k in d:
                self._put(k, d[k])
            elif k == "pid":  # a checkpoint from before ids: number them now (as native)
                self._put(k, np.arange(1, n + 1, dtype=np.int64))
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
            half = (
                cuda.to_device(np.ascontiguousarray(d["off"], np.int64)),
                cuda.to_device(np.ascontiguousarray(d["nbr"], np.int64)),
                cuda.to_device(np.ascontiguousarray(self._state_rows(d), np.float64)),
            )
            kt_half, _ = GK.transfer_kernels(self)
            kt_half[GK.blocks(n), GK.TPB](L.nbr, L.cnt, half[0], half[1], half[2], self.d_ident, n, L.hist)
            self.lists = L
        self._touch()

    def _state_rows(self, d: dict) -> np.ndarray:
        """A checkpoint state's pair histories as rows of this simulation's width."""
        h = np.asarray(d["hist"], np.float64)
        h = h.reshape(h.shape[0], -1) if h.ndim == 2 else h.reshape(-1, 3)
        return history_rows(h, self.hist_width)


for _fd in PARTICLE_FIELDS:  # every field of the state table reads from / writes to the device
    setattr(GpuSimulation, _fd.name, _Mirror(_fd.name))
