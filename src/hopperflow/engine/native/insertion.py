"""Insertion of spheres at random, non-overlapping positions in the upper cylinder (SPEC §2).

A wave fills the slab z ∈ [z_lo, z_hi] of the cylinder: candidate sites on a cubic lattice of
spacing s = d_max (π / (6 φ_ins))^(1/3) (φ_ins = ``protocol.insertion_packing`` for the largest
sphere), each site jittered uniformly by ±(s − d_max)/2 per axis, so that no two spheres can
overlap whatever their diameters (each stays inside its own lattice cube). The wave takes a
uniformly random subset of the sites. Later waves are inserted above the falling/settled bed
when there is room, like LAMMPS ``fix pour``.
"""

from __future__ import annotations

import math

import numpy as np

from ...io.particles import ParticleSet
from ...psd import diameter_bounds, sample_diameters
from ...scenario import Scenario


def lattice_spacing(d_max: float, packing: float) -> float:
    return d_max * (math.pi / (6.0 * packing)) ** (1.0 / 3.0)


def wave_sites(s: Scenario, z_lo: float, z_hi: float) -> np.ndarray:
    """Lattice-cell centres (M, 3) inside the cylinder slab [z_lo, z_hi] (m)."""
    _, dmax = diameter_bounds(s.particles)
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


def make_wave(s: Scenario, count: int, z_lo: float, z_hi: float, rng: np.random.Generator) -> ParticleSet:
    """Up to ``count`` spheres in the slab [z_lo, z_hi] (fewer if the slab has fewer sites)."""
    sites = wave_sites(s, z_lo, z_hi)
    k = min(count, len(sites))
    if k == 0:
        return ParticleSet(np.zeros((0, 3)), np.zeros(0), s.particles.density)
    _, dmax = diameter_bounds(s.particles)
    sp = lattice_spacing(dmax, s.protocol.insertion_packing)
    chosen = sites[np.sort(rng.choice(len(sites), size=k, replace=False))]
    jitter = rng.uniform(-0.5, 0.5, size=(k, 3)) * (sp - dmax)
    d = sample_diameters(s.particles, k, rng)
    vel = np.tile(np.asarray(s.particles.initial_velocity, float), (k, 1))
    return ParticleSet(chosen + jitter, d, s.particles.density, vel)


def insertion_slab(s: Scenario, top_of_bed: float) -> tuple[float, float]:
    """The slab a new wave may use: above everything already inserted, below the top cover."""
    _, dmax = diameter_bounds(s.particles)
    z_hi = s.hopper.cylinder_height - 0.5 * dmax
    z_lo = max(0.0, top_of_bed + dmax)
    return z_lo, z_hi
