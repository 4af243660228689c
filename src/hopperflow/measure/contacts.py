"""Per-contact forces at a sample time, recomputed from the state (docs/fields.md, fields).

The engines keep only each particle's total force; the coarse-grained stress needs every
contact's force and branch vector. At a sample time (between steps, never inside the step
loop) :func:`sample_contacts` evaluates every touching pair of the half neighbour list and
every particle–wall contact once more from the state — positions, velocities, angular
velocities and the stored tangential histories — with the engine's own compiled law
(:func:`hopperflow.model.contact.pair.pair_contact` for pairs, the law's ``contact_force`` for
walls) and Δt = 0, so the history is read, not advanced, and nothing in the simulation
changes (the trajectories stay bit for bit the same with or without sampling).

The force is the one the last step's law would give with the stored history and the current
(end-of-step) velocities: identical for a bed at rest; in a flowing bed it differs from the
force of the last step by the damping term's change over half a step (velocity Verlet).

Conventions (those of :mod:`hopperflow.model.contact.laws`): for a pair (i, j) with i < j the force
``f`` is the force on i from j (N) and the branch vector ``b = x_i − x_j`` (m); for a wall
contact ``f`` is the force of the wall element on particle i and ``b = x_i − c`` with c the
contact point (the wall surface point nearest to the centre, ``c = x_i − n (r_i + gap)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..model import jitcache  # noqa: F401  (before any cache=True kernel: the cache notices inlined sources)
from ..model.contact.laws import contact_force
from ..model.contact.pair import pair_contact
from ..model.walls import SEGMENT, W_ACTIVE, W_TYPE, wall_gap


@dataclass
class ContactSample:
    """The contacts of one state (shapes: P pairs, Q wall contacts).

    ``pair_i, pair_j`` (P,) particle rows (i < j); ``pair_f`` (P, 3) force on i from j (N);
    ``pair_b`` (P, 3) branch x_i − x_j (m); ``wall_i`` (Q,) particle rows, ``wall_e`` (Q,) wall
    element rows; ``wall_f`` (Q, 3) force of the wall on the particle (N); ``wall_c`` (Q, 3)
    contact point (m); ``wall_b`` (Q, 3) branch x_i − c (m); ``wall_n`` (Q, 3) unit normal
    from the wall into the particles; ``wall_names``: the element names (may be empty)."""

    pair_i: np.ndarray
    pair_j: np.ndarray
    pair_f: np.ndarray
    pair_b: np.ndarray
    wall_i: np.ndarray
    wall_e: np.ndarray
    wall_f: np.ndarray
    wall_c: np.ndarray
    wall_b: np.ndarray
    wall_n: np.ndarray
    wall_names: list

    def wall_force_total(self) -> np.ndarray:
        """Total force (3,) of all wall elements on the particles (N)."""
        return self.wall_f.sum(axis=0) if len(self.wall_f) else np.zeros(3)

    def wall_force_by_element(self, n_elements: int) -> np.ndarray:
        """(n_elements, 3) force of each wall element on the particles (N)."""
        out = np.zeros((n_elements, 3))
        if len(self.wall_e):
            np.add.at(out, self.wall_e, self.wall_f)
        return out


@njit(cache=True, error_model="numpy")
def _pair_contacts(x, v, w, rad, mass, alive, off, nbr, hist, pp):
    n = off.shape[0] - 1
    law = int(pp[0])
    cnt = 0
    for i in range(n):
        if not alive[i]:
            continue
        for k in range(off[i], off[i + 1]):
            j = nbr[k]
            if not alive[j]:
                continue
            dx = x[i, 0] - x[j, 0]
            dy = x[i, 1] - x[j, 1]
            dz = x[i, 2] - x[j, 2]
            rs = rad[i] + rad[j]
            if dx * dx + dy * dy + dz * dz < rs * rs:
                cnt += 1
    ii = np.empty(cnt, np.int64)
    jj = np.empty(cnt, np.int64)
    ff = np.empty((cnt, 3))
    bb = np.empty((cnt, 3))
    q = 0
    for i in range(n):
        if not alive[i]:
            continue
        for k in range(off[i], off[i + 1]):
            j = nbr[k]
            if not alive[j]:
                continue
            dx = x[i, 0] - x[j, 0]
            dy = x[i, 1] - x[j, 1]
            dz = x[i, 2] - x[j, 2]
            d2 = dx * dx + dy * dy + dz * dz
            rs = rad[i] + rad[j]
            if d2 >= rs * rs:
                continue
            # dt = 0: the stored history is read, not advanced (the arguments are copies)
            fx, fy, fz, cx, cy, cz, sx, sy, sz, fn, delta = pair_contact(
                law,
                pp,
                dx,
                dy,
                dz,
                d2,
                rad[i],
                rad[j],
                mass[i],
                mass[j],
                v,
                w,
                i,
                j,
                hist[k, 0],
                hist[k, 1],
                hist[k, 2],
                0.0,
            )
            ii[q] = i
            jj[q] = j
            ff[q, 0] = fx
            ff[q, 1] = fy
            ff[q, 2] = fz
            bb[q, 0] = dx
            bb[q, 1] = dy
            bb[q, 2] = dz
            q += 1
    return ii, jj, ff, bb


@njit(cache=True, error_model="numpy")
def _wall_contacts(x, v, w, rad, mass, alive, walls, wmask, whist, pw):
    n = x.shape[0]
    nw = walls.shape[0]
    law = int(pw[0])
    cap = 0
    for i in range(n):
        if alive[i] and wmask[i] != 0:
            for e in range(nw):
                if (wmask[i] >> e) & 1:
                    cap += 1
    ii = np.empty(cap, np.int64)
    ee = np.empty(cap, np.int64)
    ff = np.empty((cap, 3))
    cc = np.empty((cap, 3))
    nn = np.empty((cap, 3))
    q = 0
    for i in range(n):
        if not alive[i] or wmask[i] == 0:
            continue
        ri = rad[i]
        for e in range(nw):
            if not (wmask[i] >> e) & 1:
                continue
            ok, gap, nx, ny, nz = wall_gap(walls, e, x[i, 0], x[i, 1], x[i, 2], ri)
            if (not ok) or gap >= 0.0 or walls[e, W_ACTIVE] < 0.5:
                continue
            delta = -gap
            # the same effective radius as the engine's wall loop (concave walls, docs/physics.md)
            r_eff = ri
            if walls[e, W_TYPE] == SEGMENT:
                rho = math.sqrt(x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1])
                if rho > 1e-300:
                    nr = (nx * x[i, 0] + ny * x[i, 1]) / rho
                    if nr < -1e-12:
                        rho_c = rho - (gap + ri) * nr
                        r_eff = ri * 2.0 * rho_c / (2.0 * rho_c - ri)
            wx = ri * w[i, 0]
            wy = ri * w[i, 1]
            wz = ri * w[i, 2]
            vx = v[i, 0] + (ny * wz - nz * wy)
            vy = v[i, 1] + (nz * wx - nx * wz)
            vz = v[i, 2] + (nx * wy - ny * wx)
            cfx, cfy, cfz, ftx, fty, ftz, sx, sy, sz, fn = contact_force(
                law,
                pw[1],
                pw[2],
                pw[3],
                pw[4],
                pw[5],
                pw[6],
                pw[7],
                nx,
                ny,
                nz,
                delta,
                r_eff,
                mass[i],
                vx,
                vy,
                vz,
                whist[i, e, 0],
                whist[i, e, 1],
                whist[i, e, 2],
                0.0,
            )
            ii[q] = i
            ee[q] = e
            ff[q, 0] = cfx
            ff[q, 1] = cfy
            ff[q, 2] = cfz
            s = ri + gap  # centre to the wall surface
            cc[q, 0] = x[i, 0] - nx * s
            cc[q, 1] = x[i, 1] - ny * s
            cc[q, 2] = x[i, 2] - nz * s
            nn[q, 0] = nx
            nn[q, 1] = ny
            nn[q, 2] = nz
            q += 1
    return ii[:q], ee[:q], ff[:q], cc[:q], nn[:q]


_SPECIAL: dict = {}


def _kernels_for(sim):
    """(pair kernel, wall kernel) for the simulation's law: the cached built-ins, or copies
    compiled around a registered law's own ``scalar`` (:func:`hopperflow.model.jitspec.specialise`)."""
    scalar = getattr(getattr(sim, "law", None), "law", None)
    scalar = getattr(scalar, "scalar", None)
    if scalar is None:
        return _pair_contacts, _wall_contacts
    if scalar not in _SPECIAL:
        from ..model.contact.pair import njit_for
        from ..model.jitspec import specialise

        ns = specialise(
            globals(), ("_pair_contacts", "_wall_contacts"), contact_force=scalar, pair_contact=njit_for(scalar)
        )
        _SPECIAL[scalar] = (ns._pair_contacts, ns._wall_contacts)
    return _SPECIAL[scalar]


def sample_contacts(sim) -> ContactSample:
    """Every contact of a native or GPU :class:`~hopperflow.engines.native.simulation.Simulation`
    now (see the module docstring). Reads the state only; changes nothing."""
    pk, wk = _kernels_for(sim)
    x = np.ascontiguousarray(sim.x, float)
    v = np.ascontiguousarray(sim.v, float)
    w = np.ascontiguousarray(sim.w, float)
    rad = np.ascontiguousarray(sim.rad, float)
    mass = np.ascontiguousarray(sim.mass, float)
    alive = np.ascontiguousarray(sim.alive, np.uint8)
    off = np.ascontiguousarray(sim.off, np.int64)
    nbr = np.ascontiguousarray(sim.nbr, np.int64)
    hist = np.ascontiguousarray(sim.hist, float).reshape(-1, 3)
    if len(x) == 0:
        z3 = np.zeros((0, 3))
        zi = np.zeros(0, np.int64)
        return ContactSample(zi, zi, z3, z3, zi, zi, z3, z3, z3, z3, list(getattr(sim.wallset, "names", [])))
    pi, pj, pf, pb = pk(x, v, w, rad, mass, alive, off, nbr, hist, np.asarray(sim.pp, float))
    walls = np.ascontiguousarray(sim.walls, float)
    wi, we, wf, wc, wn = wk(
        x,
        v,
        w,
        rad,
        mass,
        alive,
        walls,
        np.ascontiguousarray(sim.wmask, np.int64),
        np.ascontiguousarray(sim.whist, float),
        np.asarray(sim.pw, float),
    )
    return ContactSample(pi, pj, pf, pb, wi, we, wf, wc, x[wi] - wc, wn, list(getattr(sim.wallset, "names", [])))
