"""The GPU engine's kernels for a contact model composed of sub-models (docs/physics.md, contact
sub-models; :mod:`hopperflow.model.contact.model`): the GPU twin of
:mod:`hopperflow.engines.native.kernels_model`.

Only what the composed model changes is here; the binning, the list build, the history
transfers (any row width: the slip flips sign with the pair's order, the rest does not), the
wall candidates and the step loop are :mod:`.kernels`' own. Compiled per choice of sub-models
(:func:`specialise`, memoised in memory, **not** cached on disk: the copies share their source
and qualified name with the preset kernels), with only the chosen sub-models' scalar functions
(``compile_model(choice, "cuda")``) in their globals:

  k_pair_forces       the full ELL list, one thread per particle, no atomics (below)
  k_pair_forces_half  the half list (j > i), reactions on j by atomics
  k_finish            :func:`.kernels.k_finish`'s own source, with the native composed
                      ``_wall_forces`` (``engines/native/kernels_model.py``) retargeted to the
                      device inside the native ``_finish_particle`` (jitspec.retarget: no GPU copy)

History rows are :data:`~hopperflow.model.contact.model.N_HIST` floats (``hist`` (N_HIST, cap,
N), ``whist`` (N, n_walls, N_HIST)): tangential [0:4] (the slip [0:3]; [3] mindlin_rescale's
a_prev), rolling [4:7], twist [7], touch flag [8].

**Both copies of a pair agree exactly** (the preset kernels' rule, docs/gpu.md): the two
threads of a pair evaluate it from its lower index a, b the higher (the native half list's
view: n from b to a, v = v_a − v_b + n × (r_a ω_a + r_b ω_b), ω_rel = ω_a − ω_b), on the row
as seen from a -- the stored slip times sg (+1 on a's thread, −1 on b's), the other entries as
stored (they are the same seen from either side: R* ω_rel × n, ω_rel·n and the flag do not
change sign when both a↔b and n → −n). The higher thread negates what flips: the force, the
stored slip and the rolling + twisting torque τ (on a: τ − r_a n × F_t; on b: −τ − r_b n × F_t);
it stores the rest of the row unchanged, so both copies stay the exact image of each other.
A touching contact of an adhesive normal model (jkr) is kept past δ = 0 while δ > δ_sep
(its touch flag set, as the native compute_pair_forces): both threads read the same flag and
take the same decision.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
from numba import cuda

from ...model.contact.model import N_HIST
from ...model.contact.pair import _pair_kinematics
from ...model.jitspec import retarget
from ..native import kernels as NK
from ..native import kernels_model as NKM
from . import kernels as GK
from .kernels import GATE_HALT, GATE_MOVED

# bound per choice by specialise(), device versions of what the native kernels_model binds: the
# pair under the composed model (native _composed_contact around the composed contact function),
# the normal model's separation overlap δ_sep(c0, c1, R*) (≤ 0: jkr's beyond-contact range; 0
# otherwise) and the flip mask (the history floats that change sign with the pair's order)
_composed_contact: Any = None
separation: Any = None
FLIP_MASK = 0
pair_kinematics = cuda.jit(device=True)(_pair_kinematics)  # the shared pair kinematics (model/contact/pair.py)

LAST = N_HIST - 1  # the touch flag


def k_pair_forces(x, v, w, rad, mass, nbr, cnt, hist, pp, dt, f, tq, povl, gate):
    """f, tq ← the composed model's contact forces and torques on particle i (one thread per
    particle, full ELL list, no atomics); the history rows of i's entries updated (as seen from
    i); povl[i] = max(povl[i], largest δ / (2 min(r_i, r_j))). Each pair from its lower index
    (see the module docstring); ``gate`` as in :func:`.kernels.k_pair_forces`. The loop differs
    from the native compute_pair_forces as the preset one does (a full row per thread and the
    sign of the pair's side, against a half list in chunks with spill buffers)."""
    i = cuda.grid(1)
    if i >= x.shape[0]:
        return
    if gate[GATE_MOVED]:
        if i == 0:
            gate[GATE_HALT] = 1
        return
    ri = rad[i]
    fix = 0.0
    fiy = 0.0
    fiz = 0.0
    tix = 0.0
    tiy = 0.0
    tiz = 0.0
    omax = povl[i]
    h = cuda.local.array(N_HIST, np.float64)  # the row as seen from a, in float64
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
            keep = False
            if hist[LAST, k, i] > 0.0:  # touching before: kept while δ > δ_sep (jkr)
                lim = rs - separation(pp[0], pp[1], ra * rb / rs)
                keep = d2 < lim * lim
            if not keep:
                for q in range(N_HIST):
                    hist[q, k, i] = 0.0
                continue
        for q in range(N_HIST):
            h[q] = (sg if (FLIP_MASK >> q) & 1 else 1.0) * hist[q, k, i]
        h[LAST] = 1.0
        fx, fy, fz, cx, cy, cz, rx, ry, rz, delta = _composed_contact(
            pp, dx, dy, dz, d2, ra, rb, mass[a], mass[b], v, w, a, b, h, dt
        )
        for q in range(N_HIST):
            hist[q, k, i] = (sg if (FLIP_MASK >> q) & 1 else 1.0) * h[q]
        fix += sg * fx
        fiy += sg * fy
        fiz += sg * fz
        # on a: τ − r_a n × F_t; on b: −τ − r_b n × F_t
        tix += sg * rx - ri * cx
        tiy += sg * ry - ri * cy
        tiz += sg * rz - ri * cz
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


def k_pair_forces_half(x, v, w, rad, mass, nbr, cnt, hist, pp, dt, f, tq, povl, gate):
    """The alternative to :func:`k_pair_forces`: a half list (j > i only), each pair evaluated
    once by thread i (a = i), the reaction on j (−F, −τ − r_j n × F_t) added with atomics (f, tq
    zeroed before by k_zero_forces). Not bit-reproducible on a device (the order of the atomic
    sums), as the preset half kernel."""
    i = cuda.grid(1)
    if i >= x.shape[0]:
        return
    if gate[GATE_MOVED]:
        if i == 0:
            gate[GATE_HALT] = 1
        return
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
    h = cuda.local.array(N_HIST, np.float64)
    for k in range(cnt[i]):
        j = nbr[k, i]
        dx = xi - x[j, 0]
        dy = yi - x[j, 1]
        dz = zi - x[j, 2]
        rj = rad[j]
        rs = ri + rj
        d2 = dx * dx + dy * dy + dz * dz
        if d2 >= rs * rs:
            keep = False
            if hist[LAST, k, i] > 0.0:
                lim = rs - separation(pp[0], pp[1], ri * rj / rs)
                keep = d2 < lim * lim
            if not keep:
                for q in range(N_HIST):
                    hist[q, k, i] = 0.0
                continue
        for q in range(N_HIST):
            h[q] = hist[q, k, i]
        h[LAST] = 1.0
        fx, fy, fz, cx, cy, cz, rx, ry, rz, delta = _composed_contact(
            pp, dx, dy, dz, d2, ri, rj, mi, mass[j], v, w, i, j, h, dt
        )
        for q in range(N_HIST):
            hist[q, k, i] = h[q]
        fix += fx
        fiy += fy
        fiz += fz
        tix += rx - ri * cx
        tiy += ry - ri * cy
        tiz += rz - ri * cz
        cuda.atomic.add(f, (j, 0), -fx)
        cuda.atomic.add(f, (j, 1), -fy)
        cuda.atomic.add(f, (j, 2), -fz)
        cuda.atomic.add(tq, (j, 0), -(rj * cx + rx))
        cuda.atomic.add(tq, (j, 1), -(rj * cy + ry))
        cuda.atomic.add(tq, (j, 2), -(rj * cz + rz))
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


def _no_separation(c0, c1, r_eff):
    """δ_sep of a normal model without a beyond-contact range: 0 (m)."""
    return 0.0


_SPECIALISED: dict = {}


def _device(fn, **replace):
    return retarget(fn, cuda.jit(device=True), **replace)


def _kernel(fn, **replace):
    return retarget(fn, cuda.jit(cache=False), **replace)


def specialise(choice) -> SimpleNamespace:
    """The GPU kernels for the composed model ``choice`` (a
    :class:`~hopperflow.model.contact.model.ModelChoice`): a namespace with ``k_pair_forces``,
    ``k_pair_forces_half`` and ``k_finish`` (what :func:`.kernels.pair_forces` and
    :func:`.kernels.finish` launch for a simulation with ``model_kernels``) and the device
    functions they are built from. Built on first use and memoised per choice of sub-models
    (in memory only: not cached on disk)."""
    from ...model.contact.model import compile_model

    key = choice.key()
    if key not in _SPECIALISED:
        sep = choice.submodels()["normal"].separation or _no_separation
        cm = compile_model(choice, "cuda")
        sep_d = cuda.jit(device=True)(sep)
        # the native composed wall forces and end of a step, compiled for the device from
        # their source (one source, two targets)
        wall_forces = _device(
            NKM._wall_forces, wall_gap=GK.wall_gap, _wall_r_eff=GK._wall_r_eff, contact_model=cm, separation=sep_d
        )
        finish_particle = _device(
            NK._finish_particle, _wall_forces=wall_forces, _half_kick=GK._half_kick, _drift=GK._drift
        )
        mask = choice.flip_mask()
        # the pair under the composed model: the native source, on the device
        pair = _device(NKM._composed_contact, contact_model=cm, pair_kinematics=pair_kinematics)
        g = dict(_composed_contact=pair, separation=sep_d, FLIP_MASK=mask)
        _SPECIALISED[key] = SimpleNamespace(
            contact_model=cm,
            separation=sep_d,
            _wall_forces=wall_forces,
            _finish_particle=finish_particle,
            k_pair_forces=_kernel(k_pair_forces, **g),
            k_pair_forces_half=_kernel(k_pair_forces_half, **g),
            k_finish=_kernel(GK.k_finish, _finish_particle=finish_particle),
            # the preset transfers with this model's flip mask
            k_transfer_full=_kernel(GK.k_transfer_full, FLIP_MASK=mask),
            k_transfer_half=_kernel(GK.k_transfer_half, FLIP_MASK=mask),
        )
    return _SPECIALISED[key]
