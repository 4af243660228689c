"""Why the native pair kernel is where it is: a study of the particle–particle force loop.

Not part of the package or the tests; run it to reproduce the figures in docs/benchmarks.md
("The pair kernel, examined"). On the 24 000-sphere bench bed (benchmarks/bench_native.py) it
times, as the best of 7 × 20 calls (the VM's speed drifts; the minimum is the stable figure):

  1. the engine's pair kernel (kernels.compute_pair_forces), in ns per touching contact;
  2. the contact arithmetic alone on contiguous per-contact data (SoA block of 128 contacts),
     once as LLVM vectorises it (AVX2, law id a compile-time constant) and once scalar
     (the same loop over a 2-D block, which LLVM does not vectorise);
  3. the engine's loop with the contact law replaced by a bare normal spring (same list walk,
     gathers, history traffic and force scatter): the cost of everything but the law;
  4. a blocked kernel built on (2): compact the touching list entries, gather them into the
     block, run the vectorised law, scatter forces and histories back. It must, and does, give
     the engine's forces and histories to round-off; the question is whether it is faster;
  5. the law read straight through the neighbour indices (one loop over the touching contacts,
     inside prange): does LLVM vectorise it (gather instructions in the assembly)?
  6. how two threads scale: a latency-bound floating-point chain, and each chunk of the pair
     kernel alone on one thread (is the split balanced?);
  7. the other parts of a step (force completion, walls, the half kicks and the drift in one
     sweep, a list rebuild)
     and from them the ceiling of this design: steps/s if the contact law cost nothing.

    python benchmarks/pair_kernel_study.py            # 1 and 2 threads
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numba
import numpy as np
from numba import njit, prange

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_native  # noqa: E402  (the same bed)

from hopperflow.engines.native import kernels as K  # noqa: E402
from hopperflow.engines.native.simulation import Simulation  # noqa: E402
from hopperflow.io.particles import load_bed  # noqa: E402
from hopperflow.model.contact.laws import LAW_HERTZ_HISTORY, LAW_HERTZ_MINDLIN, contact_force  # noqa: E402
from hopperflow.model.scenario import load_scenario  # noqa: E402

# ---------------------------------------------------------------- the blocked prototype
BLOCK = 128  # contacts per block: 26 fields × 128 × 8 B = 26 KiB, inside L1 (48 KiB)
_DX, _DY, _DZ, _RI, _RJ, _MI, _MJ, _WX, _WY, _WZ, _VX, _VY, _VZ, _S0, _S1, _S2 = range(16)
_FX, _FY, _FZ, _CX, _CY, _CZ, _N0, _N1, _N2, _OV = range(16, 26)
NFIELD = 26


@njit(cache=False, inline="always", fastmath=True, error_model="numpy")
def _block_body(law, nt, b, pp, dt):
    p1 = pp[1]
    p2 = pp[2]
    p3 = pp[3]
    p4 = pp[4]
    p5 = pp[5]
    p6 = pp[6]
    mu = pp[7]
    for q in range(nt):
        dx = b[_DX * BLOCK + q]
        dy = b[_DY * BLOCK + q]
        dz = b[_DZ * BLOCK + q]
        ri = b[_RI * BLOCK + q]
        rj = b[_RJ * BLOCK + q]
        mi = b[_MI * BLOCK + q]
        mj = b[_MJ * BLOCK + q]
        wx = b[_WX * BLOCK + q]
        wy = b[_WY * BLOCK + q]
        wz = b[_WZ * BLOCK + q]
        rs = ri + rj
        dist = math.sqrt(dx * dx + dy * dy + dz * dz)
        inv = 1.0 / dist
        nx = dx * inv
        ny = dy * inv
        nz = dz * inv
        delta = rs - dist
        r_eff = ri * rj / rs
        m_eff = mi * mj / (mi + mj)
        vx = b[_VX * BLOCK + q] + (ny * wz - nz * wy)
        vy = b[_VY * BLOCK + q] + (nz * wx - nx * wz)
        vz = b[_VZ * BLOCK + q] + (nx * wy - ny * wx)
        fx, fy, fz, ftx, fty, ftz, sx, sy, sz, fn = contact_force(
            law,
            p1,
            p2,
            p3,
            p4,
            p5,
            p6,
            mu,
            nx,
            ny,
            nz,
            delta,
            r_eff,
            m_eff,
            vx,
            vy,
            vz,
            b[_S0 * BLOCK + q],
            b[_S1 * BLOCK + q],
            b[_S2 * BLOCK + q],
            dt,
        )
        b[_FX * BLOCK + q] = fx
        b[_FY * BLOCK + q] = fy
        b[_FZ * BLOCK + q] = fz
        b[_CX * BLOCK + q] = ny * ftz - nz * fty
        b[_CY * BLOCK + q] = nz * ftx - nx * ftz
        b[_CZ * BLOCK + q] = nx * fty - ny * ftx
        b[_N0 * BLOCK + q] = sx
        b[_N1 * BLOCK + q] = sy
        b[_N2 * BLOCK + q] = sz
        b[_OV * BLOCK + q] = delta / (2.0 * min(ri, rj))


@njit(cache=False, fastmath=True, error_model="numpy")
def _block_hertz_history(nt, b, pp, dt):
    _block_body(LAW_HERTZ_HISTORY, nt, b, pp, dt)


@njit(cache=False, fastmath=True, error_model="numpy")
def _block_hertz_mindlin(nt, b, pp, dt):
    _block_body(LAW_HERTZ_MINDLIN, nt, b, pp, dt)


@njit(cache=False, inline="always", fastmath=True, error_model="numpy")
def _flush(c, nseg, seg_i, seg_end, kq, jq, b, x, v, w, rad, mass, hist, fbuf, tbuf, pp, dt):
    q0 = 0
    for r in range(nseg):
        i = np.uint64(seg_i[r])
        q1 = seg_end[r]
        xi = x[i, 0]
        yi = x[i, 1]
        zi = x[i, 2]
        vxi = v[i, 0]
        vyi = v[i, 1]
        vzi = v[i, 2]
        ri = rad[i]
        mi = mass[i]
        wxi = ri * w[i, 0]
        wyi = ri * w[i, 1]
        wzi = ri * w[i, 2]
        for q in range(q0, q1):
            k = np.uint64(kq[q])
            j = np.uint64(jq[q])
            rj = rad[j]
            b[_DX * BLOCK + q] = xi - x[j, 0]
            b[_DY * BLOCK + q] = yi - x[j, 1]
            b[_DZ * BLOCK + q] = zi - x[j, 2]
            b[_RI * BLOCK + q] = ri
            b[_RJ * BLOCK + q] = rj
            b[_MI * BLOCK + q] = mi
            b[_MJ * BLOCK + q] = mass[j]
            b[_WX * BLOCK + q] = wxi + rj * w[j, 0]
            b[_WY * BLOCK + q] = wyi + rj * w[j, 1]
            b[_WZ * BLOCK + q] = wzi + rj * w[j, 2]
            b[_VX * BLOCK + q] = vxi - v[j, 0]
            b[_VY * BLOCK + q] = vyi - v[j, 1]
            b[_VZ * BLOCK + q] = vzi - v[j, 2]
            b[_S0 * BLOCK + q] = hist[k, 0]
            b[_S1 * BLOCK + q] = hist[k, 1]
            b[_S2 * BLOCK + q] = hist[k, 2]
        q0 = q1
    nt = q0
    if int(pp[0]) == LAW_HERTZ_HISTORY:
        _block_hertz_history(nt, b, pp, dt)
    else:
        _block_hertz_mindlin(nt, b, pp, dt)
    omax = 0.0
    q0 = 0
    for r in range(nseg):
        i = np.uint64(seg_i[r])
        q1 = seg_end[r]
        ri = rad[i]
        fix = 0.0
        fiy = 0.0
        fiz = 0.0
        cix = 0.0
        ciy = 0.0
        ciz = 0.0
        for q in range(q0, q1):
            k = np.uint64(kq[q])
            j = np.uint64(jq[q])
            hist[k, 0] = b[_N0 * BLOCK + q]
            hist[k, 1] = b[_N1 * BLOCK + q]
            hist[k, 2] = b[_N2 * BLOCK + q]
            fx = b[_FX * BLOCK + q]
            fy = b[_FY * BLOCK + q]
            fz = b[_FZ * BLOCK + q]
            cx = b[_CX * BLOCK + q]
            cy = b[_CY * BLOCK + q]
            cz = b[_CZ * BLOCK + q]
            rj = b[_RJ * BLOCK + q]
            fix += fx
            fiy += fy
            fiz += fz
            cix += cx
            ciy += cy
            ciz += cz
            fbuf[c, j, 0] -= fx
            fbuf[c, j, 1] -= fy
            fbuf[c, j, 2] -= fz
            tbuf[c, j, 0] -= rj * cx
            tbuf[c, j, 1] -= rj * cy
            tbuf[c, j, 2] -= rj * cz
            omax = max(omax, b[_OV * BLOCK + q])
        fbuf[c, i, 0] += fix
        fbuf[c, i, 1] += fiy
        fbuf[c, i, 2] += fiz
        tbuf[c, i, 0] -= ri * cix
        tbuf[c, i, 1] -= ri * ciy
        tbuf[c, i, 2] -= ri * ciz
        q0 = q1
    return omax


@njit(parallel=True, cache=False, fastmath=True, error_model="numpy")
def compute_pair_forces_blocked(
    x, v, w, rad, mass, off, nbr, hist, touch, chunks, fbuf, tbuf, pp, dt, ovl, blk, kqa, jqa, segia, segea
):
    nchunk = chunks.shape[0] - 1
    for c0 in prange(nchunk):
        c = np.uint64(c0)
        b = blk[c]
        kq = kqa[c]
        jq = jqa[c]
        seg_i = segia[c]
        seg_end = segea[c]
        omax = 0.0
        nt = 0
        nseg = 0
        for i in range(np.uint64(chunks[c]), np.uint64(chunks[c + 1])):
            xi = x[i, 0]
            yi = x[i, 1]
            zi = x[i, 2]
            ri = rad[i]
            for k in range(np.uint64(off[i]), np.uint64(off[i + 1])):
                j = np.uint64(nbr[k])
                dx = xi - x[j, 0]
                dy = yi - x[j, 1]
                dz = zi - x[j, 2]
                rs = ri + rad[j]
                t = dx * dx + dy * dy + dz * dz < rs * rs
                if touch[k] > t:  # the contact just ended: so does its history
                    hist[k, 0] = 0.0
                    hist[k, 1] = 0.0
                    hist[k, 2] = 0.0
                touch[k] = t
                kq[nt] = k
                jq[nt] = j
                nt += t
                if nt == BLOCK:
                    seg_i[nseg] = i
                    seg_end[nseg] = nt
                    omax = max(
                        omax,
                        _flush(c, nseg + 1, seg_i, seg_end, kq, jq, b, x, v, w, rad, mass, hist, fbuf, tbuf, pp, dt),
                    )
                    nt = 0
                    nseg = 0
            seg_i[nseg] = i
            seg_end[nseg] = nt
            nseg += (nseg == 0 and nt > 0) or (nseg > 0 and nt > seg_end[nseg - 1])
        if nt > 0:
            omax = max(omax, _flush(c, nseg, seg_i, seg_end, kq, jq, b, x, v, w, rad, mass, hist, fbuf, tbuf, pp, dt))
        ovl[c] = max(ovl[c], omax)


@njit(parallel=True, fastmath=True, error_model="numpy")
def skeleton_pair_forces(x, v, w, f, tq, rad, mass, off, nbr, hist, chunks, fbuf, tbuf, spill_hi, pp, dt, ovl):
    """kernels.compute_pair_forces with the law replaced by F = k_n δ n (no tangential part): the
    same list walk, gathers of x, v, ω, r, m of j, history read/write and force/torque scatter."""
    nchunk = chunks.shape[0] - 1
    kn = pp[1]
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
            fix = 0.0
            fiy = 0.0
            fiz = 0.0
            for k in range(np.uint64(off[i]), np.uint64(off[i + 1])):
                j = np.uint64(nbr[k])
                dx = xi - x[j, 0]
                dy = yi - x[j, 1]
                dz = zi - x[j, 2]
                rj = rad[j]
                rs = ri + rj
                d2 = dx * dx + dy * dy + dz * dz
                if d2 >= rs * rs:
                    hist[k, 0] = 0.0
                    hist[k, 1] = 0.0
                    hist[k, 2] = 0.0
                    continue
                dist = math.sqrt(d2)
                delta = rs - dist
                g = kn * delta / dist + 0.0 * (
                    v[j, 0]
                    + v[j, 1]
                    + v[j, 2]
                    + w[j, 0]
                    + w[j, 1]
                    + w[j, 2]
                    + mass[j]
                    + hist[k, 0]
                    + hist[k, 1]
                    + hist[k, 2]
                )
                hist[k, 0] = g * dt
                hist[k, 1] = g * dt
                hist[k, 2] = g * dt
                fix += g * dx
                fiy += g * dy
                fiz += g * dz
                if j < hi:
                    f[j, 0] -= g * dx
                    f[j, 1] -= g * dy
                    f[j, 2] -= g * dz
                    tq[j, 0] -= rj * g
                    tq[j, 1] -= rj * g
                    tq[j, 2] -= rj * g
                else:
                    fbuf[c, j, 0] -= g * dx
                    fbuf[c, j, 1] -= g * dy
                    fbuf[c, j, 2] -= g * dz
                    tbuf[c, j, 0] -= rj * g
                    tbuf[c, j, 1] -= rj * g
                    tbuf[c, j, 2] -= rj * g
                    top = max(top, j + np.uint64(1))
                omax = max(omax, delta / (2.0 * min(ri, rj)))
            f[i, 0] += fix
            f[i, 1] += fiy
            f[i, 2] += fiz
            tq[i, 0] += ri * fix
            tq[i, 1] += ri * fiy
            tq[i, 2] += ri * fiz
        spill_hi[c] = top
        ovl[c] = max(ovl[c], omax)


@njit(parallel=True, fastmath=True, error_model="numpy")
def fused_gather_law(nch, iq, jq, kq, x, v, w, rad, mass, hist, out, pp, dt):
    """The law applied to the touching contacts (iq, jq, kq), reading x, v, ω, r, m and the
    history straight through the indices; the outputs go to out[field, q] (no scatter)."""
    p1 = pp[1]
    p2 = pp[2]
    p3 = pp[3]
    p4 = pp[4]
    p5 = pp[5]
    p6 = pp[6]
    mu = pp[7]
    nt = iq.shape[0]
    per = (nt + nch - 1) // nch
    for c in prange(nch):
        for q in range(c * per, min(nt, c * per + per)):
            i = np.uint64(iq[q])
            j = np.uint64(jq[q])
            k = np.uint64(kq[q])
            dx = x[i, 0] - x[j, 0]
            dy = x[i, 1] - x[j, 1]
            dz = x[i, 2] - x[j, 2]
            ri = rad[i]
            rj = rad[j]
            mi = mass[i]
            mj = mass[j]
            rs = ri + rj
            dist = math.sqrt(dx * dx + dy * dy + dz * dz)
            inv = 1.0 / dist
            nx = dx * inv
            ny = dy * inv
            nz = dz * inv
            delta = rs - dist
            r_eff = ri * rj / rs
            m_eff = mi * mj / (mi + mj)
            wx = ri * w[i, 0] + rj * w[j, 0]
            wy = ri * w[i, 1] + rj * w[j, 1]
            wz = ri * w[i, 2] + rj * w[j, 2]
            vx = v[i, 0] - v[j, 0] + (ny * wz - nz * wy)
            vy = v[i, 1] - v[j, 1] + (nz * wx - nx * wz)
            vz = v[i, 2] - v[j, 2] + (nx * wy - ny * wx)
            fx, fy, fz, ftx, fty, ftz, sx, sy, sz, fn = contact_force(
                LAW_HERTZ_HISTORY,
                p1,
                p2,
                p3,
                p4,
                p5,
                p6,
                mu,
                nx,
                ny,
                nz,
                delta,
                r_eff,
                m_eff,
                vx,
                vy,
                vz,
                hist[k, 0],
                hist[k, 1],
                hist[k, 2],
                dt,
            )
            out[0, q] = fx
            out[1, q] = fy
            out[2, q] = fz
            out[3, q] = ny * ftz - nz * fty
            out[4, q] = nz * ftx - nx * ftz
            out[5, q] = nx * fty - ny * ftx
            out[6, q] = sx
            out[7, q] = sy
            out[8, q] = sz


@njit(parallel=True)
def latency_chain(n, out):
    """Two independent chains of dependent square roots: pure latency, no memory."""
    for c in prange(2):
        s = 0.0
        for k in range(n):
            s = math.sqrt(s + k * 1e-9 + 1.0)
        out[c] = s


@njit(fastmath=True, error_model="numpy")
def _block_scalar(nt, b2, pp, dt):
    """The arithmetic of _block_body over a 2-D block b2[field, q] (LLVM does not vectorise it)."""
    p1 = pp[1]
    p2 = pp[2]
    p3 = pp[3]
    p4 = pp[4]
    p5 = pp[5]
    p6 = pp[6]
    mu = pp[7]
    for q in range(nt):
        dx = b2[_DX, q]
        dy = b2[_DY, q]
        dz = b2[_DZ, q]
        ri = b2[_RI, q]
        rj = b2[_RJ, q]
        mi = b2[_MI, q]
        mj = b2[_MJ, q]
        wx = b2[_WX, q]
        wy = b2[_WY, q]
        wz = b2[_WZ, q]
        rs = ri + rj
        dist = math.sqrt(dx * dx + dy * dy + dz * dz)
        inv = 1.0 / dist
        nx = dx * inv
        ny = dy * inv
        nz = dz * inv
        delta = rs - dist
        r_eff = ri * rj / rs
        m_eff = mi * mj / (mi + mj)
        vx = b2[_VX, q] + (ny * wz - nz * wy)
        vy = b2[_VY, q] + (nz * wx - nx * wz)
        vz = b2[_VZ, q] + (nx * wy - ny * wx)
        fx, fy, fz, ftx, fty, ftz, sx, sy, sz, fn = contact_force(
            LAW_HERTZ_HISTORY,
            p1,
            p2,
            p3,
            p4,
            p5,
            p6,
            mu,
            nx,
            ny,
            nz,
            delta,
            r_eff,
            m_eff,
            vx,
            vy,
            vz,
            b2[_S0, q],
            b2[_S1, q],
            b2[_S2, q],
            dt,
        )
        b2[_FX, q] = fx
        b2[_FY, q] = fy
        b2[_FZ, q] = fz
        b2[_CX, q] = ny * ftz - nz * fty
        b2[_CY, q] = nz * ftx - nx * ftz
        b2[_CZ, q] = nx * fty - ny * ftx
        b2[_N0, q] = sx
        b2[_N1, q] = sy
        b2[_N2, q] = sz
        b2[_OV, q] = delta / (2.0 * min(ri, rj))


def best_ms(fn, reps: int = 20, rounds: int = 7) -> float:
    fn()
    best = math.inf
    for _ in range(rounds):
        t = time.perf_counter()
        for _ in range(reps):
            fn()
        best = min(best, (time.perf_counter() - t) / reps * 1e3)
    return best


def main() -> None:
    s = load_scenario("paper-mini", bench_native.BED_OVERRIDES)
    sim = Simulation(s)
    sim.add_particles(load_bed(bench_native.make_bed()))
    sim.wallset.set_cap(False)
    sim.full_rebuild()
    sim.advance(300)  # a discharging state
    sim.full_rebuild()
    ii = np.repeat(np.arange(sim.n), np.diff(sim.off))
    jj = sim.nbr[: len(ii)]
    touching = int(np.sum(np.linalg.norm(sim.x[ii] - sim.x[jj], axis=1) < sim.rad[ii] + sim.rad[jj]))
    print(f"N = {sim.n}, list entries = {len(ii)}, touching = {touching}")

    nch = sim.nchunk
    blk = np.zeros((nch, NFIELD * BLOCK))
    kq = np.zeros((nch, BLOCK), np.int64)
    jq = np.zeros_like(kq)
    si = np.zeros_like(kq)
    se = np.zeros((nch, BLOCK + 1), np.int64)
    touch = np.ones(len(sim.nbr), np.uint8)

    fe, te, spill = np.zeros_like(sim.f), np.zeros_like(sim.tq), np.zeros(nch, np.int64)

    def engine(h, fb, tb, ov):
        """The engine's pair forces: in place in fe, te, plus the spilled reactions in fb, tb."""
        K.compute_pair_forces(
            sim.x,
            sim.v,
            sim.w,
            fe,
            te,
            sim.rad,
            sim.mass,
            sim.off,
            sim.nbr,
            h,
            sim.chunks,
            fb,
            tb,
            spill,
            sim.pp,
            sim.dt,
            ov,
        )

    def blocked(h, fb, tb, ov, tch=touch):
        compute_pair_forces_blocked(
            sim.x,
            sim.v,
            sim.w,
            sim.rad,
            sim.mass,
            sim.off,
            sim.nbr,
            h,
            tch,
            sim.chunks,
            fb,
            tb,
            sim.pp,
            sim.dt,
            ov,
            blk,
            kq,
            jq,
            si,
            se,
        )

    # same forces and histories from one call on the same state
    outs = []
    for fn, in_place in ((engine, True), (lambda *a: blocked(*a, tch=touch.copy()), False)):
        h, fb, tb, ov = sim.hist.copy(), np.zeros_like(sim.fbuf), np.zeros_like(sim.tbuf), np.zeros(nch)
        fn(h, fb, tb, ov)
        outs.append((h, fb.sum(0) + (fe if in_place else 0.0), tb.sum(0) + (te if in_place else 0.0)))
    err = max(float(np.abs(a - b).max() / np.abs(b).max()) for a, b in zip(*outs))
    print(f"blocked vs engine: largest relative difference {err:.1e}")

    rng = np.random.default_rng(1)
    b1 = 0.5 + 0.1 * rng.random(NFIELD * BLOCK)
    b1[: 3 * BLOCK] *= 0.1  # centre distances below r_i + r_j: every slot in contact
    b2 = b1.reshape(NFIELD, BLOCK).copy()
    vec = best_ms(lambda: _block_hertz_history(BLOCK, b1, sim.pp, sim.dt), reps=2000) * 1e6 / BLOCK
    sca = best_ms(lambda: _block_scalar(BLOCK, b2, sim.pp, sim.dt), reps=2000) * 1e6 / BLOCK
    print(f"contact arithmetic alone, 1 thread: vectorised {vec:.1f} ns/contact, scalar {sca:.1f} ns/contact")

    touch_k = np.nonzero(np.linalg.norm(sim.x[ii] - sim.x[jj], axis=1) < sim.rad[ii] + sim.rad[jj])[0]
    iq, jq_all = ii[touch_k].astype(np.int64), jj[touch_k].astype(np.int64)
    out = np.zeros((9, len(touch_k)))
    fused_gather_law(
        nch, iq, jq_all, touch_k, sim.x, sim.v, sim.w, sim.rad, sim.mass, sim.hist.copy(), out, sim.pp, sim.dt
    )
    asm = "\n".join(fused_gather_law.inspect_asm().values())
    fused_ms = best_ms(
        lambda: fused_gather_law(
            nch, iq, jq_all, touch_k, sim.x, sim.v, sim.w, sim.rad, sim.mass, sim.hist.copy(), out, sim.pp, sim.dt
        )
    )
    print(
        f"law read through the indices (no scatter), {nch} thread(s): {fused_ms * 1e6 / touching:.1f} ns/contact;"
        f" assembly: {asm.count('vgather')} gathers, {asm.count('vsqrtpd')} packed / "
        f"{asm.count('vsqrtsd')} scalar square roots"
    )

    chain = np.zeros(2)
    lat = {}
    for th in (1, 2):
        if th <= numba.config.NUMBA_NUM_THREADS:
            numba.set_num_threads(th)
            lat[th] = best_ms(lambda: latency_chain(2_000_000, chain), reps=2, rounds=5)
    if 2 in lat:
        print(f"latency-bound chain: 2 threads {lat[1] / lat[2]:.2f}x faster than 1")

    h, fb, tb, ov = sim.hist.copy(), np.zeros_like(sim.fbuf), np.zeros_like(sim.tbuf), np.zeros(nch)
    f, tq, v, w = sim.f.copy(), sim.tq.copy(), sim.v.copy(), sim.w.copy()
    x, x0, whist, wovl = sim.x.copy(), sim.x0.copy(), sim.whist.copy(), sim.wovl.copy()
    xr, alive, wmask = sim.x.copy(), sim.alive.copy(), sim.wmask.copy()

    def finish():
        K.finish_forces(
            x,
            v,
            w,
            f,
            tq,
            sim.rad,
            sim.mass,
            sim.inv_inertia,
            sim.alive,
            sim.walls,
            sim.wmask,
            whist,
            fb,
            tb,
            spill,
            sim.chunks,
            sim.pw,
            sim.gvec,
            sim.dt,
            wovl,
            True,
            x0,
            0.5 * sim.skin,
        )

    ident = np.arange(sim.n, dtype=np.int64)

    def rebuild():
        K.rebuild(
            xr,
            sim.rad,
            alive,
            x0,
            sim.off,
            sim.nbr,
            sim.hist,
            wmask,
            whist,
            sim.walls,
            sim.skin,
            sim.box_lo,
            sim.box_hi,
            sim.inv_cell,
            sim.dims,
            nch,
            ident,
        )

    steps_per_rebuild = 2000 / 74  # bench_native.py: 74 rebuilds in the first 2000 steps
    for th in (1, 2):
        if th > numba.config.NUMBA_NUM_THREADS:
            continue
        numba.set_num_threads(th)
        # every timed call starts from the same histories (else repeated calls on frozen positions
        # pile up slip and every contact ends up sliding); the copy's own time is subtracted
        h0 = sim.hist.copy()
        cp = best_ms(lambda: np.copyto(h, h0))
        e = best_ms(lambda: (np.copyto(h, h0), engine(h, fb, tb, ov))) - cp
        sk = (
            best_ms(
                lambda: (
                    np.copyto(h, h0),
                    skeleton_pair_forces(
                        sim.x,
                        sim.v,
                        sim.w,
                        fe,
                        te,
                        sim.rad,
                        sim.mass,
                        sim.off,
                        sim.nbr,
                        h,
                        sim.chunks,
                        fb,
                        tb,
                        spill,
                        sim.pp,
                        sim.dt,
                        ov,
                    ),
                )
            )
            - cp
        )
        b = best_ms(lambda: (np.copyto(h, h0), touch.fill(1), blocked(h, fb, tb, ov))) - cp
        fi, rb = best_ms(finish), best_ms(rebuild, reps=5)
        if th == 1:
            alone = []
            for c in range(nch):
                one = np.array([sim.chunks[c], sim.chunks[c + 1]], np.int64)
                alone.append(
                    best_ms(
                        lambda: (
                            np.copyto(h, h0),
                            K.compute_pair_forces(
                                sim.x,
                                sim.v,
                                sim.w,
                                fe,
                                te,
                                sim.rad,
                                sim.mass,
                                sim.off,
                                sim.nbr,
                                h,
                                one,
                                fb[:1],
                                tb[:1],
                                spill[:1],
                                sim.pp,
                                sim.dt,
                                ov[:1],
                            ),
                        )
                    )
                    - cp
                )
            print("    each chunk of the pair kernel alone: " + ", ".join(f"{t:.3f} ms" for t in alone))
        other = fi + rb / steps_per_rebuild
        print(
            f"{th} thread(s): engine pair kernel {e:.3f} ms ({e * 1e6 / touching:.0f} ns/touching contact); "
            f"law-free skeleton {sk:.3f} ms ({sk * 1e6 / touching:.0f} ns); "
            f"blocked prototype {b:.3f} ms ({b * 1e6 / touching:.0f} ns)"
        )
        print(
            f"    rest of a step: walls + half kicks + drift {fi:.3f} ms + rebuild {rb:.2f} ms / "
            f"{steps_per_rebuild:.0f} steps = {other:.3f} ms"
        )
        print(
            f"    best-case step {e + other:.3f} ms = {sim.n / (e + other) * 1e3:.3g} particle-steps/s; "
            f"ceiling with a free contact law {sim.n / (sk + other) * 1e3:.3g} particle-steps/s"
        )


if __name__ == "__main__":
    main()
