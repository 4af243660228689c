"""Insertion of spheres at random, non-overlapping positions in the upper cylinder (docs/spec.md §2).

A wave fills the slab z ∈ [z_lo, z_hi] of the cylinder. Later waves are inserted above the
falling/settled bed when there is room, like LAMMPS ``fix pour``.

- One diameter (no ``particles.psd``): candidate sites on a cubic lattice of spacing
  s = d (π / (6 φ_ins))^(1/3) (φ_ins = ``protocol.insertion_packing``), each site jittered
  uniformly by ±(s − d)/2 per axis, so that no two spheres can overlap (each stays inside its
  own lattice cube). The wave takes a uniformly random subset of the sites.
- A size distribution: a lattice sized for the largest sphere would hold a wave of solid
  fraction φ_ins ⟨d³⟩/d_max³ (≈ 0.04 for the shipped 20–75 µm powder), so the fill could not
  insert the requested count in any reasonable time (docs/physics.md). Instead the wave is placed by
  random sequential addition: as many diameters as make solid fraction ``RSA_FILL`` × φ_ins
  (0.3 by default, below the jamming limit of random addition, ≈ 0.38 for equal spheres) in the
  slab are drawn, sorted largest first and each placed at the first of up to ``RSA_ATTEMPTS``
  uniform random positions (inside the cylinder, inside the slab) where it overlaps no sphere
  placed before; a sphere that finds no place is not inserted (the next wave draws new
  diameters). For the shipped powders every drawn sphere finds a place, so the inserted sizes
  follow the PSD.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ...io.particles import ParticleSet
from ...model import jitcache  # noqa: F401  (before any cache=True kernel: the cache notices inlined sources)
from ...model.setup import Setup, SetupOrScenario, resolve


def _resolved(s: SetupOrScenario) -> Setup:
    """``s`` itself when resolved (the driver's), else the scenario resolved (a direct call)."""
    return s if isinstance(s, Setup) else resolve(s)


def lattice_spacing(d_max: float, packing: float) -> float:
    return d_max * (math.pi / (6.0 * packing)) ** (1.0 / 3.0)


def wave_sites(s: SetupOrScenario, z_lo: float, z_hi: float) -> np.ndarray:
    """Lattice-cell centres (M, 3) inside the cylinder slab [z_lo, z_hi] (m)."""
    s = _resolved(s)
    dmax = s.particles.max_diameter
    sp = lattice_spacing(dmax, s.protocol.insertion_packing)
    R = s.hopper.cylinder_radius - 0.5 * sp - 1e-9 * sp
    if R <= 0 or z_hi - z_lo < sp:
        return np.zeros((0, 3))
    nxy = int(math.floor(R / sp))
    g = (np.arange(-nxy, nxy + 1)) * sp
    nz = int(math.floor((z_hi - z_lo) / sp))
    zs = z_lo + (np.arange(nz) + 0.5) * sp
    X, Y = np.meshgrid(g, g, indexing="ij")
    inside = np.hypot(X, Y) <= R
    xy = np.column_stack([X[inside], Y[inside]])
    sites = np.empty((len(xy) * nz, 3))
    sites[:, 0] = np.tile(xy[:, 0], nz)
    sites[:, 1] = np.tile(xy[:, 1], nz)
    sites[:, 2] = np.repeat(zs, len(xy))
    return sites


RSA_ATTEMPTS = 200  # random positions tried per sphere of a polydisperse wave
RSA_FILL = 0.75  # a polydisperse wave aims at RSA_FILL × insertion_packing (all but ~1 % placed)


@njit(cache=True, error_model="numpy")
def _rsa_place(radii, R, z_lo, z_hi, seed, attempts):
    """Random sequential addition of spheres of radii ``radii`` (m, in placement order) in the
    cylinder slab ρ ≤ R, z ∈ [z_lo, z_hi] (m), none overlapping another or the slab's bounds.
    Returns positions (n, 3) and placed (n,) uint8 (0: no free position in ``attempts`` tries).
    Deterministic for a given seed (numba's own generator, seeded here)."""
    np.random.seed(seed)
    n = radii.shape[0]
    pos = np.zeros((n, 3))
    placed = np.zeros(n, np.uint8)
    if n == 0:
        return pos, placed
    cell = 2.0 * radii.max()
    nxy = int(2.0 * R / cell) + 1
    nz = int((z_hi - z_lo) / cell) + 1
    head = -np.ones(nxy * nxy * nz, np.int64)
    nxt = -np.ones(n, np.int64)
    for i in range(n):
        r = radii[i]
        rr = R - r
        h = z_hi - z_lo - 2.0 * r
        if rr <= 0.0 or h < 0.0:
            continue
        for _ in range(attempts):
            rho = rr * math.sqrt(np.random.random())
            phi = 2.0 * math.pi * np.random.random()
            x = rho * math.cos(phi)
            y = rho * math.sin(phi)
            z = z_lo + r + h * np.random.random()
            cx = min(int((x + R) / cell), nxy - 1)
            cy = min(int((y + R) / cell), nxy - 1)
            cz = min(int((z - z_lo) / cell), nz - 1)
            ok = True
            for kz in range(max(cz - 1, 0), min(cz + 2, nz)):
                for ky in range(max(cy - 1, 0), min(cy + 2, nxy)):
                    for kx in range(max(cx - 1, 0), min(cx + 2, nxy)):
                        j = head[(kz * nxy + ky) * nxy + kx]
                        while j >= 0:
                            dx = x - pos[j, 0]
                            dy = y - pos[j, 1]
                            dz = z - pos[j, 2]
                            c = r + radii[j]
                            if dx * dx + dy * dy + dz * dz < c * c:
                                ok = False
                                break
                            j = nxt[j]
                        if not ok:
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if ok:
                pos[i, 0] = x
                pos[i, 1] = y
                pos[i, 2] = z
                placed[i] = 1
                c = (cz * nxy + cy) * nxy + cx
                nxt[i] = head[c]
                head[c] = i
                break
    return pos, placed


def _polydisperse_wave(s: Setup, count: int, z_lo: float, z_hi: float, rng: np.random.Generator) -> ParticleSet:
    R = s.hopper.cylinder_radius
    volume = math.pi * R * R * max(z_hi - z_lo, 0.0)
    k = min(count, int(RSA_FILL * s.protocol.insertion_packing * volume / s.particles.mean_volume()))
    if k <= 0:
        return ParticleSet(np.zeros((0, 3)), np.zeros(0), np.asarray(s.particles.density))
    d = np.sort(s.particles.sample(k, rng))[::-1].copy()  # largest first
    pos, placed = _rsa_place(0.5 * d, R, z_lo, z_hi, int(rng.integers(2**31 - 1)), RSA_ATTEMPTS)
    keep = placed == 1
    vel = np.tile(s.particles.initial_velocity, (int(keep.sum()), 1))
    return ParticleSet(pos[keep], d[keep], np.asarray(s.particles.density), vel)


def min_slab_height(s: SetupOrScenario) -> float:
    """Thinnest slab (m) a wave is inserted into: two lattice layers for one diameter, the
    largest diameter for a size distribution (random addition needs no lattice)."""
    s = _resolved(s)
    dmax = s.particles.max_diameter
    if not s.particles.polydisperse:
        return 2.0 * lattice_spacing(dmax, s.protocol.insertion_packing)
    return dmax


def make_wave(s: SetupOrScenario, count: int, z_lo: float, z_hi: float, rng: np.random.Generator) -> ParticleSet:
    """Up to ``count`` spheres in the slab [z_lo, z_hi] (m): fewer if the slab has fewer lattice
    sites (one diameter) or room for less than solid fraction ``protocol.insertion_packing``
    (a size distribution; module docstring)."""
    s = _resolved(s)
    if s.particles.polydisperse:
        return _polydisperse_wave(s, count, z_lo, z_hi, rng)
    sites = wave_sites(s, z_lo, z_hi)
    k = min(count, len(sites))
    if k == 0:
        return ParticleSet(np.zeros((0, 3)), np.zeros(0), np.asarray(s.particles.density))
    dmax = s.particles.max_diameter
    sp = lattice_spacing(dmax, s.protocol.insertion_packing)
    chosen = sites[np.sort(rng.choice(len(sites), size=k, replace=False))]
    jitter = rng.uniform(-0.5, 0.5, size=(k, 3)) * (sp - dmax)
    d = s.particles.sample(k, rng)
    vel = np.tile(s.particles.initial_velocity, (k, 1))
    return ParticleSet(chosen + jitter, d, np.asarray(s.particles.density), vel)


def insertion_slab(s: SetupOrScenario, top_of_bed: float) -> tuple[float, float]:
    """The slab a new wave may use: above everything already inserted, below the top cover."""
    s = _resolved(s)
    dmax = s.particles.max_diameter
    z_hi = s.hopper.cylinder_height - 0.5 * dmax
    z_lo = max(0.0, top_of_bed + dmax)
    return z_lo, z_hi
