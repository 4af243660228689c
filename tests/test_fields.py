"""Coarse-grained fields (docs/fields.md, part 1): the CG kernel on the (r, z) grid, the per-contact
forces sampled from the state, and closed-form checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hopperflow.measure.contacts import ContactSample
from hopperflow.measure.fields import FieldAccumulator, GridBounds, fields_of, kernel_value, make_grid

D = 0.1  # sphere diameter (m)
RHO_P = 3000.0


def _mass(d):
    return RHO_P * math.pi / 6.0 * np.asarray(d) ** 3


def _cubic_lattice(a: float, half: int, nz: int):
    """Simple cubic lattice of spacing a (m): |i|, |j| <= half, 0 <= k < nz; rows (i, j, k)."""
    ii, jj, kk = np.mgrid[-half : half + 1, -half : half + 1, 0:nz]
    idx = np.column_stack([ii.ravel(), jj.ravel(), kk.ravel()])
    return idx, idx * a


def _lattice_contacts(idx, x, fh: float, fv: float) -> ContactSample:
    """Contacts between lattice neighbours: force on the upper/right sphere from the lower/left
    one of magnitude fv (vertical bonds) and fh (horizontal), along the bond (compressive)."""
    key = {tuple(r): n for n, r in enumerate(idx)}
    pi, pj, pf = [], [], []
    for n, r in enumerate(idx):
        for axis, mag in ((0, fh), (1, fh), (2, fv)):
            q = tuple(r - np.eye(3, dtype=int)[axis])
            if q in key:
                pi.append(n)
                pj.append(key[q])
                f = np.zeros(3)
                f[axis] = mag  # i is the upper/right one: pushed away from j
                pf.append(f)
    pi_a, pj_a = np.array(pi), np.array(pj)
    e = np.zeros(0, np.int64)
    z3 = np.zeros((0, 3))
    return ContactSample(pi_a, pj_a, np.array(pf), x[pi_a] - x[pj_a], e, e, z3, z3, z3, z3, [])


@pytest.mark.parametrize("kernel", ["gauss", "lucy"])
def test_cg_mass_integral_equals_the_particle_mass(kernel):
    rng = np.random.default_rng(1)
    n = 400
    x = np.column_stack([rng.uniform(-0.4, 0.4, n), rng.uniform(-0.4, 0.4, n), rng.uniform(0.0, 1.0, n)])
    d = rng.uniform(0.08, 0.12, n)
    f = fields_of(x, np.zeros((n, 3)), d, _mass(d), width=D, kernel=kernel)
    assert f.total_mass() == pytest.approx(_mass(d).sum(), rel=0.01)
    # the solid volume too
    assert float(np.sum(f.phi * f.grid.cell_volume())) == pytest.approx(float(np.sum(math.pi / 6 * d**3)), rel=0.01)


def test_kernel_is_normalised():
    rho = np.linspace(0.0, 0.5, 2001)
    z = np.linspace(-0.5, 0.5, 2001)
    for kernel in ("gauss", "lucy"):
        psi = kernel_value(kernel, 0.1, rho[:, None], z[None, :])
        total = np.trapezoid(np.trapezoid(psi, z, axis=1) * 2 * math.pi * rho, rho)
        assert total == pytest.approx(1.0, abs=2e-3)


def test_solid_fraction_converges_with_kernel_width():
    """A simple cubic lattice of touching spheres has φ = π/6 everywhere in its interior: the
    CG φ approaches it as the kernel widens past the spacing (and is rough below it)."""
    a = D
    idx, x = _cubic_lattice(a, 7, 16)
    d = np.full(len(x), D)
    errs = []
    for w in (0.25 * D, 0.5 * D, 1.0 * D, 1.5 * D):
        f = fields_of(
            x, np.zeros_like(x), d, _mass(d), width=w, grid=GridBounds(r_max=0.8, z_range=(-0.5, 2.0), spacing=0.02)
        )
        inner = (f.grid.r[:, None] < 0.35) & (f.grid.z[None, :] > 0.55) & (f.grid.z[None, :] < 0.95)
        errs.append(float(np.max(np.abs(f.phi[inner] / (math.pi / 6) - 1.0))))
    assert errs[0] > 0.3  # a kernel narrower than a sphere sees the grains
    assert errs[1] > errs[2] > errs[3] or errs[2] < 0.01
    assert errs[2] < 0.01 and errs[3] < 0.01


def test_lattice_stress_is_the_closed_form():
    """Bonds of a cubic lattice (spacing a) carrying fh (horizontal) and fv (vertical):
    σ_rr = σ_θθ = −fh/a², σ_zz = −fv/a², σ_rz = 0 inside (Weinhart et al. 2012, eq. 25);
    with velocities (±u, 0, v0) alternating in a checkerboard: v_z = v0, v_r = 0 and the
    granular temperature u²/3, the kinetic stress −ρ u² in σ_xx."""
    a, fh, fv, u, v0 = D, 2.0, 5.0, 0.3, -0.7
    idx, x = _cubic_lattice(a, 7, 16)
    d = np.full(len(x), 0.98 * a)
    m = _mass(d)
    sign = np.where(idx.sum(axis=1) % 2 == 0, 1.0, -1.0)
    v = np.column_stack([sign * u, np.zeros(len(x)), np.full(len(x), v0)])
    c = _lattice_contacts(idx, x, fh, fv)
    f = fields_of(x, v, d, m, c, width=D, grid=GridBounds(r_max=0.8, z_range=(-0.5, 2.0), spacing=0.025))
    inner = (f.grid.r[:, None] < 0.3) & (f.grid.z[None, :] > 0.6) & (f.grid.z[None, :] < 0.9)
    rho_b = float(np.mean(f.rho[inner]))
    assert rho_b == pytest.approx(m[0] / a**3, rel=0.01)
    np.testing.assert_allclose(f.vz[inner], v0, rtol=0.01)
    assert np.max(np.abs(f.vr[inner])) < 0.02 * u
    np.testing.assert_allclose(f.temperature[inner], u * u / 3.0, rtol=0.03)
    # kinetic part of σ in the plane: −ρ u² in xx, 0 in yy, so σ_rr + σ_θθ = −2fh/a² − ρ u²
    np.testing.assert_allclose(f.sigma_zz[inner], -fv / a**2, rtol=0.01)
    np.testing.assert_allclose(f.sigma_rr[inner] + f.sigma_tt[inner], -2 * fh / a**2 - rho_b * u * u, rtol=0.01)
    assert np.max(np.abs(f.sigma_rz[inner])) < 0.01 * fv / a**2
    # without velocities the in-plane stress is isotropic: σ_rr = σ_θθ = −fh/a²
    g = fields_of(x, np.zeros_like(x), d, m, c, width=D, grid=GridBounds(r_max=0.8, z_range=(-0.5, 2.0), spacing=0.025))
    np.testing.assert_allclose(g.sigma_rr[inner], -fh / a**2, rtol=0.01)
    np.testing.assert_allclose(g.sigma_tt[inner], -fh / a**2, rtol=0.01)
    np.testing.assert_allclose(g.pressure[inner], (2 * fh + fv) / (3 * a**2), rtol=0.01)


def test_grid_of_more_than_ten_million_cells_is_refused():
    with pytest.raises(ValueError, match=r"cells .*more than the allowed 10000000"):
        make_grid(10.0, 0.0, 10.0, 0.001)


def test_accumulator_averages_samples():
    x = np.array([[0.2, 0.0, 0.5]])
    d = np.array([D])
    acc = FieldAccumulator(make_grid(0.6, 0.0, 1.0, 0.025), D)
    acc.add(x, np.array([[0.0, 0.0, 1.0]]), d, _mass(d), time=0.0)
    acc.add(x, np.array([[0.0, 0.0, 3.0]]), d, _mass(d), time=0.1)
    f = acc.result()
    j = int(np.argmax(f.rho.max(axis=1)))
    k = int(np.argmax(f.rho[j]))
    assert f.vz[j, k] == pytest.approx(2.0)
    assert f.temperature[j, k] == pytest.approx(1.0 / 3.0, rel=1e-6)  # ⟨(v − 2)²⟩/3 = 1/3
    assert (f.samples, f.t_first, f.t_last) == (2, 0.0, 0.1)
