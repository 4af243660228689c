"""Numba kernels of the native engine: neighbour lists, forces, velocity-Verlet integration.

All parameters arrive as arguments (numba freezes globals as constants). Array shapes and units:

  x, v, w        (N, 3) positions (m), velocities (m/s), angular velocities (rad/s)
  f, tq          (N, 3) forces (N) and torques (N·m) of the last force evaluation
  rad, mass      (N,)   radii (m), masses (kg); inv_inertia (N,) = 1 / (2/5 m r²) (1/(kg·m²))
  alive          (N,)   uint8: 1 = in the domain; 0 = left the box (not integrated, no contacts)
  x0             (N, 3) positions at the last neighbour-list build (m)
  off, nbr, hist half neighbour list in CSR form: pairs (i, nbr[k]) with nbr[k] > i for
                 k in [off[i], off[i+1]); hist[k] (3,) is that pair's tangential displacement (m),
                 stored as seen from the lower index i (the other side sees −hist)
  walls          (n_walls, N_WALL_COLS) wall elements (geometry.py); wmask (N,) int64 bit mask of
                 the elements within reach at the last build; whist (N, n_walls, 3) wall histories
  fbuf, tbuf     (n_chunks, N, 3) per-thread spill buffers of force / torque: chunk c adds the
                 reactions on particles beyond its own range there (no atomics needed)
  spill_hi       (n_chunks,) int64: 1 + the highest particle index chunk c spilled to (or 0)
  chunks         (n_chunks + 1,) particle-index bounds of the chunks, balanced by pair count
  pp, pw         packed law parameters particle–particle / particle–wall (materials.LawParameters)

The half list computes each contact once and keeps Newton's third law exact (the j side receives
exactly −F). Chunk c owns particles [chunks[c], chunks[c+1]): it zeroes and accumulates their
forces in f, tq directly; since j > i, only reactions on particles past its range go to its
spill buffer, and finish_forces adds the spilled part (a band of a few cell layers at each chunk
boundary) instead of reducing whole per-thread copies of the force arrays.

The per-particle helpers (``_cell_of``, ``_sweep_cells``, ``_half_slot``, ``_wall_mask``,
``_escape_side``, ``_wall_r_eff``, ``_wall_forces``, ``_half_kick``, ``_drift``,
``_finish_particle``) are the one source of both engines: the GPU engine compiles them as device
functions (model/jitspec.retarget, engines/gpu/kernels.py; table in docs/gpu.md). Only what
the layouts make differ is written twice, and said so where it is.

Loop indices and indices read from arrays are cast to np.uint64 in the parallel kernels: for a
signed index numba cannot prove ≥ 0 it emits a negative-index wraparound test at every access
(about 10 % of the pair loop); the results are bit for bit the same.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ...model import jitcache  # noqa: F401  (before any cache=True kernel: the cache notices inlined sources)
from ...model.contact.laws import contact_force
from ...model.contact.pair import njit_for as pair_njit_for
from ...model.contact.pair import pair_contact
from ...model.walls import SEGMENT, W_ACTIVE, W_TYPE, wall_gap, wall_reach  # noqa: F401  (also the tests')

# --------------------------------------------------------------------------- neighbour lists


@njit(cache=True, error_model="numpy")
def _cell_of(px, py, pz, box_lo, inv_cell, dims):
    ix = int((px - box_lo[0]) * inv_cell)
    iy = int((py - box_lo[1]) * inv_cell)
    iz = int((pz - box_lo[2]) * inv_cell)
    ix = min(max(ix, 0), dims[0] - 1)
    iy = min(max(iy, 0), dims[1] - 1)
    iz = min(max(iz, 0), dims[2] - 1)
    return ix, iy, iz


@njit(cache=True, error_model="numpy")
def build_cells(x, alive, box_lo, inv_cell, dims):
    """Counting sort of the alive particles into cubic cells: (cell_start, cell_items)."""
    n = x.shape[0]
    ncell = dims[0] * dims[1] * dims[2]
    cid = np.empty(n, np.int64)
    start = np.zeros(ncell + 1, np.int64)
    for i in range(n):
        if alive[i]:
            ix, iy, iz = _cell_of(x[i, 0], x[i, 1], x[i, 2], box_lo, inv_cell, dims)
            c = (iz * dims[1] + iy) * dims[0] + ix
            cid[i] = c
            start[c + 1] += 1
        else:
            cid[i] = -1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(max(start[ncell], 1), np.int64)
    for i in range(n):
        c = cid[i]
        if c >= 0:
            items[fill[c]] = i
            fill[c] += 1
    return start, items


@njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _store_row(out, i, c, j):
    """out[i, c] ← j: entry c of particle i's row in the native scratch (particle-major). The
    GPU's ELL list is column-major (out[c, i]): the one line of the sweep that must differ."""
    out[i, c] = j


@njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _sweep_cells(i, x, rad, skin, box_lo, inv_cell, dims, start, items, out, cap, half):
    """The neighbours of particle i (an unsigned index) in the 27 cells around it: every j ≠ i
    with |x_i − x_j| < r_i + r_j + skin (m), and with ``half`` only j > i (the half list). The
    cells are swept in x-rows (the three cells of a row are contiguous in the cell-sorted
    ``items``), z then y, items by index: the order is a deterministic function of the
    positions. The first ``cap`` are stored with :func:`_store_row`; returns how many there
    are (more than ``cap``: the caller grows the capacity and sweeps again). Both engines' list
    builds (native _pair_pass, GPU k_build_full)."""
    ix, iy, iz = _cell_of(x[i, 0], x[i, 1], x[i, 2], box_lo, inv_cell, dims)
    cnt = 0
    xi = x[i, 0]
    yi = x[i, 1]
    zi = x[i, 2]
    ri = rad[i] + skin
    for cz in range(max(iz - 1, 0), min(iz + 2, dims[2])):
        for cy in range(max(iy - 1, 0), min(iy + 2, dims[1])):
            row = (cz * dims[1] + cy) * dims[0]
            q0 = np.uint64(start[row + max(ix - 1, 0)])
            q1 = np.uint64(start[row + min(ix + 2, dims[0])])
            for q in range(q0, q1):
                j = np.uint64(items[q])
                if j == i or (half and j < i):
                    continue
                dx = xi - x[j, 0]
                dy = yi - x[j, 1]
                dz = zi - x[j, 2]
                cut = ri + rad[j]
                if dx * dx + dy * dy + dz * dz < cut * cut:
                    if cnt < cap:
                        _store_row(out, i, cnt, j)
                    cnt += 1
    return cnt


@njit(parallel=True, cache=True, error_model="numpy", fastmath=True)
def _pair_pass(x, rad, alive, skin, box_lo, inv_cell, dims, start, items, scratch, counts):
    """One sweep over the 27 surrounding cells: the neighbours j > i of each particle go into
    its row of ``scratch`` (fixed capacity); counts[i] may exceed the capacity (overflow)."""
    n = x.shape[0]
    cap = scratch.shape[1]
    for i0 in prange(n):
        i = np.uint64(i0)  # unsigned: see the module docstring
        if not alive[i]:
            counts[i] = 0
            continue
        counts[i] = _sweep_cells(i, x, rad, skin, box_lo, inv_cell, dims, start, items, scratch, cap, True)


@njit(parallel=True, cache=True, error_model="numpy", fastmath=True)
def _compact(scratch, counts, off, nbr):
    n = counts.shape[0]
    for i in prange(n):
        a = off[i]
        for k in range(counts[i]):
            nbr[a + k] = scratch[i, k]


@njit(cache=True, error_model="numpy")
def build_neighbors(x, rad, alive, skin, box_lo, inv_cell, dims):
    """Half neighbour list (CSR) of pairs closer than r_i + r_j + skin: (off, nbr).

    Cells are swept in x-rows (the three cells of a row are contiguous in the cell-sorted item
    array); rows of the list are in sweep order, which is deterministic."""
    n = x.shape[0]
    start, items = build_cells(x, alive, box_lo, inv_cell, dims)
    counts = np.zeros(n, np.int64)
    cap = 16
    while True:
        scratch = np.empty((n, cap), np.int64)
        _pair_pass(x, rad, alive, skin, box_lo, inv_cell, dims, start, items, scratch, counts)
        mx = 0
        for i in range(n):
            if counts[i] > mx:
                mx = counts[i]
        if mx <= cap:
            break
        cap = mx + 8  # overflow: grow and sweep again
    off = np.zeros(n + 1, np.int64)
    for i in range(n):
        off[i + 1] = off[i] + counts[i]
    nbr = np.empty(max(off[n], 1), np.int64)
    _compact(scratch, counts, off, nbr)
    return off, nbr


@njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _find(nbr, a, b, j):
    """Index of j in nbr[a:b] (a short row), or −1."""
    for q in range(a, b):
        if nbr[q] == j:
            return q
    return -1


@njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _half_slot(off, nbr, a, b):
    """Where the pair of particles a, b is in a half list (CSR off/nbr, each pair stored in
    the row of its lower index): (q, sign), q its entry or −1, sign −1.0 when b < a (the stored
    history is seen from b). The history transfers of both engines (native transfer_history,
    GPU k_transfer_half)."""
    if a < b:
        return _find(nbr, off[a], off[a + 1], b), 1.0
    return _find(nbr, off[b], off[b + 1], a), -1.0


# bit c set: float c of a contact's history row changes sign with the order of the pair (it is
# seen from one body). The presets' row is the tangential slip (m): all three. A composed model's
# kernels are compiled with its own mask (ModelChoice.flip_mask: the slip and epsd's spring
# torque flip; sds's rolling displacement, the twist, a_prev and the touch flag do not). A
# global, so numba compiles it in as a constant
FLIP_MASK = 0b111


@njit(parallel=True, cache=True, error_model="numpy", fastmath=True)
def transfer_history(new_off, new_nbr, old_off, old_nbr, old_hist, perm):
    """Carry each pair's history row (old_hist (n_pairs, width)) from the old list to the new one.

    perm[i_new] = i_old (−1 for a particle that did not exist). A pair is stored under its lower
    index; if the order of the two particles flipped, the floats of FLIP_MASK change sign."""
    n = new_off.shape[0] - 1
    width = old_hist.shape[1]
    hist = np.zeros((max(new_off[n], 1), width))
    for i0 in prange(n):
        i = np.uint64(i0)  # unsigned: see the module docstring
        oi = perm[i]
        if oi < 0:
            continue
        for k in range(np.uint64(new_off[i]), np.uint64(new_off[i + 1])):
            oj = perm[np.uint64(new_nbr[k])]
            if oj < 0:
                continue
            q, sign = _half_slot(old_off, old_nbr, oi, oj)
            if q >= 0:
                for c in range(width):
                    hist[k, c] = (sign if (FLIP_MASK >> c) & 1 else 1.0) * old_hist[q, c]
    return hist


@njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _wall_mask(i, x, rad, alive, walls, skin, wmask, whist):
    """wmask[i] ← the bit mask of the wall elements particle i may touch before the next build
    (wall_reach < r + skin: within the skin of the element's closed extent; 0 for a particle
    that is gone); the history rows (any width) of the elements that left the mask are
    cleared. Both engines' wall candidates (native wall_candidates, GPU k_wall_candidates)."""
    m = 0
    if alive[i]:
        reach = rad[i] + skin
        for e in range(walls.shape[0]):
            if wall_reach(walls, e, x[i, 0], x[i, 1], x[i, 2]) < reach:
                m |= 1 << e
    gone = wmask[i] & ~m
    wmask[i] = m
    if gone:
        for e in range(walls.shape[0]):
            if (gone >> e) & 1:
                for c in range(whist.shape[2]):
                    whist[i, e, c] = 0.0


@njit(parallel=True, cache=True, error_model="numpy", fastmath=True)
def wall_candidates(x, rad, alive, walls, skin, wmask, whist):
    """Bit mask of the wall elements each particle may touch before the next build; clears the
    history of the others (they cannot be in contact). An element is a candidate when the
    sphere is within the skin of its closed extent (wall_reach < r + skin), whatever face
    region the centre is in now: a list is rebuilt before any centre moves skin/2, so no contact
    can start between builds with an element outside the mask. Only an element that was a
    candidate before can hold history, so only those are cleared (the history array is large)."""
    for i0 in prange(x.shape[0]):
        _wall_mask(np.uint64(i0), x, rad, alive, walls, skin, wmask, whist)  # unsigned: see the module docstring


@njit(parallel=True, cache=True, error_model="numpy", fastmath=True)
def missed_wall_contacts(x, rad, alive, walls, wmask):
    """Diagnostic: how many (particle, active element) pairs overlap (wall_gap < 0) while the
    element is not in the particle's candidate mask — contacts the force loop would miss. 0 by
    construction of wall_candidates; the tests count it over whole runs."""
    n = x.shape[0]
    nw = walls.shape[0]
    total = 0
    for i0 in prange(n):
        i = np.uint64(i0)  # unsigned: see the module docstring
        if not alive[i]:
            continue
        for e in range(nw):
            if (wmask[i] >> e) & 1 or walls[e, W_ACTIVE] < 0.5:
                continue
            ok, gap, nx, ny, nz = wall_gap(walls, e, x[i, 0], x[i, 1], x[i, 2], rad[i])
            if ok and gap < 0.0:
                total += 1
    return total


@njit(cache=True, error_model="numpy")
def balance_chunks(off, nchunk):
    """Chunk bounds over particles so that each chunk has about the same pairs + particles."""
    n = off.shape[0] - 1
    chunks = np.zeros(nchunk + 1, np.int64)
    total = off[n] + n
    c = 1
    for i in range(n):
        while c < nchunk and off[i] + i >= c * total / nchunk:
            chunks[c] = i
            c += 1
    while c <= nchunk:
        chunks[c] = n
        c += 1
    chunks[nchunk] = n
    return chunks


@njit(cache=True, inline="always", error_model="numpy")
def _escape_side(x, i, box_lo, box_hi):
    """Where particle i is against the box (m): 0 inside, 1 out through the bottom (discharged),
    2 out elsewhere (a blow-up symptom). Both engines' kill_escaped."""
    out = False
    for d in range(3):
        if x[i, d] < box_lo[d] or x[i, d] > box_hi[d]:
            out = True
    if not out:
        return 0
    return 1 if x[i, 2] < box_lo[2] else 2


@njit(cache=True, error_model="numpy")
def kill_escaped(x, alive, box_lo, box_hi):
    """Mark particles outside the box as gone; returns how many left through the bottom and how
    many elsewhere (the latter is a blow-up symptom)."""
    bottom = 0
    other = 0
    for i in range(x.shape[0]):
        if alive[i]:
            side = _escape_side(x, i, box_lo, box_hi)
            if side:
                alive[i] = 0
                if side == 1:
                    bottom += 1
                else:
                    other += 1
    return bottom, other


@njit(cache=True, error_model="numpy")
def rebuild(x, rad, alive, x0, off, nbr, hist, wmask, whist, walls, skin, box_lo, box_hi, inv_cell, dims, nchunk, perm):
    """Full neighbour/wall rebuild with history carried over; returns (off, nbr, hist, chunks, lost)."""
    _, lost = kill_escaped(x, alive, box_lo, box_hi)  # leaving through the bottom is discharge
    noff, nnbr = build_neighbors(x, rad, alive, skin, box_lo, inv_cell, dims)
    nhist = transfer_history(noff, nnbr, off, nbr, hist, perm)
    wall_candidates(x, rad, alive, walls, skin, wmask, whist)
    x0[:, :] = x
    chunks = balance_chunks(noff, nchunk)
    return noff, nnbr, nhist, chunks, lost


# --------------------------------------------------------------------------- time stepping


@njit(parallel=True, cache=True, error_model="numpy", fastmath=True)
def compute_pair_forces(x, v, w, f, tq, rad, mass, off, nbr, hist, chunks, fbuf, tbuf, spill_hi, pp, dt, ovl):
    """f, tq ← all particle–particle contact forces and torques (reactions past a chunk's own
    range go to its spill buffer, see the module docstring); updates the pair histories;
    ovl[c] = largest overlap / min(d_i, d_j) seen by chunk c."""
    nchunk = chunks.shape[0] - 1
    law = int(pp[0])
    for c0 in prange(nchunk):
        c = np.uint64(c0)  # unsigned: see the module docstring
        omax = 0.0
        lo = np.uint64(chunks[c])
        hi = np.uint64(chunks[c + 1])
        top = np.uint64(0)
        for i in range(lo, hi):
            f[i, 0] = 0.0
            f[i, 1] = 0.0
            f[i, 2] = 0.0
            tq[i, 0] = 0.0
            tq[i, 1] = 0.0
            tq[i, 2] = 0.0
        for i in range(lo, hi):
            xi = x[i, 0]
            yi = x[i, 1]
            zi = x[i, 2]
            ri = rad[i]
            mi = mass[i]
            # i's force and torque accumulate in registers; j's go to f, tq when j is in this
            # chunk's range, else to the chunk's spill buffer
            fix = 0.0
            fiy = 0.0
            fiz = 0.0
            tix = 0.0
            tiy = 0.0
            tiz = 0.0
            for k in range(np.uint64(off[i]), np.uint64(off[i + 1])):
                j = np.uint64(nbr[k])
                dx = xi - x[j, 0]
                dy = yi - x[j, 1]
                dz = zi - x[j, 2]
                rj = rad[j]
                rs = ri + rj
                d2 = dx * dx + dy * dy + dz * dz
                if d2 >= rs * rs:
                    hist[k, 0] = 0.0  # not touching: the contact's history ends
                    hist[k, 1] = 0.0
                    hist[k, 2] = 0.0
                    continue
                # the shared pair kinematics and law (model/contact/pair.py), a = i, b = j
                fx, fy, fz, cx, cy, cz, sx, sy, sz, fn, delta = pair_contact(
                    law, pp, dx, dy, dz, d2, ri, rj, mi, mass[j], v, w, i, j, hist[k, 0], hist[k, 1], hist[k, 2], dt
                )
                hist[k, 0] = sx
                hist[k, 1] = sy
                hist[k, 2] = sz
                # torques τ_i = −r_i c, τ_j = −r_j c with c = n × F_t
                fix += fx
                fiy += fy
                fiz += fz
                tix -= ri * cx
                tiy -= ri * cy
                tiz -= ri * cz
                if j < hi:
                    f[j, 0] -= fx
                    f[j, 1] -= fy
                    f[j, 2] -= fz
                    tq[j, 0] -= rj * cx
                    tq[j, 1] -= rj * cy
                    tq[j, 2] -= rj * cz
                else:
                    fbuf[c, j, 0] -= fx
                    fbuf[c, j, 1] -= fy
                    fbuf[c, j, 2] -= fz
                    tbuf[c, j, 0] -= rj * cx
                    tbuf[c, j, 1] -= rj * cy
                    tbuf[c, j, 2] -= rj * cz
                    top = max(top, j + np.uint64(1))
                o = delta / (2.0 * min(ri, rj))
                if o > omax:
                    omax = o
            f[i, 0] += fix
            f[i, 1] += fiy
            f[i, 2] += fiz
            tq[i, 0] += tix
            tq[i, 1] += tiy
            tq[i, 2] += tiz
        spill_hi[c] = top
        ovl[c] = max(ovl[c], omax)


@njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _wall_r_eff(x, i, walls, e, gap, nx, ny, ri):
    """The effective radius R* (m) of particle i (radius ri, m) on wall element e at the gap
    ``gap`` (m) along the outward normal (nx, ny, ·): the concave curvature of the pipe, cone and
    cylinder to first order, as LAMMPS's region walls take it, R* = r · 2ρ/(2ρ − r), ρ the
    wall's radius at the contact point (docs/physics.md); r for a disc or a convex side. The
    preset and the composed wall forces (this module, kernels_model), and so the GPU's."""
    r_eff = ri
    if walls[e, W_TYPE] == SEGMENT:
        rho = math.sqrt(x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1])
        if rho > 1e-300:
            nr = (nx * x[i, 0] + ny * x[i, 1]) / rho
            if nr < -1e-12:
                rho_c = rho - (gap + ri) * nr
                r_eff = ri * 2.0 * rho_c / (2.0 * rho_c - ri)
    return r_eff


@njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _wall_forces(i, x, v, w, rad, mass, walls, wmask, whist, pw, dt):
    """Total wall force and torque on particle i; updates its wall histories."""
    fx = 0.0
    fy = 0.0
    fz = 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    omax = 0.0
    m = wmask[i]
    if m == 0:
        return fx, fy, fz, tx, ty, tz, omax
    law = int(pw[0])
    ri = rad[i]
    for e in range(walls.shape[0]):
        if not (m >> e) & 1:
            continue
        ok, gap, nx, ny, nz = wall_gap(walls, e, x[i, 0], x[i, 1], x[i, 2], ri)
        if (not ok) or gap >= 0.0 or walls[e, W_ACTIVE] < 0.5:
            whist[i, e, 0] = 0.0
            whist[i, e, 1] = 0.0
            whist[i, e, 2] = 0.0
            continue
        delta = -gap
        r_eff = _wall_r_eff(x, i, walls, e, gap, nx, ny, ri)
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
            dt,
        )
        whist[i, e, 0] = sx
        whist[i, e, 1] = sy
        whist[i, e, 2] = sz
        fx += cfx
        fy += cfy
        fz += cfz
        tx -= ri * (ny * ftz - nz * fty)
        ty -= ri * (nz * ftx - nx * ftz)
        tz -= ri * (nx * fty - ny * ftx)
        o = delta / (2.0 * ri)
        if o > omax:
            omax = o
    return fx, fy, fz, tx, ty, tz, omax


@njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _half_kick(i, v, w, f, tq, mass, inv_inertia, dtf):
    """v_i, ω_i advance by half a step under the current force and torque (nve/sphere)."""
    im = dtf / mass[i]
    ii = dtf * inv_inertia[i]
    v[i, 0] += im * f[i, 0]
    v[i, 1] += im * f[i, 1]
    v[i, 2] += im * f[i, 2]
    w[i, 0] += ii * tq[i, 0]
    w[i, 1] += ii * tq[i, 1]
    w[i, 2] += ii * tq[i, 2]


@njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _drift(i, x, v, x0, dt, lim2):
    """x_i advances by a full step; 1 if it is now more than sqrt(lim2) from x0_i (m), else 0."""
    x[i, 0] += dt * v[i, 0]
    x[i, 1] += dt * v[i, 1]
    x[i, 2] += dt * v[i, 2]
    dx = x[i, 0] - x0[i, 0]
    dy = x[i, 1] - x0[i, 1]
    dz = x[i, 2] - x0[i, 2]
    return 1 if dx * dx + dy * dy + dz * dz > lim2 else 0


@njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _finish_particle(
    i,
    fx,
    fy,
    fz,
    tx,
    ty,
    tz,
    x,
    v,
    w,
    f,
    tq,
    rad,
    mass,
    inv_inertia,
    walls,
    wmask,
    whist,
    pw,
    gvec,
    dt,
    wovl,
    then_drift,
    x0,
    lim2,
):
    """The end of a step for particle i (alive), given its pair force (fx, fy, fz) (N) and torque
    (tx, ty, tz) (N·m): f_i ← pair + wall contacts + m_i·gvec, τ_i ← pair + wall torques,
    wovl[i] ← the largest wall overlap / d_i so far; the second half kick of velocity Verlet;
    with ``then_drift`` the next step's first half kick and drift. Returns 1 if particle i then
    lies more than sqrt(lim2) (m) from its position at the last build, else 0. Both engines'
    force finish (native finish_forces, GPU k_finish)."""
    wfx, wfy, wfz, wtx, wty, wtz, o = _wall_forces(i, x, v, w, rad, mass, walls, wmask, whist, pw, dt)
    f[i, 0] = fx + (wfx + mass[i] * gvec[0])
    f[i, 1] = fy + (wfy + mass[i] * gvec[1])
    f[i, 2] = fz + (wfz + mass[i] * gvec[2])
    tq[i, 0] = tx + wtx
    tq[i, 1] = ty + wty
    tq[i, 2] = tz + wtz
    if o > wovl[i]:
        wovl[i] = o
    _half_kick(i, v, w, f, tq, mass, inv_inertia, 0.5 * dt)
    if then_drift:  # two half kicks, not one full one: the rounding of separate steps
        _half_kick(i, v, w, f, tq, mass, inv_inertia, 0.5 * dt)
        return _drift(i, x, v, x0, dt, lim2)
    return 0


@njit(parallel=True, cache=True, error_model="numpy", fastmath=True)
def finish_forces(
    x,
    v,
    w,
    f,
    tq,
    rad,
    mass,
    inv_inertia,
    alive,
    walls,
    wmask,
    whist,
    fbuf,
    tbuf,
    spill_hi,
    chunks,
    pw,
    gvec,
    dt,
    wovl,
    then_drift,
    x0,
    half_skin,
):
    """f, tq (pair part, from compute_pair_forces) += the chunks' spilled reactions (then cleared)
    + wall contacts + gravity m·gvec (m/s², normally (0, 0, −g)); then the second half kick of
    velocity Verlet (v, ω by dt/2). With ``then_drift`` the next step's first half (see
    initial_integrate) follows in the same pass, one sweep over the particles instead of two;
    returns how many particles then moved more than half_skin since the last build (else 0)."""
    n = x.shape[0]
    nchunk = fbuf.shape[0]
    lim2 = half_skin * half_skin
    moved = 0
    for i0 in prange(n):
        i = np.uint64(i0)  # unsigned: see the module docstring
        fx = f[i, 0]
        fy = f[i, 1]
        fz = f[i, 2]
        tx = tq[i, 0]
        ty = tq[i, 1]
        tz = tq[i, 2]
        for c in range(nchunk):
            if np.uint64(chunks[c + 1]) <= i and i < np.uint64(spill_hi[c]):
                fx += fbuf[c, i, 0]
                fy += fbuf[c, i, 1]
                fz += fbuf[c, i, 2]
                tx += tbuf[c, i, 0]
                ty += tbuf[c, i, 1]
                tz += tbuf[c, i, 2]
                fbuf[c, i, 0] = 0.0
                fbuf[c, i, 1] = 0.0
                fbuf[c, i, 2] = 0.0
                tbuf[c, i, 0] = 0.0
                tbuf[c, i, 1] = 0.0
                tbuf[c, i, 2] = 0.0
        if alive[i]:
            moved += _finish_particle(
                i,
                fx,
                fy,
                fz,
                tx,
                ty,
                tz,
                x,
                v,
                w,
                f,
                tq,
                rad,
                mass,
                inv_inertia,
                walls,
                wmask,
                whist,
                pw,
                gvec,
                dt,
                wovl,
                then_drift,
                x0,
                lim2,
            )
        else:
            f[i, 0] = fx
            f[i, 1] = fy
            f[i, 2] = fz
            tq[i, 0] = tx
            tq[i, 1] = ty
            tq[i, 2] = tz
    return moved


@njit(parallel=True, cache=True, error_model="numpy", fastmath=True)
def initial_integrate(x, v, w, f, tq, mass, inv_inertia, alive, x0, dt, half_skin):
    """Velocity Verlet, first half (LAMMPS nve/sphere): v, ω by half a step, x by a full step.
    Returns how many particles moved more than half the skin since the last build."""
    n = x.shape[0]
    dtf = 0.5 * dt
    lim2 = half_skin * half_skin
    moved = 0
    for i0 in prange(n):
        i = np.uint64(i0)  # unsigned: see the module docstring
        if alive[i]:
            _half_kick(i, v, w, f, tq, mass, inv_inertia, dtf)
            moved += _drift(i, x, v, x0, dt, lim2)
    return moved


@njit(cache=True, error_model="numpy")
def run_steps(nsteps, dt, gvec, state, nlist, walls, law, grid, scratch):
    """Advance ``nsteps`` velocity-Verlet steps, rebuilding the lists when a particle has moved
    more than skin/2. Arguments are grouped (see :class:`..simulation.Simulation` for the tuples):

      state    (x, v, w, f, tq, rad, mass, inv_inertia, alive, x0, wmask, whist)
      nlist    (off, nbr, hist, chunks)
      walls    (n_walls, N_WALL_COLS) packed wall elements
      law      (pp, pw) packed law constants particle–particle / particle–wall
      grid     (skin, box_lo, box_hi, inv_cell, dims)
      scratch  (fbuf, tbuf, spill_hi, ovl, wovl, ident)

    Returns the (possibly new) list tuple, the rebuild count and the number of particles lost
    through the sides or top of the box."""
    x, v, w, f, tq, rad, mass, inv_inertia, alive, x0, wmask, whist = state
    off, nbr, hist, chunks = nlist
    pp, pw = law
    skin, box_lo, box_hi, inv_cell, dims = grid
    fbuf, tbuf, spill_hi, ovl, wovl, ident = scratch
    nreb = 0
    lost = 0
    moved = initial_integrate(x, v, w, f, tq, mass, inv_inertia, alive, x0, dt, 0.5 * skin)
    for step in range(nsteps):
        if moved > 0:
            off, nbr, hist, chunks, l = rebuild(
                x,
                rad,
                alive,
                x0,
                off,
                nbr,
                hist,
                wmask,
                whist,
                walls,
                skin,
                box_lo,
                box_hi,
                inv_cell,
                dims,
                fbuf.shape[0],
                ident,
            )
            lost += l
            nreb += 1
        compute_pair_forces(x, v, w, f, tq, rad, mass, off, nbr, hist, chunks, fbuf, tbuf, spill_hi, pp, dt, ovl)
        # this step's second half kick, and the next step's first half in the same sweep
        moved = finish_forces(
            x,
            v,
            w,
            f,
            tq,
            rad,
            mass,
            inv_inertia,
            alive,
            walls,
            wmask,
            whist,
            fbuf,
            tbuf,
            spill_hi,
            chunks,
            pw,
            gvec,
            dt,
            wovl,
            step + 1 < nsteps,
            x0,
            0.5 * skin,
        )
    return (off, nbr, hist, chunks), nreb, lost


# --------------------------------------------------------------------------- other laws / walls

# the kernels that call contact_force or wall_gap, and those that call them
SPECIALISED = (
    "_wall_forces",
    "_finish_particle",
    "_wall_mask",
    "compute_pair_forces",
    "finish_forces",
    "wall_candidates",
    "missed_wall_contacts",
    "rebuild",
    "run_steps",
)
_SPECIALISED: dict = {}


def specialise(contact_force_fn=None, wall_gap_fn=None, wall_reach_fn=None):
    """The kernels of this module with ``contact_force``, ``wall_gap`` and/or ``wall_reach`` replaced by other
    compiled scalar functions of the same signature (a registered law's own ``scalar``, compiled
    with :func:`hopperflow.model.contact.laws.compile_for`-style flags). Same source, compiled in memory
    on first call; memoised per pair of functions. Returns a namespace with the names of
    :data:`SPECIALISED` plus the unchanged kernels the engine calls."""

    from ...model.jitspec import specialise as _spec

    key = (contact_force_fn, wall_gap_fn, wall_reach_fn)
    if key not in _SPECIALISED:
        rep = {}
        if contact_force_fn is not None:
            rep["contact_force"] = contact_force_fn
            # the pair loop reaches the law through the shared pair kinematics: a copy around it
            rep["pair_contact"] = pair_njit_for(contact_force_fn)
        if wall_gap_fn is not None:
            rep["wall_gap"] = wall_gap_fn
        if wall_reach_fn is not None:
            rep["wall_reach"] = wall_reach_fn
        ns = _spec(globals(), SPECIALISED, **rep)
        for name in ("build_neighbors", "transfer_history", "balance_chunks", "kill_escaped", "initial_integrate"):
            setattr(ns, name, globals()[name])
        ns.wall_gap = rep.get("wall_gap", wall_gap)
        ns.wall_reach = rep.get("wall_reach", wall_reach)
        _SPECIALISED[key] = ns
    return _SPECIALISED[key]
