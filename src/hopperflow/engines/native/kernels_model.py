"""The native engine's force kernels for a contact model composed of sub-models (docs/physics.md, contact sub-models,
:mod:`hopperflow.model.contact.model`): the loops of :mod:`.kernels` with the composed model in
place of the preset laws, a history row of :data:`~hopperflow.model.contact.model.N_HIST` floats
per contact (tangential, rolling, twisting, touch flag) and the rolling / twisting torques.

The preset laws keep :mod:`.kernels` untouched (their trajectories and speed). These kernels
are compiled per choice of sub-models (:func:`specialise`), with only the chosen sub-models'
scalar functions inlined; the neighbour lists, the cells and the integration helpers are those
of :mod:`.kernels`. Shapes and units as there, except

  hist   (n_pairs, N_HIST)          the pair's history row, as seen from the lower index i
  whist  (N, n_walls, N_HIST)       the wall contacts' rows
  pp, pw (N_COEF,)                  the coefficient vectors (model/contact/model.py)

Seen from the other body of a pair, the tangential slip and epsd's spring torque change sign;
sds's rolling displacement R*(ω_i − ω_j) × n, the twist (ω_i − ω_j)·n and the touch flag do not
(ModelChoice.flip_mask: the transfer and rebuild are compiled per model with it).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit, prange

from ...model.contact.model import N_HIST
from ...model.contact.pair import pair_kinematics
from ...model.walls import W_ACTIVE, wall_gap, wall_reach
from . import kernels as K

# bound per choice by specialise(): the composed contact function and the normal model's
# separation overlap δ_sep(c0, c1, R*) (≤ 0, jkr's beyond-contact range; 0 otherwise)
contact_model: Any = None
separation: Any = None

# the neighbour lists, the wall candidates and the integration helpers are the preset kernels';
# the history transfer and the rebuild are theirs too, compiled per model with its flip mask
# (specialise below)
build_neighbors = K.build_neighbors
wall_candidates = K.wall_candidates
balance_chunks = K.balance_chunks
kill_escaped = K.kill_escaped
initial_integrate = K.initial_integrate
_half_kick = K._half_kick
_drift = K._drift
_wall_r_eff = K._wall_r_eff


@njit(cache=False, inline="always", error_model="numpy", fastmath=True)
def _composed_contact(pp, dx, dy, dz, d2, ra, rb, ma, mb, v, w, a, b, h, dt):
    """One touching pair (a, b) under the composed model, seen from a: the shared pair
    kinematics (model/contact/pair.py) and the composed contact function on the history row
    ``h`` (updated in place, as seen from a). Returns (fx, fy, fz, cx, cy, cz, rx, ry, rz, δ): the
    force on a (N), the lever c = n × F_t (N; the torque on a is τ − r_a c, on b −τ − r_b c), the
    rolling + twisting torque τ on a (N·m) and the overlap δ (m). The pair loops of both
    engines (this module's compute_pair_forces, engines/gpu/kernels_model.py)."""
    nx, ny, nz, delta, r_eff, m_eff, vx, vy, vz = pair_kinematics(dx, dy, dz, d2, ra, rb, ma, mb, v, w, a, b)
    fx, fy, fz, ftx, fty, ftz, rx, ry, rz, fn = contact_model(
        pp, nx, ny, nz, delta, r_eff, m_eff, vx, vy, vz, w[a, 0] - w[b, 0], w[a, 1] - w[b, 1], w[a, 2] - w[b, 2], h, dt
    )
    cx = ny * ftz - nz * fty
    cy = nz * ftx - nx * ftz
    cz = nx * fty - ny * ftx
    return fx, fy, fz, cx, cy, cz, rx, ry, rz, delta


@njit(parallel=True, cache=False, error_model="numpy", fastmath=True)
def compute_pair_forces(x, v, w, f, tq, rad, mass, off, nbr, hist, chunks, fbuf, tbuf, spill_hi, pp, dt, ovl):
    """As :func:`.kernels.compute_pair_forces` with the composed model: τ_i = −r_i n × F_t + τ,
    τ_j = −r_j n × F_t − τ (τ the rolling + twisting torque on i); a touching contact of an
    adhesive normal model lasts while δ > δ_sep (its touch flag in hist[k, N_HIST − 1])."""
    nchunk = chunks.shape[0] - 1
    last = N_HIST - 1
    for c0 in prange(nchunk):
        c = np.uint64(c0)
        omax = 0.0
        lo = np.uint64(chunks[c])
        hi = np.uint64(chunks[c + 1])
        top = np.uint64(0)
        for i in range(lo, hi):
            for d in range(3):
                f[i, d] = 0.0
                tq[i, d] = 0.0
        for i in range(lo, hi):
            xi = x[i, 0]
            yi = x[i, 1]
            zi = x[i, 2]
            ri = rad[i]
            mi = mass[i]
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
                r_eff = ri * rj / rs
                if d2 >= rs * rs:
                    keep = False
                    if hist[k, last] > 0.0:
                        lim = rs - separation(pp[0], pp[1], r_eff)
                        keep = d2 < lim * lim
                    if not keep:
                        for q in range(N_HIST):
                            hist[k, q] = 0.0
                        continue
                hist[k, last] = 1.0
                fx, fy, fz, cx, cy, cz, rx, ry, rz, delta = _composed_contact(
                    pp, dx, dy, dz, d2, ri, rj, mi, mass[j], v, w, i, j, hist[k], dt
                )
                fix += fx
                fiy += fy
                fiz += fz
                tix += rx - ri * cx
                tiy += ry - ri * cy
                tiz += rz - ri * cz
                if j < hi:
                    f[j, 0] -= fx
                    f[j, 1] -= fy
                    f[j, 2] -= fz
                    tq[j, 0] -= rj * cx + rx
                    tq[j, 1] -= rj * cy + ry
                    tq[j, 2] -= rj * cz + rz
                else:
                    fbuf[c, j, 0] -= fx
                    fbuf[c, j, 1] -= fy
                    fbuf[c, j, 2] -= fz
                    tbuf[c, j, 0] -= rj * cx + rx
                    tbuf[c, j, 1] -= rj * cy + ry
                    tbuf[c, j, 2] -= rj * cz + rz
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


@njit(cache=False, inline="always", error_model="numpy", fastmath=True)
def _wall_forces(i, x, v, w, rad, mass, walls, wmask, whist, pw, dt):
    """As :func:`.kernels._wall_forces` with the composed model (the wall does not spin)."""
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
    last = N_HIST - 1
    ri = rad[i]
    for e in range(walls.shape[0]):
        if not (m >> e) & 1:
            continue
        ok, gap, nx, ny, nz = wall_gap(walls, e, x[i, 0], x[i, 1], x[i, 2], ri)
        r_eff = _wall_r_eff(x, i, walls, e, gap, nx, ny, ri) if ok else ri
        touching = ok and walls[e, W_ACTIVE] >= 0.5 and gap < 0.0
        if ok and walls[e, W_ACTIVE] >= 0.5 and not touching and whist[i, e, last] > 0.0:
            touching = -gap > separation(pw[0], pw[1], r_eff)
        if not touching:
            for q in range(N_HIST):
                whist[i, e, q] = 0.0
            continue
        delta = -gap
        whist[i, e, last] = 1.0
        wx = ri * w[i, 0]
        wy = ri * w[i, 1]
        wz = ri * w[i, 2]
        vx = v[i, 0] + (ny * wz - nz * wy)
        vy = v[i, 1] + (nz * wx - nx * wz)
        vz = v[i, 2] + (nx * wy - ny * wx)
        cfx, cfy, cfz, ftx, fty, ftz, rx, ry, rz, fn = contact_model(
            pw, nx, ny, nz, delta, r_eff, mass[i], vx, vy, vz, w[i, 0], w[i, 1], w[i, 2], whist[i, e], dt
        )
        fx += cfx
        fy += cfy
        fz += cfz
        tx += rx - ri * (ny * ftz - nz * fty)
        ty += ry - ri * (nz * ftx - nx * ftz)
        tz += rz - ri * (nx * fty - ny * ftx)
        o = delta / (2.0 * ri)
        if o > omax:
            omax = o
    return fx, fy, fz, tx, ty, tz, omax


# finish_forces and run_steps are the preset kernels' own source, recompiled below with this
# module's _wall_forces and compute_pair_forces (jitspec.specialise)
SPECIALISED = (
    "_composed_contact",
    "compute_pair_forces",
    "_wall_forces",
)
_SPECIALISED: dict = {}


def _spec(module_globals: dict, names: tuple[str, ...], tag: str | None = None, **replace):
    """:func:`hopperflow.model.jitspec.specialise` for one composed model. The copies share their
    source and qualified name with the cached preset kernels, so numba's disk cache, which keys
    a kernel on its file, line and qualified name, could load one for the other: with ``tag``
    (:func:`cache_tag`, one per choice of sub-models and their sources) each copy's qualified
    name becomes ``<name>__m<tag>`` and it is cached on disk under that name (the package's
    dependency stamp, :mod:`hopperflow.model.jitcache`, still notices an edit of any inlined
    source); without it the copies are compiled in memory only."""
    import types
    from types import SimpleNamespace

    import numba

    g = dict(module_globals)
    g.update(replace)
    for name in names:
        disp = module_globals[name]
        py = disp.py_func
        f = types.FunctionType(py.__code__, g, py.__name__, py.__defaults__, py.__closure__)
        opts = {k: v for k, v in disp.targetoptions.items() if k not in ("nopython", "boundscheck", "cache")}
        if tag is not None:
            f.__qualname__ = f"{py.__qualname__}__m{tag}"
            opts["cache"] = True
        g[name] = numba.njit(**opts)(f)
    return SimpleNamespace(**{name: g[name] for name in names})


def cache_tag(choice) -> str | None:
    """A name for the composed model ``choice`` in numba's disk cache: the SHA-256 (16 hex digits)
    of the chosen sub-models' names and of the source files of their functions. The files of the
    package are in the cache's dependency stamp already; a plugin's sub-model is not, so its file
    is hashed here and an edit of it compiles afresh. None (no disk cache: compiled in memory)
    when a sub-model's function has no source file (defined in an interactive session)."""
    import hashlib
    import inspect

    h = hashlib.sha256(repr(choice.key()).encode())
    for sm in choice.submodels().values():
        for fn in (sm.scalar, sm.separation):
            if fn is None:
                continue
            try:
                path = inspect.getsourcefile(fn)
                with open(path or "", "rb") as fh:
                    h.update(fh.read())
            except (OSError, TypeError):
                return None
    return h.hexdigest()[:16]


def specialise(choice):
    """The kernels for the composed model ``choice`` (a :class:`~hopperflow.model.contact.model.ModelChoice`):
    a namespace with the names the :class:`~.simulation.Simulation` calls (run_steps,
    build_neighbors, transfer_history, wall_candidates, balance_chunks, kill_escaped, …).
    Compiled on first use and cached on disk per choice (:func:`cache_tag`); memoised."""
    from ...model.contact.model import compile_model

    key = choice.key()
    if key not in _SPECIALISED:
        import numba

        sep = choice.submodels()["normal"].separation
        if sep is None:

            def sep(c0, c1, r_eff):
                return 0.0

        rep = {
            "contact_model": compile_model(choice),
            "separation": numba.njit(inline="always", error_model="numpy", fastmath=True)(sep),
        }
        tag = cache_tag(choice)
        ns = _spec(globals(), SPECIALISED, tag, **rep)
        # the preset step loop, around these force kernels
        # (and the preset history transfer with this model's flip mask: which floats of the
        # row change sign when a re-sort swaps a pair's order)
        g = {
            "_wall_forces": ns._wall_forces,
            "compute_pair_forces": ns.compute_pair_forces,
            "FLIP_MASK": choice.flip_mask(),
        }
        loop = _spec(
            vars(K), ("_finish_particle", "finish_forces", "transfer_history", "rebuild", "run_steps"), tag, **g
        )
        ns.finish_forces = loop.finish_forces
        ns.run_steps = loop.run_steps
        ns.transfer_history = loop.transfer_history
        ns.rebuild = loop.rebuild
        for name in (
            "build_neighbors",
            "wall_candidates",
            "balance_chunks",
            "kill_escaped",
            "initial_integrate",
        ):
            setattr(ns, name, globals()[name])
        ns.wall_gap = wall_gap
        ns.wall_reach = wall_reach
        _SPECIALISED[key] = ns
    return _SPECIALISED[key]
