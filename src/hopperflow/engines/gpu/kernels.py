"""CUDA kernels of the GPU engine (numba-cuda), and the host loops that launch them.

Every hot loop of the GPU engine is in this module; :mod:`.simulation` only holds the state and
calls :func:`run_steps`, :func:`rebuild_lists` and :func:`resort`. The contact law, the wall
gap and the wall reach are the shared scalar functions (:func:`hopperflow.model.contact.laws.compile_for`,
:func:`hopperflow.model.walls.compile_for`), and the per-particle wall forces and the Verlet half kick
and drift are the native kernels' own helpers (:func:`hopperflow.model.jitspec.retarget`), all
compiled here as device functions from the one source.

Data layout (float64 throughout, SI units; the per-particle arrays are the native engine's,
see :mod:`hopperflow.engines.native.kernels`):

  x, v, w, f, tq, x0   (N, 3);  rad, mass, inv_inertia, wovl, povl (N,);  alive (N,) uint8
  wmask (N,) int64, whist (N, n_walls, W)            wall candidates and histories (as native)
  nbr (cap, N) int32, cnt (N,) int32                 FULL neighbour list in ELL form, column-major
                                                     (entry k of particle i is nbr[k, i]: a warp
                                                     reads consecutive addresses)
  hist (W, cap, N)                                   the history of entry (i, nbr[k, i]) as seen
                                                     from i (the other entry holds −slip and the
                                                     rest unchanged); W = 3 (the tangential slip)
                                                     for the preset laws, contact.model.N_HIST
                                                     for a composed model (kernels_model.py)

Full list, one thread per particle, no atomics: each pair is evaluated by both of its threads.
Both evaluate the same expression on the same inputs -- the pair taken from its lower index, as
the native engine does -- and the higher-index thread negates the result, so Newton's third law
and the antisymmetry of the two history copies are exact (IEEE negation is exact; evaluating
"from each side" instead would not be once the compiler contracts a*b + c*d into an FMA).

Cell binning: cell ids, counts (atomics), an exclusive prefix sum (CuPy's cumsum when CuPy is
there and the simulator is not; else the chunked scan below), placement (atomics), then an
insertion sort of each cell's items by index, so the binning equals the native stable counting
sort and every list is a deterministic function of the positions (runs and resumes repeat bit
for bit on the same device).
"""

from __future__ import annotations

import os

import numpy as np
from numba import cuda

from ...model import jitcache
from ...model.contact.laws import compile_for
from ...model.contact.pair import compile_for as compile_pair
from ...model.jitspec import retarget
from ...model.walls import compile_for as compile_walls
from ..native import kernels as NK

jitcache.install_cuda()  # before the first cache=True kernel: the cache notices inlined sources

SIMULATOR = os.environ.get("NUMBA_ENABLE_CUDASIM", "0") == "1"
TPB = 32 if SIMULATOR else 128  # threads per block (the simulator runs each thread in Python)
SCAN_CHUNK = 32  # elements summed serially per thread in the portable prefix sum

contact_force = compile_for(cuda.jit(device=True))
pair_contact = compile_pair(cuda.jit(device=True), contact_force)
wall_gap = compile_walls(cuda.jit(device=True))
wall_reach = compile_walls(cuda.jit(device=True), "reach")

# The native kernels' per-particle helpers, compiled from their source as device functions (one
# source, two targets: jitspec.retarget), with the device versions of what they call: the cell
# lookup and the neighbour sweep of the list build, the wall-candidate mask, the escape test,
# the half-list slot of a pair (history transfer), the wall forces, the half kick, the drift
# and the end of a step. What stays below in two versions is what the layouts make differ: the
# GPU's list is ELL column-major and full (k_transfer_full's row search, _store_col), the
# native one CSR and half, with per-chunk spill buffers (compute_pair_forces); each is said
# where it is.


def _device(fn, **replace):
    return retarget(fn, cuda.jit(device=True), **replace)


def _store_col_py(out, i, c, j):
    """out[c, i] ← j: entry c of particle i in the ELL list (column-major, see the module
    docstring); the native scratch is particle-major (native kernels._store_row)."""
    out[c, i] = j


_store_col = cuda.jit(device=True)(_store_col_py)
_cell_of = _device(NK._cell_of)
_sweep_cells = _device(NK._sweep_cells, _cell_of=_cell_of, _store_row=_store_col)
_find = _device(NK._find)
_half_slot = _device(NK._half_slot, _find=_find)
_wall_mask = _device(NK._wall_mask, wall_reach=wall_reach)
_escape_side = _device(NK._escape_side)
_wall_r_eff = _device(NK._wall_r_eff)
_wall_forces = _device(NK._wall_forces, wall_gap=wall_gap, contact_force=contact_force, _wall_r_eff=_wall_r_eff)
_half_kick = _device(NK._half_kick)
_drift = _device(NK._drift)
_finish_particle = _device(NK._finish_particle, _wall_forces=_wall_forces, _half_kick=_half_kick, _drift=_drift)
# bit c set: float c of a history row changes sign with the pair's order (native
# kernels.FLIP_MASK: the presets' slip; a composed model's kernels get ModelChoice.flip_mask)
FLIP_MASK = NK.FLIP_MASK

try:  # CuPy is optional: the prefix sum of the binning uses it when present
    if SIMULATOR:
        raise ImportError
    import cupy as _cp
except Exception:  # noqa: BLE001 - any import problem means: not there
    _cp = None


def blocks(n: int) -> int:
    return max(1, (n + TPB - 1) // TPB)


def strided_blocks(n: int) -> int:
    """Blocks for a grid-stride kernel over n items: all of them on a device, one in the
    simulator (where every thread is a Python thread: the cell-sized loops dominate there)."""
    return 1 if SIMULATOR else blocks(n)


# --------------------------------------------------------------------------- scratch buffers


@cuda.jit(cache=True)
def k_zero1(a):
    for i in range(cuda.grid(1), a.shape[0], cuda.gridsize(1)):
        a[i] = 0


def scratch(g, name: str, n: int, dtype, zero: bool = False):
    """A device buffer of g reused across rebuilds (allocated again only when it must grow)."""
    buf = g.scratch.get(name)
    if buf is None or buf.shape[0] < n or buf.dtype != np.dtype(dtype):
        buf = cuda.device_array(max(n, 1), dtype)
        g.scratch[name] = buf
    buf = buf[:n] if buf.shape[0] != n else buf
    if zero and n:
        k_zero1[strided_blocks(n), TPB](buf)
    return buf


# --------------------------------------------------------------------------- binning


@cuda.jit(cache=True)
def k_cell_ids(x, alive, box_lo, inv_cell, dims, cid, counts):
    i = cuda.grid(1)
    if i < x.shape[0]:
        if alive[i]:
            ix, iy, iz = _cell_of(x[i, 0], x[i, 1], x[i, 2], box_lo, inv_cell, dims)
            c = (iz * dims[1] + iy) * dims[0] + ix
            cid[i] = c
            cuda.atomic.add(counts, c, 1)
        else:
            cid[i] = -1


@cuda.jit(cache=True)
def k_scan_chunks(a, tot, chunk):
    """tot[t] = sum of a[t*chunk : (t+1)*chunk]."""
    n = a.shape[0]
    for t in range(cuda.grid(1), tot.shape[0], cuda.gridsize(1)):
        s = 0
        for q in range(t * chunk, min((t + 1) * chunk, n)):
            s += a[q]
        tot[t] = s


@cuda.jit(cache=True)
def k_scan_apply(a, base, out, chunk):
    """out[q + 1] = base[t] + inclusive sum of a within chunk t (out[0] = 0 by thread 0)."""
    n = a.shape[0]
    if cuda.grid(1) == 0:
        out[0] = 0
    for t in range(cuda.grid(1), base.shape[0] - 1, cuda.gridsize(1)):
        s = base[t]
        for q in range(t * chunk, min((t + 1) * chunk, n)):
            s += a[q]
            out[q + 1] = s


@cuda.jit(cache=True)
def k_scan_serial(a, out):
    """Exclusive scan by one thread (short arrays): out[0] = 0, out[q + 1] = out[q] + a[q]."""
    if cuda.grid(1) == 0:
        s = 0
        out[0] = 0
        for q in range(a.shape[0]):
            s += a[q]
            out[q + 1] = s


def exclusive_scan(a, out) -> None:
    """out (len(a) + 1,) ← [0, a0, a0 + a1, ...] on the device (int64)."""
    global _cp
    n = a.shape[0]
    if _cp is not None:
        try:
            ca = _cp.asarray(a)
            co = _cp.asarray(out)
            co[0] = 0
            _cp.cumsum(ca, out=co[1:])
            _cp.cuda.get_current_stream().synchronize()
            return
        except Exception:  # noqa: BLE001 - CuPy unusable here: the portable scan below
            _cp = None
    if n <= 4 * SCAN_CHUNK:
        k_scan_serial[1, 1](a, out)
        return
    m = (n + SCAN_CHUNK - 1) // SCAN_CHUNK
    tot = cuda.device_array(m, np.int64)
    k_scan_chunks[strided_blocks(m), TPB](a, tot, SCAN_CHUNK)
    base = cuda.device_array(m + 1, np.int64)
    exclusive_scan(tot, base)  # recursion on the chunk totals
    k_scan_apply[strided_blocks(m), TPB](a, base, out, SCAN_CHUNK)


@cuda.jit(cache=True)
def k_place(cid, start, fill, items):
    i = cuda.grid(1)
    if i < cid.shape[0]:
        c = cid[i]
        if c >= 0:
            p = cuda.atomic.add(fill, c, 1)
            items[start[c] + p] = i


@cuda.jit(cache=True)
def k_sort_cells(start, items):
    """Each cell's items in increasing index (they were placed in atomic order)."""
    for c in range(cuda.grid(1), start.shape[0] - 1, cuda.gridsize(1)):
        a = start[c]
        b = start[c + 1]
        for p in range(a + 1, b):
            v = items[p]
            q = p - 1
            while q >= a and items[q] > v:
                items[q + 1] = items[q]
                q -= 1
            items[q + 1] = v


def bin_particles(g, d_x, fresh_items: bool = False):
    """Stable counting sort of g's alive particles (at positions d_x) by cell: (start
    (ncell+1,), items, n_alive). ``fresh_items``: items in a new buffer (the caller keeps it)."""
    n = d_x.shape[0]
    ncell = g.ncell
    cid = scratch(g, "cid", n, np.int64)
    counts = scratch(g, "counts", ncell, np.int64, zero=True)
    k_cell_ids[blocks(n), TPB](d_x, g.d["alive"], g.d_box_lo, g.inv_cell, g.d_dims, cid, counts)
    start = scratch(g, "start", ncell + 1, np.int64)
    exclusive_scan(counts, start)
    n_alive = int(start[ncell : ncell + 1].copy_to_host()[0])
    if fresh_items:
        items = cuda.device_array(max(n_alive, 1), np.int64)
    else:
        items = scratch(g, "items", max(n_alive, 1), np.int64)
    fill = scratch(g, "fill", ncell, np.int64, zero=True)
    k_place[blocks(n), TPB](cid, start, fill, items)
    k_sort_cells[strided_blocks(ncell), TPB](start, items)
    return start, items, n_alive


# --------------------------------------------------------------------------- neighbour list


@cuda.jit(cache=True)
def k_build_full(x, rad, alive, skin, box_lo, inv_cell, dims, start, items, nbr, cnt, maxcnt, half):
    """Row i of the full list: every j ≠ i closer than r_i + r_j + skin (with ``half``: only
    j > i, the native half list), in the native sweep order (z, y rows of three x-adjacent
    cells, items by index); cnt[i] may exceed the capacity nbr.shape[0] (then maxcnt tells the
    host to grow it and build again)."""
    i = cuda.grid(1)
    n = x.shape[0]
    if i >= n:
        return
    cap = nbr.shape[0]
    if not alive[i]:
        cnt[i] = 0
        return
    c = _sweep_cells(np.uint64(i), x, rad, skin, box_lo, inv_cell, dims, start, items, nbr, cap, half)
    cnt[i] = c
    cuda.atomic.max(maxcnt, 0, c)


@cuda.jit(device=True)
def _find_row(nbr, cnt, i, j):
    """k with nbr[k, i] == j, or −1: the ELL twin of native kernels._find (row i is column i
    here, a CSR slice there: the layouts make the two differ)."""
    for k in range(cnt[i]):
        if nbr[k, i] == j:
            return k
    return -1


@cuda.jit(device=True)
def _old_partner(hist, nbr, perm, n_old, k, i, oi):
    """Entry k of row i of a new list (both GPU transfers): its history zeroed; returns the old
    index of its partner, or −1 when either particle is new (oi = perm[i]; perm: new → old,
    an index < 0 or ≥ n_old is a new particle). Any history width (3 for the preset laws,
    contact.model.N_HIST for a composed model)."""
    for c in range(hist.shape[0]):
        hist[c, k, i] = 0.0
    if oi < 0 or oi >= n_old:
        return -1
    oj = perm[nbr[k, i]]
    if oj < 0 or oj >= n_old:
        return -1
    return oj


@cuda.jit(cache=True)
def k_transfer_full(nbr, cnt, onbr, ocnt, ohist, perm, n_old, hist, half):
    """hist of the new list from the old one: entry (i, j) takes old entry (perm[i], perm[j])
    (perm: new → old index; ≥ n_old or < 0 = new particle, no history). With ``half`` (both
    lists half lists) a pair whose order flipped is found in the other row, the floats of
    FLIP_MASK (the slip; a composed model's own mask) negated, the rest as it is (as native
    transfer_history)."""
    i = cuda.grid(1)
    if i >= cnt.shape[0]:
        return
    oi = perm[i]
    for k in range(cnt[i]):
        oj = _old_partner(hist, nbr, perm, n_old, k, i, oi)
        if oj < 0:
            continue
        a = oi
        b = oj
        sg = 1.0
        if half and oj < oi:
            a = oj
            b = oi
            sg = -1.0
        q = _find_row(onbr, ocnt, a, b)
        if q >= 0:
            for c in range(hist.shape[0]):
                hist[c, k, i] = (sg if (FLIP_MASK >> c) & 1 else 1.0) * ohist[c, q, a]


@cuda.jit(cache=True)
def k_transfer_half(nbr, cnt, hoff, hnbr, hhist, perm, n_old, hist):
    """hist of the new full list from a native half list (CSR off/nbr/hist, pairs stored under
    their lower index, see the native kernels): entry (i, j) takes the pair (perm[i], perm[j]),
    the floats of FLIP_MASK negated when it was stored from the other side, the rest of the row
    as it is (hhist and hist of the same width)."""
    i = cuda.grid(1)
    if i >= cnt.shape[0]:
        return
    oi = perm[i]
    for k in range(cnt[i]):
        oj = _old_partner(hist, nbr, perm, n_old, k, i, oi)
        if oj < 0:
            continue
        q, sg = _half_slot(hoff, hnbr, oi, oj)
        if q >= 0:
            for c in range(hist.shape[0]):
                hist[c, k, i] = (sg if (FLIP_MASK >> c) & 1 else 1.0) * hhist[q, c]


@cuda.jit(cache=True)
def k_wall_candidates(x, rad, alive, walls, skin, wmask, whist):
    """As native kernels.wall_candidates: bit mask of the elements whose closed extent is
    within the skin (wall_reach < r + skin, docs/physics.md), histories of the elements that left it
    cleared."""
    i = cuda.grid(1)
    if i < x.shape[0]:
        _wall_mask(i, x, rad, alive, walls, skin, wmask, whist)


@cuda.jit(cache=True)
def k_kill_escaped(x, alive, box_lo, box_hi, counts):
    """Particles outside the box are gone; counts[0] += through the bottom, counts[1] += other."""
    i = cuda.grid(1)
    if i < x.shape[0] and alive[i]:
        side = _escape_side(x, i, box_lo, box_hi)
        if side:
            alive[i] = 0
            cuda.atomic.add(counts, side - 1, 1)


@cuda.jit(cache=True)
def k_copy_rows(src, dst):
    i = cuda.grid(1)
    if i < src.shape[0]:
        for d in range(src.shape[1]):
            dst[i, d] = src[i, d]


# --------------------------------------------------------------------------- gathers (re-sort)


@cuda.jit(cache=True)
def k_gather1(src, perm, dst):
    i = cuda.grid(1)
    if i < dst.shape[0]:
        dst[i] = src[perm[i]]


@cuda.jit(cache=True)
def k_gather2(src, perm, dst):
    i = cuda.grid(1)
    if i < dst.shape[0]:
        p = perm[i]
        for d in range(src.shape[1]):
            dst[i, d] = src[p, d]


@cuda.jit(cache=True)
def k_gather3(src, perm, dst):
    i = cuda.grid(1)
    if i < dst.shape[0]:
        p = perm[i]
        for e in range(src.shape[1]):
            for d in range(src.shape[2]):
                dst[i, e, d] = src[p, e, d]


def gather(d_src, d_perm, n: int):
    dst = cuda.device_array((n,) + tuple(d_src.shape[1:]), d_src.dtype)
    if n == 0:
        return dst
    k = {1: k_gather1, 2: k_gather2, 3: k_gather3}[len(d_src.shape)]
    k[blocks(n), TPB](d_src, d_perm, dst)
    return dst


# --------------------------------------------------------------------------- forces


@cuda.jit(cache=True)
def k_pair_forces(x, v, w, rad, mass, nbr, cnt, hist, pp, dt, f, tq, povl, gate):
    """f, tq ← the particle–particle contact forces and torques on particle i (one thread per
    particle, full list); histories of i's entries updated; povl[i] = max(povl[i], largest
    overlap / min(d_i, d_j)). Each pair is evaluated from its lower index a (as the native
    half list does): n = (x_a − x_b)/|x_a − x_b|, v = v_a − v_b + n × (r_a ω_a + r_b ω_b), and the
    higher-index thread negates the force and its stored history (see the module docstring).
    ``gate`` (see :func:`run_steps`): a no-op once the list is stale (gate[GATE_MOVED] set by the
    last drift), and then gate[GATE_HALT] ← 1 so that this step's k_finish is one too.

    The contact itself is the shared pair_contact; the loop around it must differ from the
    native compute_pair_forces (a full list with one thread per particle and the sign of the
    pair's side, against a half list in chunks with spill buffers)."""
    i = cuda.grid(1)
    if i >= x.shape[0]:
        return
    if gate[GATE_MOVED]:
        if i == 0:
            gate[GATE_HALT] = 1
        return
    law = int(pp[0])
    ri = rad[i]
    fix = 0.0
    fiy = 0.0
    fiz = 0.0
    tix = 0.0
    tiy = 0.0
    tiz = 0.0
    omax = povl[i]
    for k in range(cnt[i]):
        j = nbr[k, i]
        if i < j:
            a = i
            b = j
            sg = 1.0
        else:
            a = j
            b = i
            sg = -1.0
        dx = x[a, 0] - x[b, 0]
        dy = x[a, 1] - x[b, 1]
        dz = x[a, 2] - x[b, 2]
        ra = rad[a]
        rb = rad[b]
        rs = ra + rb
        d2 = dx * dx + dy * dy + dz * dz
        if d2 >= rs * rs:
            hist[0, k, i] = 0.0  # not touching: the contact's history ends
            hist[1, k, i] = 0.0
            hist[2, k, i] = 0.0
            continue
        sx = sg * hist[0, k, i]  # the pair's history as seen from a
        sy = sg * hist[1, k, i]
        sz = sg * hist[2, k, i]
        fx, fy, fz, cx, cy, cz, sx, sy, sz, fn, delta = pair_contact(
            law, pp, dx, dy, dz, d2, ra, rb, mass[a], mass[b], v, w, a, b, sx, sy, sz, dt
        )
        hist[0, k, i] = sg * sx
        hist[1, k, i] = sg * sy
        hist[2, k, i] = sg * sz
        # the torque on either body is −r_self (n × F_t)
        fix += sg * fx
        fiy += sg * fy
        fiz += sg * fz
        tix -= ri * cx
        tiy -= ri * cy
        tiz -= ri * cz
        o = delta / (2.0 * min(ra, rb))
        if o > omax:
            omax = o
    f[i, 0] = fix
    f[i, 1] = fiy
    f[i, 2] = fiz
    tq[i, 0] = tix
    tq[i, 1] = tiy
    tq[i, 2] = tiz
    povl[i] = omax


@cuda.jit(cache=True)
def k_zero_forces(f, tq, gate):
    i = cuda.grid(1)
    if i < f.shape[0] and not gate[GATE_MOVED]:
        for d in range(3):
            f[i, d] = 0.0
            tq[i, d] = 0.0


@cuda.jit(cache=True)
def k_pair_forces_half(x, v, w, rad, mass, nbr, cnt, hist, pp, dt, f, tq, povl, gate):
    """The alternative to k_pair_forces: a half list (j > i only), each pair evaluated once by
    thread i, the reaction on j added with atomics (f, tq zeroed before by k_zero_forces).
    Half the arithmetic and history memory, but the order of the atomic sums varies from run to
    run: not bit-reproducible on a device (the simulator tests compare it to 1e-12). ``gate``
    as in k_pair_forces. Its loop reads like the native compute_pair_forces' (the distance
    test, the shared pair_contact, the accumulation in registers) and must differ from it where
    the reaction goes: atomics here, the chunk's own range or its spill buffer there."""
    i = cuda.grid(1)
    if i >= x.shape[0]:
        return
    if gate[GATE_MOVED]:
        if i == 0:
            gate[GATE_HALT] = 1
        return
    law = int(pp[0])
    ri = rad[i]
    mi = mass[i]
    xi = x[i, 0]
    yi = x[i, 1]
    zi = x[i, 2]
    fix = 0.0
    fiy = 0.0
    fiz = 0.0
    tix = 0.0
    tiy = 0.0
    tiz = 0.0
    omax = povl[i]
    for k in range(cnt[i]):
        j = nbr[k, i]
        dx = xi - x[j, 0]
        dy = yi - x[j, 1]
        dz = zi - x[j, 2]
        rj = rad[j]
        rs = ri + rj
        d2 = dx * dx + dy * dy + dz * dz
        if d2 >= rs * rs:
            hist[0, k, i] = 0.0
            hist[1, k, i] = 0.0
            hist[2, k, i] = 0.0
            continue
        mj = mass[j]
        fx, fy, fz, cx, cy, cz, sx, sy, sz, fn, delta = pair_contact(
            law, pp, dx, dy, dz, d2, ri, rj, mi, mj, v, w, i, j, hist[0, k, i], hist[1, k, i], hist[2, k, i], dt
        )
        hist[0, k, i] = sx
        hist[1, k, i] = sy
        hist[2, k, i] = sz
        fix += fx
        fiy += fy
        fiz += fz
        tix -= ri * cx
        tiy -= ri * cy
        tiz -= ri * cz
        cuda.atomic.add(f, (j, 0), -fx)
        cuda.atomic.add(f, (j, 1), -fy)
        cuda.atomic.add(f, (j, 2), -fz)
        cuda.atomic.add(tq, (j, 0), -rj * cx)
        cuda.atomic.add(tq, (j, 1), -rj * cy)
        cuda.atomic.add(tq, (j, 2), -rj * cz)
        o = delta / (2.0 * min(ri, rj))
        if o > omax:
            omax = o
    cuda.atomic.add(f, (i, 0), fix)
    cuda.atomic.add(f, (i, 1), fiy)
    cuda.atomic.add(f, (i, 2), fiz)
    cuda.atomic.add(tq, (i, 0), tix)
    cuda.atomic.add(tq, (i, 1), tiy)
    cuda.atomic.add(tq, (i, 2), tiz)
    povl[i] = omax


def pair_forces(g, gate=None) -> None:
    """This step's pair forces and torques into f, tq (full or half list, see g.half_list);
    ``gate``: the step loop's device flags (None: a fresh, open one)."""
    d = g.d
    L = g.lists
    nb = blocks(g.n)
    if gate is None:
        gate = new_gate()
    km = getattr(g, "model_kernels", None)  # a composed model's (engines/gpu/kernels_model.py)
    if g.half_list:
        k_zero_forces[nb, TPB](d["f"], d["tq"], gate)
        k = k_pair_forces_half if km is None else km.k_pair_forces_half
    else:
        k = k_pair_forces if km is None else km.k_pair_forces
    k[nb, TPB](
        d["x"],
        d["v"],
        d["w"],
        d["rad"],
        d["mass"],
        L.nbr,
        L.cnt,
        L.hist,
        g.d_pp,
        g.dt,
        d["f"],
        d["tq"],
        d["povl"],
        gate,
    )


@cuda.jit(cache=True)
def k_finish(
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
    pw,
    gvec,
    dt,
    wovl,
    then_drift,
    x0,
    half_skin,
    gate,
):
    """f, tq (pair part) += wall contacts + gravity m·gvec; the second half kick of velocity
    Verlet; with then_drift the next step's first half kick and drift too (as the native
    finish_forces). gate[GATE_MOVED] ← 1 when a particle moved more than half_skin since the last
    build. A no-op when this step's pair kernel found the list stale (gate[GATE_HALT]); else
    thread 0 counts the step in gate[GATE_DONE] (see :func:`run_steps`)."""
    i = cuda.grid(1)
    if i >= x.shape[0]:
        return
    if gate[GATE_HALT]:
        return
    if i == 0:
        gate[GATE_DONE] += 1
    if not alive[i]:
        return
    # the pair part is already in f, tq (k_pair_forces); the native finish sums the chunks'
    # spilled reactions into it first: the one part of the finish that must differ. The 25
    # arguments repeat the native call's: grouping them in tuples cost the native finish 13-18 %
    # (paired A/B, docs/benchmarks.md), so the compiled hot loop keeps them flat
    moved = _finish_particle(
        i,
        f[i, 0],
        f[i, 1],
        f[i, 2],
        tq[i, 0],
        tq[i, 1],
        tq[i, 2],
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
        half_skin * half_skin,
    )
    if moved:
        gate[GATE_MOVED] = 1


@cuda.jit(cache=True)
def k_initial_integrate(x, v, w, f, tq, mass, inv_inertia, alive, x0, dt, half_skin, gate):
    """Velocity Verlet, first half (nve/sphere): v, ω by half a step, x by a full step;
    gate[GATE_MOVED] ← 1 when a particle moved more than half_skin since the last build."""
    i = cuda.grid(1)
    if i < x.shape[0] and alive[i]:
        _half_kick(i, v, w, f, tq, mass, inv_inertia, 0.5 * dt)
        if _drift(i, x, v, x0, dt, half_skin * half_skin):
            gate[GATE_MOVED] = 1


# --------------------------------------------------------------------------- host loops


class Lists:
    """The full neighbour list on the device (ELL, column-major) and its history; the entries
    k < cnt[i] of every row are written by the build and the history transfer, the rest are
    never read (uninitialised memory)."""

    def __init__(self, n: int, cap: int, hist_dtype=np.float64, width: int = 3):
        """``hist_dtype``: float64, or float32 for the mixed-precision option (the histories
        stored in float32, every contact computed in float64; see GpuSimulation). ``width``:
        floats of history per entry (3, the slip, for the preset laws; contact.model.N_HIST
        for a composed model): hist is (width, cap, N)."""
        self.cap = max(1, cap)
        self.n = n
        self.nbr = cuda.device_array((self.cap, max(n, 1)), np.int32)
        self.cnt = cuda.device_array(max(n, 1), np.int32)
        self.hist = cuda.device_array((width, self.cap, max(n, 1)), hist_dtype)

    def nbytes(self) -> int:
        return int(self.nbr.nbytes + self.cnt.nbytes + self.hist.nbytes)


INITIAL_CAP = 32


def build_full_list(g, n: int, cap_hint: int, xs=None) -> Lists:
    """A new full list for the positions ``xs`` (default: the current ones) of ``g`` (a
    GpuSimulation's device arrays); reuses g's spare list buffers when they are large enough."""
    if xs is None:
        xs = g.d["x"]
    start, items, _ = bin_particles(g, xs)
    cap = max(cap_hint, 1)
    while True:
        spare = g.spare_lists
        hd = getattr(g, "hist_dtype", np.float64)
        hw = getattr(g, "hist_width", 3)
        if (
            spare is not None
            and spare.n == n
            and spare.cap >= cap
            and spare.hist.dtype == hd
            and spare.hist.shape[0] == hw
        ):
            L = spare
            g.spare_lists = None
        else:
            L = Lists(n, cap, hd, hw)
        mx = cuda.to_device(np.zeros(1, np.int64))
        k_build_full[blocks(n), TPB](
            xs,
            g.d["rad"],
            g.d["alive"],
            g.skin,
            g.d_box_lo,
            g.inv_cell,
            g.d_dims,
            start,
            items,
            L.nbr,
            L.cnt,
            mx,
            g.half_list,
        )
        m = int(mx.copy_to_host()[0])
        if m <= L.cap:
            return L
        cap = m + 8  # overflow: grow and sweep again


def kill_escaped(g) -> tuple[int, int]:
    n = g.n
    if n == 0:
        return 0, 0
    c = cuda.to_device(np.zeros(2, np.int64))
    k_kill_escaped[blocks(n), TPB](g.d["x"], g.d["alive"], g.d_box_lo, g.d_box_hi, c)
    h = c.copy_to_host()
    return int(h[0]), int(h[1])


def transfer_kernels(g):
    """(k_transfer_half, k_transfer_full) for g: a composed model's own (its flip mask,
    engines/gpu/kernels_model.py), else this module's."""
    km = getattr(g, "model_kernels", None)
    if km is not None:
        return km.k_transfer_half, km.k_transfer_full
    return k_transfer_half, k_transfer_full


def rebuild_lists(g, perm=None, n_old: int | None = None, half=None) -> None:
    """New full list at the current positions; histories carried over from g.lists (or from the
    native half list ``half`` = (off, nbr, hist) device arrays), keyed by the particle pair
    through ``perm`` (new → old index; None = identity); wall candidates; x0 ← x."""
    n = g.n
    old = g.lists
    L = build_full_list(g, n, old.cap if old is not None else INITIAL_CAP)
    if perm is None:
        perm = g.d_ident
    if n_old is None:
        n_old = old.n if old is not None else 0
    kt_half, kt_full = transfer_kernels(g)
    if half is not None:
        kt_half[blocks(n), TPB](L.nbr, L.cnt, half[0], half[1], half[2], perm, n_old, L.hist)
    elif old is not None and old.n > 0:
        kt_full[blocks(n), TPB](L.nbr, L.cnt, old.nbr, old.cnt, old.hist, perm, n_old, L.hist, g.half_list)
    else:  # no history anywhere: the transfer with n_old = 0 only zeroes the entries
        kt_full[blocks(n), TPB](L.nbr, L.cnt, L.nbr, L.cnt, L.hist, perm, 0, L.hist, g.half_list)
    g.lists = L
    g.list_builds = getattr(g, "list_builds", 0) + 1  # (run_steps: the list's age is its own)
    if old is not None and old.n == n:
        g.spare_lists = old  # double buffering: the next build reuses its memory
    k_wall_candidates[blocks(n), TPB](g.d["x"], g.d["rad"], g.d["alive"], g.d_walls, g.skin, g.d["wmask"], g.d["whist"])
    k_copy_rows[blocks(n), TPB](g.d["x"], g.d["x0"])


# the step loop's device flags (int64): the list is stale (a particle moved more than half the
# skin since the last build), this step is a no-op, steps completed since the host last cleared
GATE_MOVED = 0
GATE_HALT = 1
GATE_DONE = 2
BATCH_MIN = 4  # steps launched between two reads of the gate, at least ...
BATCH_MAX = 256  # ... and at most (the host reads it at a rebuild and at the end of advance)


def new_gate():
    return cuda.to_device(np.zeros(3, np.int64))


@cuda.jit(cache=True)
def k_gate_clear(gate, keep_moved):
    if cuda.grid(1) == 0:
        if not keep_moved:
            gate[GATE_MOVED] = 0
        gate[GATE_HALT] = 0
        gate[GATE_DONE] = 0


def next_batch(lifetime: int, since: int, remaining: int) -> int:
    """Steps to launch before the next read of the gate: the steps the list is expected to
    last (``lifetime``, the last list's, minus the ``since`` steps it has lasted), so that a
    batch ends at its rebuild with no launch wasted when lifetimes repeat; once past the
    expected lifetime, batches of max(BATCH_MIN, since) (doubling: few reads in a long-lived
    list). Within [1, BATCH_MAX] and what is left of the advance."""
    want = lifetime - since if lifetime > since else max(BATCH_MIN, since)
    return max(1, min(remaining, BATCH_MAX, want))


def run_steps(g, nsteps: int, stats: dict | None = None) -> tuple[int, int]:
    """Advance ``nsteps`` velocity-Verlet steps on the device (the native run_steps' order:
    first half, then per step: rebuild if a particle moved half the skin, pair forces, walls +
    gravity + second half kick fused with the next first half). Returns (rebuilds, lost).

    No host read in the step loop: the steps are launched in batches (:func:`next_batch`); the
    rebuild decision is taken on the device (the drift sets gate[GATE_MOVED]; the next step's
    pair kernel then turns itself and every later kernel of the batch into a no-op, and the
    finish kernels count the steps done). The host reads the three flags once per batch -- at a
    rebuild, or at the end of the advance (a sample or a report) -- rebuilds if the list is
    stale, and launches the steps that are left. The arithmetic and its order are those of a
    step-by-step loop, so trajectories are unchanged. ``stats`` (optional) gets the number of
    gate reads and of launched steps (no-ops included)."""
    d = g.d
    n = g.n
    nb = blocks(n)
    hs = 0.5 * g.skin
    nreb = 0
    lost = 0
    reads = 0
    launched = 0
    gate = new_gate()
    k_initial_integrate[nb, TPB](
        d["x"], d["v"], d["w"], d["f"], d["tq"], d["mass"], d["inv_inertia"], d["alive"], d["x0"], g.dt, hs, gate
    )
    done = 0
    gap = getattr(g, "list_lifetime", 0)  # steps the last list lasted (0: not known yet)
    # steps the current list has lasted (across advances; 0 after any other rebuild)
    since = getattr(g, "list_age", 0) if getattr(g, "list_age_build", -1) == getattr(g, "list_builds", 0) else 0
    stale = False  # known stale (the last read said so)
    while done < nsteps:
        if stale:
            k_gate_clear[1, 1](gate, False)
            _, other = kill_escaped(g)
            lost += other
            rebuild_lists(g)
            nreb += 1
            gap = since
            since = 0
        k = next_batch(gap, since, nsteps - done)
        for j in range(k):
            pair_forces(g, gate)
            finish(g, done + j + 1 < nsteps, gate)
        launched += k
        h = gate.copy_to_host()  # the one read of the batch
        reads += 1
        ran = int(h[GATE_DONE])
        done += ran
        since += ran
        stale = bool(h[GATE_MOVED])  # (a batch cut short is always a stale list)
        if not stale:
            k_gate_clear[1, 1](gate, True)  # the step count of the next batch from 0
    g.list_lifetime = gap
    g.list_age = since
    g.list_age_build = getattr(g, "list_builds", 0)
    if stats is not None:
        stats["gate_reads"] = stats.get("gate_reads", 0) + reads
        stats["launched_steps"] = stats.get("launched_steps", 0) + launched
        stats["steps"] = stats.get("steps", 0) + nsteps
    return nreb, lost


def resort(g):
    """Drop the particles that left the box and sort the rest by cell (native full_rebuild's
    order: a stable sort by cell id); returns (perm new → old (device), n_new)."""
    _, items, n_alive = bin_particles(g, g.d["x"], fresh_items=True)
    return items, n_alive


def finish(g, then_drift: bool, flag) -> None:
    """k_finish on g's state: wall forces and gravity added to the pair forces, the second half
    kick and, with ``then_drift``, the next step's first half (``flag``: the step loop's gate,
    flag[GATE_MOVED] = 1 when a particle has moved half the skin since the last build); a
    composed model's k_finish (its wall forces) where g has one."""
    d = g.d
    km = getattr(g, "model_kernels", None)
    k = k_finish if km is None else km.k_finish
    k[blocks(g.n), TPB](
        d["x"],
        d["v"],
        d["w"],
        d["f"],
        d["tq"],
        d["rad"],
        d["mass"],
        d["inv_inertia"],
        d["alive"],
        g.d_walls,
        d["wmask"],
        d["whist"],
        g.d_pw,
        g.d_gvec,
        g.dt,
        d["wovl"],
        then_drift,
        d["x0"],
        0.5 * g.skin,
        flag,
    )


def finish_once(g, then_drift: bool) -> int:
    """One k_finish (the tests' static comparison); the moved flag."""
    flag = new_gate()
    finish(g, then_drift, flag)
    return int(flag.copy_to_host()[GATE_MOVED])
