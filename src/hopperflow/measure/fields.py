"""Coarse-grained continuum fields on an axisymmetric (r, z) grid (docs/fields.md).

The coarse-graining (CG) of Goldhirsch (2010) and Weinhart et al. (2012, 2016), as MercuryDPM's
CG module splits it — a *kernel* ψ of width w, a *grid*, and the *fields* — written anew for an
axisymmetric vessel. Every quantity is a sum of point sources y_s with a value q_s,

    Q(x) = Σ_s q_s ψ(x − y_s),        ∫ ψ dV = 1  (m⁻³),

and the axisymmetric field at (r, z) is its azimuthal mean (1/2π)∮ Q(r, θ, z) dθ. Because ψ
depends only on the distance, the mean of a source at (r_s, θ_s, z_s) depends on the relative
angle φ = θ − θ_s through cos φ alone; with the moments

    ψ̄_n(r, z) = (1/2π) ∫ ψ(√(r² + r_s² − 2 r r_s cos φ + (z − z_s)²)) cos(nφ) dφ,   n = 0, 1, 2

a scalar contributes q ψ̄₀; a vector with components (q_r, q_θ, q_z) in the source's own
cylindrical frame contributes (q_r ψ̄₁, q_θ ψ̄₁, q_z ψ̄₀); a tensor T contributes
T_rr = ½(T'_rr + T'_θθ) ψ̄₀ + ½(T'_rr − T'_θθ) ψ̄₂, T_θθ = ½(T'_rr + T'_θθ) ψ̄₀ − ½(T'_rr − T'_θθ) ψ̄₂,
T_zz = T'_zz ψ̄₀, T_rz = T'_rz ψ̄₁, T_zr = T'_zr ψ̄₁ (the sin φ moments vanish: ψ is even in φ).
The φ integral is done by Gauss–Legendre quadrature over the part of the circle inside the
kernel's support, so the azimuthal mean is exact up to that quadrature.

Fields (Weinhart et al. 2012, eqs. 7–30), SI:

  ρ      = Σ_i m_i ψ(x − x_i)                                 density (kg/m³)
  φ      = Σ_i (π d_i³/6) ψ(x − x_i)                          solid fraction (1)
  V      = Σ_i m_i v_i ψ / ρ                                  mass-weighted velocity (m/s)
  σ^k    = −(Σ_i m_i v_i ⊗ v_i ψ − ρ V ⊗ V)                   kinetic stress (Pa)
  σ^c    = −Σ_(i<j) f_ij ⊗ b_ij ∫₀¹ ψ(x − x_i + s b_ij) ds     contact stress (Pa),
           − Σ_(i,walls) f_iw ⊗ b_iw ∫₀¹ ψ(x − x_i + s b_iw) ds   walls as boundary contributions
  T      = −tr σ^k / (3 ρ)  = ⟨|v'|²⟩/3                        granular temperature (m²/s²)

with f_ij the force on i from j, b_ij = x_i − x_j (pairs) and b_iw = x_i − c (c the wall contact
point). σ is in the continuum (tension positive) convention: a compressed bed has σ_zz < 0 and
pressure p = −tr σ / 3 > 0. The reported σ_rz is the symmetric part ½(T_rz + T_zr). Over a time
window the sums are averaged sample by sample and V = ⟨Σ m v ψ⟩/⟨ρ⟩ (mass-weighted).

Kernels (``kernel``): ``"gauss"``, ψ = (e^{−Δz²/2w²} − E)(e^{−|Δx_⊥|²/2w²} − E) / (Z₁ Z₂ w³) for
|Δz| < 3w and an in-plane distance |Δx_⊥| < 3w, E = e^{−9/2}: a Gaussian of standard deviation w
shifted to vanish continuously at its cylindrical support, with Z₁ = √(2π) erf(3/√2) − 6E and
Z₂ = π (2(1 − E) − 9E) so that it integrates to 1; it factorises into a z factor and an in-plane
factor, so a source costs one φ quadrature per grid column instead of one per node; ``"lucy"``, ψ = 105/(16π c³) (1 + 3r/c)(1 − r/c)³ for r < c, with the cut-off c = w
(Lucy 1977; MercuryDPM's Lucy takes its width as the cut-off). The default width is one mean
particle diameter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from ..model import jitcache  # noqa: F401  (before any cache=True kernel: the cache notices inlined sources)

KERNELS = {"gauss": 0, "lucy": 1}
_GAUSS_CUT = 3.0
# the Gaussian factorises into a z factor and an in-plane factor, each shifted to vanish at 3w
# (a continuous kernel on a cylindrical support): g(u) = exp(−u²/2w²) − E, E = exp(−9/2)
_GAUSS_E = math.exp(-0.5 * _GAUSS_CUT * _GAUSS_CUT)
# ∫ g(ζ) dζ = w Z1, ∫ g(ρ) 2πρ dρ = w² Z2 over |ζ|, ρ < 3w
_GAUSS_Z1 = math.sqrt(2.0 * math.pi) * math.erf(_GAUSS_CUT / math.sqrt(2.0)) - 2.0 * _GAUSS_CUT * _GAUSS_E
_GAUSS_Z2 = math.pi * (2.0 * (1.0 - _GAUSS_E) - _GAUSS_CUT * _GAUSS_CUT * _GAUSS_E)
from ..model.fieldspec import MAX_CELLS, cutoff, default_spacing  # noqa: E402,F401  (re-exported)

FIELD_NAMES = ("phi", "vr", "vz", "sigma_rr", "sigma_zz", "sigma_rz", "sigma_tt", "temperature")


def kernel_value(kernel: str, width: float, d_plane, dz=0.0) -> np.ndarray:
    """ψ (m⁻³) of the 3D kernel (module docstring) at an in-plane distance ``d_plane`` and a
    vertical offset ``dz`` (m), NumPy, for tests and plots."""
    d_plane = np.asarray(d_plane, float)
    dz = np.asarray(dz, float)
    if check_kernel(kernel) == "gauss":
        c = _GAUSS_CUT * width
        gz = np.exp(-0.5 * dz**2 / width**2) - _GAUSS_E
        gp = np.exp(-0.5 * d_plane**2 / width**2) - _GAUSS_E
        val = gz * gp / (_GAUSS_Z1 * _GAUSS_Z2 * width**3)
        return np.where((d_plane < c) & (np.abs(dz) < c), val, 0.0)
    return _psi_np(1, width, np.sqrt(d_plane**2 + dz**2))


def _psi_np(kid: int, w: float, d):
    q = d / w
    return np.where(q < 1.0, 105.0 / (16.0 * math.pi * w**3) * (1.0 + 3.0 * q) * (1.0 - q) ** 3, 0.0)


def check_kernel(kernel: str) -> str:
    if kernel not in KERNELS:
        raise ValueError(f"fields kernel = {kernel!r}: expected one of {', '.join(map(repr, KERNELS))}")
    return kernel


@njit(cache=True, inline="always", error_model="numpy", fastmath=True)
def _psi(kid, w, d2):
    if kid == 0:
        c = 3.0 * w
        if d2 >= c * c:
            return 0.0
        return math.exp(-0.5 * d2 / (w * w))
    q2 = d2 / (w * w)
    if q2 >= 1.0:
        return 0.0
    q = math.sqrt(q2)
    m = 1.0 - q
    return (1.0 + 3.0 * q) * m * m * m


# Gauss–Legendre nodes on [0, 1] for the φ integral
_GL_X, _GL_W = np.polynomial.legendre.leggauss(10)
GL_T = 0.5 * (_GL_X + 1.0)
GL_W = 0.5 * _GL_W


@njit(cache=True, error_model="numpy", fastmath=True)
def _accumulate(pos, sc, vec, ten, r_nodes, z0, dz, nz, kid, w, norm, gl_t, gl_w, out_sc, out_vec, out_ten):
    """Add the ring means of point sources to the grid (module docstring).

    pos (S, 3) m; sc (S, A) scalars; vec (S, B, 3) Cartesian vectors; ten (S, C, 3, 3)
    Cartesian tensors; grid nodes r_nodes (Nr,) m and z0 + k dz, k < nz; out_sc (A, Nr, Nz),
    out_vec (B, 3, Nr, Nz) components (r, θ, z), out_ten (C, 5, Nr, Nz) components
    (rr, θθ, zz, rz, zr). ``norm`` the kernel's normalisation (m⁻³)."""
    c = 3.0 * w if kid == 0 else w
    c2 = c * c
    nr = r_nodes.shape[0]
    na = sc.shape[1]
    nb = vec.shape[1]
    nt = ten.shape[1]
    nq = gl_t.shape[0]
    dr_grid = r_nodes[1] - r_nodes[0] if nr > 1 else 1.0
    for s in range(pos.shape[0]):
        xs = pos[s, 0]
        ys = pos[s, 1]
        zs = pos[s, 2]
        rs = math.sqrt(xs * xs + ys * ys)
        if rs > 1e-300:
            ex = xs / rs
            ey = ys / rs
        else:
            ex = 1.0
            ey = 0.0
        # the source's values in its own cylindrical frame (e_r, e_θ, e_z)
        # e_r = (ex, ey, 0), e_θ = (−ey, ex, 0)
        k0 = int(math.ceil((zs - c - z0) / dz))
        k1 = int(math.floor((zs + c - z0) / dz))
        if k0 < 0:
            k0 = 0
        if k1 > nz - 1:
            k1 = nz - 1
        if k0 > k1:
            continue
        j0 = int(math.ceil((rs - c - r_nodes[0]) / dr_grid))
        j1 = int(math.floor((rs + c - r_nodes[0]) / dr_grid))
        if j0 < 0:
            j0 = 0
        if j1 > nr - 1:
            j1 = nr - 1
        if j0 > j1:
            continue
        # local-frame values
        vloc = np.empty((nb, 3))
        for b in range(nb):
            vx = vec[s, b, 0]
            vy = vec[s, b, 1]
            vloc[b, 0] = ex * vx + ey * vy
            vloc[b, 1] = -ey * vx + ex * vy
            vloc[b, 2] = vec[s, b, 2]
        tloc = np.empty((nt, 5))
        for t in range(nt):
            txx = ten[s, t, 0, 0]
            txy = ten[s, t, 0, 1]
            tyx = ten[s, t, 1, 0]
            tyy = ten[s, t, 1, 1]
            # T'_rr = e_r·T·e_r, T'_θθ = e_θ·T·e_θ
            trr = ex * ex * txx + ex * ey * (txy + tyx) + ey * ey * tyy
            ttt = ey * ey * txx - ex * ey * (txy + tyx) + ex * ex * tyy
            trz = ex * ten[s, t, 0, 2] + ey * ten[s, t, 1, 2]
            tzr = ex * ten[s, t, 2, 0] + ey * ten[s, t, 2, 1]
            tloc[t, 0] = 0.5 * (trr + ttt)
            tloc[t, 1] = 0.5 * (trr - ttt)
            tloc[t, 2] = ten[s, t, 2, 2]
            tloc[t, 3] = trz
            tloc[t, 4] = tzr
        for j in range(j0, j1 + 1):
            r = r_nodes[j]
            a = 2.0 * r * rs
            base_r = r * r + rs * rs
            for k in range(k0, k1 + 1):
                zz = z0 + k * dz - zs
                b2 = base_r + zz * zz  # distance² at φ = 0 is b2 − a
                if b2 - a >= c2:
                    continue
                # the part of the circle inside the support: cos φ > (b2 − c²)/a
                if a <= 0.0 or b2 + a < c2:
                    phimax = math.pi
                else:
                    cm = (b2 - c2) / a
                    if cm <= -1.0:
                        phimax = math.pi
                    else:
                        phimax = math.acos(min(cm, 1.0))
                m0 = 0.0
                m1 = 0.0
                m2 = 0.0
                for q in range(nq):
                    ph = phimax * gl_t[q]
                    cph = math.cos(ph)
                    val = _psi(kid, w, b2 - a * cph) * gl_w[q]
                    m0 += val
                    m1 += val * cph
                    m2 += val * (2.0 * cph * cph - 1.0)
                # (1/2π) ∫_{−φmax}^{φmax} = (φmax/π) ∫_0^1 ... dt
                f = norm * phimax / math.pi
                m0 *= f
                m1 *= f
                m2 *= f
                if m0 == 0.0:
                    continue
                for aa in range(na):
                    out_sc[aa, j, k] += sc[s, aa] * m0
                for b in range(nb):
                    out_vec[b, 0, j, k] += vloc[b, 0] * m1
                    out_vec[b, 1, j, k] += vloc[b, 1] * m1
                    out_vec[b, 2, j, k] += vloc[b, 2] * m0
                for t in range(nt):
                    out_ten[t, 0, j, k] += tloc[t, 0] * m0 + tloc[t, 1] * m2
                    out_ten[t, 1, j, k] += tloc[t, 0] * m0 - tloc[t, 1] * m2
                    out_ten[t, 2, j, k] += tloc[t, 2] * m0
                    out_ten[t, 3, j, k] += tloc[t, 3] * m1
                    out_ten[t, 4, j, k] += tloc[t, 4] * m1


@njit(cache=True, error_model="numpy", fastmath=True)
def _accumulate_gauss(pos, sc, vec, ten, r_nodes, z0, dz, nz, w, norm, gl_t, gl_w, out_sc, out_vec, out_ten, ecut):
    """:func:`_accumulate` for the factorised Gaussian: ψ̄_n(r, z) = N g(z − z_s) m_n(r), with
    g(ζ) = exp(−ζ²/2w²) − E (|ζ| < 3w) and m_n(r) = (1/2π) ∫ (exp(−ρ²(φ)/2w²) − E) cos(nφ) dφ
    over the part of the circle where the in-plane distance ρ(φ) < 3w; E = ``ecut``."""
    c = 3.0 * w
    c2 = c * c
    inv2w2 = 0.5 / (w * w)
    nr = r_nodes.shape[0]
    na = sc.shape[1]
    nb = vec.shape[1]
    nt = ten.shape[1]
    nq = gl_t.shape[0]
    dr_grid = r_nodes[1] - r_nodes[0] if nr > 1 else 1.0
    gz = np.empty(nz)
    mr = np.empty((nr, 3))
    for s in range(pos.shape[0]):
        xs = pos[s, 0]
        ys = pos[s, 1]
        zs = pos[s, 2]
        rs = math.sqrt(xs * xs + ys * ys)
        if rs > 1e-300:
            ex = xs / rs
            ey = ys / rs
        else:
            ex = 1.0
            ey = 0.0
        k0 = max(int(math.ceil((zs - c - z0) / dz)), 0)
        k1 = min(int(math.floor((zs + c - z0) / dz)), nz - 1)
        j0 = max(int(math.ceil((rs - c - r_nodes[0]) / dr_grid)), 0)
        j1 = min(int(math.floor((rs + c - r_nodes[0]) / dr_grid)), nr - 1)
        if k0 > k1 or j0 > j1:
            continue
        for k in range(k0, k1 + 1):
            zz = z0 + k * dz - zs
            gz[k] = math.exp(-zz * zz * inv2w2) - ecut if zz * zz < c2 else 0.0
        for j in range(j0, j1 + 1):
            r = r_nodes[j]
            a = 2.0 * r * rs
            b2 = r * r + rs * rs
            mr[j, 0] = 0.0
            mr[j, 1] = 0.0
            mr[j, 2] = 0.0
            if b2 - a >= c2:
                continue
            if a <= 0.0 or b2 + a < c2:
                phimax = math.pi
            else:
                cm = (b2 - c2) / a
                phimax = math.pi if cm <= -1.0 else math.acos(min(cm, 1.0))
            m0 = 0.0
            m1 = 0.0
            m2 = 0.0
            for q in range(nq):
                cph = math.cos(phimax * gl_t[q])
                val = (math.exp(-(b2 - a * cph) * inv2w2) - ecut) * gl_w[q]
                m0 += val
                m1 += val * cph
                m2 += val * (2.0 * cph * cph - 1.0)
            f = norm * phimax / math.pi
            mr[j, 0] = m0 * f
            mr[j, 1] = m1 * f
            mr[j, 2] = m2 * f
        vloc = np.empty((nb, 3))
        for b in range(nb):
            vx = vec[s, b, 0]
            vy = vec[s, b, 1]
            vloc[b, 0] = ex * vx + ey * vy
            vloc[b, 1] = -ey * vx + ex * vy
            vloc[b, 2] = vec[s, b, 2]
        tloc = np.empty((nt, 5))
        for t in range(nt):
            txx = ten[s, t, 0, 0]
            txy = ten[s, t, 0, 1]
            tyx = ten[s, t, 1, 0]
            tyy = ten[s, t, 1, 1]
            trr = ex * ex * txx + ex * ey * (txy + tyx) + ey * ey * tyy
            ttt = ey * ey * txx - ex * ey * (txy + tyx) + ex * ex * tyy
            tloc[t, 0] = 0.5 * (trr + ttt)
            tloc[t, 1] = 0.5 * (trr - ttt)
            tloc[t, 2] = ten[s, t, 2, 2]
            tloc[t, 3] = ex * ten[s, t, 0, 2] + ey * ten[s, t, 1, 2]
            tloc[t, 4] = ex * ten[s, t, 2, 0] + ey * ten[s, t, 2, 1]
        for j in range(j0, j1 + 1):
            m0 = mr[j, 0]
            if m0 == 0.0:
                continue
            m1 = mr[j, 1]
            m2 = mr[j, 2]
            for aa in range(na):
                q0 = sc[s, aa] * m0
                for k in range(k0, k1 + 1):
                    out_sc[aa, j, k] += q0 * gz[k]
            for b in range(nb):
                q0 = vloc[b, 0] * m1
                q1 = vloc[b, 1] * m1
                q2 = vloc[b, 2] * m0
                for k in range(k0, k1 + 1):
                    g = gz[k]
                    out_vec[b, 0, j, k] += q0 * g
                    out_vec[b, 1, j, k] += q1 * g
                    out_vec[b, 2, j, k] += q2 * g
            for t in range(nt):
                q0 = tloc[t, 0] * m0 + tloc[t, 1] * m2
                q1 = tloc[t, 0] * m0 - tloc[t, 1] * m2
                q2 = tloc[t, 2] * m0
                q3 = tloc[t, 3] * m1
                q4 = tloc[t, 4] * m1
                for k in range(k0, k1 + 1):
                    g = gz[k]
                    out_ten[t, 0, j, k] += q0 * g
                    out_ten[t, 1, j, k] += q1 * g
                    out_ten[t, 2, j, k] += q2 * g
                    out_ten[t, 3, j, k] += q3 * g
                    out_ten[t, 4, j, k] += q4 * g


# --------------------------------------------------------------------------- grid


@dataclass(frozen=True)
class Grid:
    """Nodes r_j = j Δr (j < nr, from the axis) and z_k = z0 + k Δz (k < nz), m."""

    dr: float
    nr: int
    z0: float
    dz: float
    nz: int

    @property
    def r(self) -> np.ndarray:
        return np.arange(self.nr) * self.dr

    @property
    def z(self) -> np.ndarray:
        return self.z0 + np.arange(self.nz) * self.dz

    @property
    def cells(self) -> int:
        return self.nr * self.nz

    def ring_area(self) -> np.ndarray:
        """(nr,) area (m²) of each node's annulus in the plane (trapezoid weights 2π r Δr; the
        axis node gets π (Δr/2)²), for integrals over cross-sections."""
        r = self.r
        a = 2.0 * math.pi * r * self.dr
        a[0] = math.pi * (0.5 * self.dr) ** 2
        return a

    def cell_volume(self) -> np.ndarray:
        """(nr, nz) volume (m³) each node stands for."""
        return self.ring_area()[:, None] * np.full(self.nz, self.dz)[None, :]


def make_grid(r_max: float, z_lo: float, z_hi: float, spacing: float) -> Grid:
    """A grid with nodes every ``spacing`` (m) from the axis to at least ``r_max`` and from
    ``z_lo`` to at least ``z_hi`` (m). More than :data:`MAX_CELLS` cells is refused."""
    if not (spacing > 0 and math.isfinite(spacing)):
        raise ValueError(f"fields grid spacing = {spacing!r} m: must be > 0")
    if not (r_max > 0 and z_hi > z_lo):
        raise ValueError(f"fields grid: r_max = {r_max:g} m must be > 0 and z_hi = {z_hi:g} > z_lo = {z_lo:g} m")
    nr = int(math.ceil(r_max / spacing)) + 1
    nz = int(math.ceil((z_hi - z_lo) / spacing)) + 1
    if nr * nz > MAX_CELLS:
        raise ValueError(
            f"fields grid: {nr} x {nz} = {nr * nz} cells (spacing {spacing:g} m over r <= {r_max:g} m, "
            f"z in [{z_lo:g}, {z_hi:g}] m) is more than the allowed {MAX_CELLS}: use a larger output.fields_width"
        )
    return Grid(spacing, nr, z_lo, spacing, nz)


# --------------------------------------------------------------------------- accumulation


def _quad_line(n: int):
    x, wq = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * wq


@dataclass
class FieldAccumulator:
    """Sums the CG fields over the samples of a window (module docstring).

    ``add(x, v, diameters, masses, contacts)`` adds one sample: particle positions (N, 3) m,
    velocities (N, 3) m/s, diameters (N,) m, masses (N,) kg and the contacts of that state (a
    :class:`hopperflow.measure.contacts.ContactSample`, or None for no contact stress).
    ``result()`` → :class:`Fields`."""

    grid: Grid
    width: float
    kernel: str = "gauss"
    samples: int = 0
    line_points: int = 0  # Gauss–Legendre points on a branch (0: from width and branch lengths)
    t_first: float = math.nan
    t_last: float = math.nan
    _sc: np.ndarray = field(init=False, repr=False)
    _vec: np.ndarray = field(init=False, repr=False)
    _ten: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        check_kernel(self.kernel)
        if not (self.width > 0 and math.isfinite(self.width)):
            raise ValueError(f"fields width = {self.width!r} m: must be > 0")
        g = self.grid
        self._sc = np.zeros((2, g.nr, g.nz))  # mass, volume
        self._vec = np.zeros((1, 3, g.nr, g.nz))  # momentum
        self._ten = np.zeros((2, 5, g.nr, g.nz))  # Σ m v v ψ, contact tensor Σ f⊗b ∫ψ

    @property
    def _norm(self) -> float:
        w = self.width
        if self.kernel == "gauss":
            return 1.0 / (_GAUSS_Z1 * _GAUSS_Z2 * w**3)
        return 105.0 / (16.0 * math.pi * w**3)

    def _acc(self, pos, sc, vec, ten, which_ten: int):
        g = self.grid
        out_sc = np.zeros((sc.shape[1], g.nr, g.nz))
        out_vec = np.zeros((vec.shape[1], 3, g.nr, g.nz))
        out_ten = np.zeros((ten.shape[1], 5, g.nr, g.nz))
        args = (
            np.ascontiguousarray(pos, float),
            np.ascontiguousarray(sc, float),
            np.ascontiguousarray(vec, float),
            np.ascontiguousarray(ten, float),
            g.r,
            g.z0,
            g.dz,
            g.nz,
        )
        if self.kernel == "gauss":
            _accumulate_gauss(*args, self.width, self._norm, GL_T, GL_W, out_sc, out_vec, out_ten, _GAUSS_E)
        else:
            _accumulate(*args, KERNELS[self.kernel], self.width, self._norm, GL_T, GL_W, out_sc, out_vec, out_ten)
        return out_sc, out_vec, out_ten

    def add(self, x, v, diameters, masses, contacts=None, time: float | None = None) -> None:
        x = np.asarray(x, float).reshape(-1, 3)
        v = np.asarray(v, float).reshape(-1, 3)
        d = np.asarray(diameters, float).reshape(-1)
        m = np.asarray(masses, float).reshape(-1)
        n = len(x)
        sc = np.column_stack([m, math.pi / 6.0 * d**3]) if n else np.zeros((0, 2))
        vec = (m[:, None] * v)[:, None, :] if n else np.zeros((0, 1, 3))
        ten = (m[:, None, None] * v[:, :, None] * v[:, None, :])[:, None, :, :] if n else np.zeros((0, 1, 3, 3))
        s_sc, s_vec, s_ten = self._acc(x, sc, vec, ten, 0)
        self._sc += s_sc
        self._vec += s_vec
        self._ten[0] += s_ten[0]
        if contacts is not None:
            self._ten[1] += self._contact_part(x, contacts)
        self.samples += 1
        if time is not None:
            if self.samples == 1:
                self.t_first = float(time)
            self.t_last = float(time)

    def _contact_part(self, x, c) -> np.ndarray:
        """Σ f ⊗ b ∫₀¹ ψ(x − x_i + s b) ds over the pairs and the wall contacts (line integral
        by Gauss–Legendre points along each branch)."""
        f = np.concatenate([c.pair_f, c.wall_f])
        b = np.concatenate([c.pair_b, c.wall_b])
        xi = np.concatenate([x[c.pair_i], x[c.wall_i]]) if len(f) else np.zeros((0, 3))
        g = self.grid
        if len(f) == 0:
            return np.zeros((5, g.nr, g.nz))
        npt = self.line_points
        if npt <= 0:
            bmax = float(np.linalg.norm(b, axis=1).max())
            npt = int(min(64, max(3, math.ceil(2.0 * bmax / cutoff(self.kernel, self.width)) + 2)))
        ts, wq = _quad_line(npt)
        fb = f[:, :, None] * b[:, None, :]  # (M, 3, 3)
        pos = (xi[None, :, :] - ts[:, None, None] * b[None, :, :]).reshape(-1, 3)
        ten = (wq[:, None, None, None] * fb[None]).reshape(-1, 1, 3, 3)
        m = len(pos)
        _, _, out = self._acc(pos, np.zeros((m, 0)), np.zeros((m, 0, 3)), ten, 1)
        return out[0]

    def result(self) -> Fields:
        if self.samples == 0:
            raise ValueError("fields: the window holds no sample")
        k = 1.0 / self.samples
        rho = self._sc[0] * k
        vol = self._sc[1] * k
        mom = self._vec[0] * k  # (3, nr, nz): r, θ, z
        mvv = self._ten[0] * k  # (5, ...): rr, θθ, zz, rz, zr
        fb = self._ten[1] * k
        with np.errstate(invalid="ignore", divide="ignore"):
            inv = np.where(rho > 0, 1.0 / np.where(rho > 0, rho, 1.0), 0.0)
        vr, vt, vz = mom[0] * inv, mom[1] * inv, mom[2] * inv
        kin_rr = -(mvv[0] - rho * vr * vr)
        kin_tt = -(mvv[1] - rho * vt * vt)
        kin_zz = -(mvv[2] - rho * vz * vz)
        kin_rz = -(0.5 * (mvv[3] + mvv[4]) - rho * vr * vz)
        temp = -(kin_rr + kin_tt + kin_zz) * inv / 3.0
        return Fields(
            grid=self.grid,
            width=self.width,
            kernel=self.kernel,
            samples=self.samples,
            t_first=self.t_first,
            t_last=self.t_last,
            rho=rho,
            phi=vol,
            vr=vr,
            vt=vt,
            vz=vz,
            sigma_rr=kin_rr - fb[0],
            sigma_tt=kin_tt - fb[1],
            sigma_zz=kin_zz - fb[2],
            sigma_rz=kin_rz - 0.5 * (fb[3] + fb[4]),
            kinetic_zz=kin_zz,
            temperature=np.maximum(temp, 0.0),
        )


@dataclass
class Fields:
    """The time-averaged fields of a window on ``grid``: arrays (nr, nz) in SI (module
    docstring for the definitions and the sign convention)."""

    grid: Grid
    width: float
    kernel: str
    samples: int
    t_first: float
    t_last: float
    rho: np.ndarray  # kg/m³
    phi: np.ndarray  # 1
    vr: np.ndarray  # m/s
    vt: np.ndarray  # m/s
    vz: np.ndarray  # m/s
    sigma_rr: np.ndarray  # Pa
    sigma_tt: np.ndarray  # Pa
    sigma_zz: np.ndarray  # Pa
    sigma_rz: np.ndarray  # Pa
    kinetic_zz: np.ndarray  # Pa (the kinetic part of σ_zz)
    temperature: np.ndarray  # m²/s²

    @property
    def pressure(self) -> np.ndarray:
        """p = −tr σ / 3 (Pa), positive in compression."""
        return -(self.sigma_rr + self.sigma_tt + self.sigma_zz) / 3.0

    @property
    def speed(self) -> np.ndarray:
        return np.sqrt(self.vr**2 + self.vt**2 + self.vz**2)

    def total_mass(self) -> float:
        """∫ ρ dV over the grid (kg)."""
        return float(np.sum(self.rho * self.grid.cell_volume()))

    def cross_section(self, name: str, r_max: float | None = None) -> np.ndarray:
        """(nz,) the integral of a field over the plane z = z_k, ∫ f 2π r dr (field unit × m²),
        over r ≤ ``r_max`` (default: the whole grid)."""
        a = self.grid.ring_area()
        if r_max is not None:
            a = np.where(self.grid.r <= r_max + 1e-12, a, 0.0)
        return np.einsum("j,jk->k", a, getattr(self, name))

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays of ``fields/<window>.npz`` (docs/fields.md): r, z (m) and the fields (nr, nz)."""
        out = {"r": self.grid.r, "z": self.grid.z}
        for k in FIELD_NAMES:
            out[k] = getattr(self, k)
        out["rho"] = self.rho
        out["vt"] = self.vt
        out["pressure"] = self.pressure
        out["width"] = np.array(self.width)
        out["samples"] = np.array(self.samples)
        out["t_first"] = np.array(self.t_first)
        out["t_last"] = np.array(self.t_last)
        return out

    def save_npz(self, path) -> None:
        arrays: dict[str, Any] = dict(self.arrays(), kernel=np.array(self.kernel))  # Any: numpy stubs type **kwds
        np.savez_compressed(path, **arrays)


@dataclass(frozen=True)
class GridBounds:
    """The default grid of :func:`fields_of`, bound by bound: nodes every ``spacing`` (m; default
    :func:`default_spacing`) from the axis to ``r_max`` (m; default the farthest sphere + the
    kernel's cut-off) over ``z_range`` (m; default the spheres' extent ± the cut-off)."""

    r_max: float | None = None
    z_range: tuple[float, float] | None = None
    spacing: float | None = None


def fields_of(
    x,
    v,
    diameters,
    masses,
    contacts=None,
    *,
    width: float,
    kernel: str = "gauss",
    grid: Grid | GridBounds = GridBounds(),
) -> Fields:
    """The CG fields of one state (one sample), on ``grid``: a :class:`Grid`, or the
    :class:`GridBounds` of a grid made around the spheres."""
    x = np.asarray(x, float).reshape(-1, 3)
    if isinstance(grid, GridBounds):
        c = cutoff(check_kernel(kernel), width)
        r_max, z_range = grid.r_max, grid.z_range
        if r_max is None:
            r_max = float(np.hypot(x[:, 0], x[:, 1]).max(initial=0.0)) + c
        if z_range is None:
            z_range = (float(x[:, 2].min()) - c, float(x[:, 2].max()) + c)
        grid = make_grid(r_max, z_range[0], z_range[1], grid.spacing or default_spacing(kernel, width))
    acc = FieldAccumulator(grid, width, kernel)
    acc.add(x, v, diameters, masses, contacts)
    return acc.result()
