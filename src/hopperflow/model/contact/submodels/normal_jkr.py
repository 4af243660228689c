"""normal = "jkr": Johnson–Kendall–Roberts adhesive elastic contact (Johnson, Kendall & Roberts
1971; Johnson 1985 §5.5), with LAMMPS ``jkr``'s convention for γ (work of adhesion w = 2γ):

  δ(a) = a²/R* − sqrt(4πγ a / E*)                   overlap of contact radius a (m)
  F_ne(a) = 4E* a³/(3R*) − sqrt(16πγ E* a³)          (N)

The contact radius of an overlap δ is the root a of δ(a) = δ on the stable branch (Newton from
the right, where δ(a) is convex; 40 iterations at most). A contact forms at δ = 0 and, once
formed, lasts down to δ_sep = δ(a_c) < 0 with a_c³ = 9πγR*²/(4E*): the pull-off point, where
F_ne is most tensile, −3πγR* (LAMMPS breaks the contact at the same point). It needs the
contact's touch flag (beyond-contact): ``collide``, the native and the GPU engines keep it in the
history row (engines/native/kernels_model.py, engines/gpu/kernels_model.py)."""

from __future__ import annotations

import math

import numpy as np

from . import SubModel, register_submodel
from .normal_dmt import SURFACE_ENERGY


def normal_jkr(c0, c1, delta, r_eff):
    """c0 = E* (Pa), c1 = γ (J/m²). Returns F_ne (N), a (m), k_nf = (4/3) E* a (N/m) and
    F_pulloff = 3πγR* (N)."""
    c = math.sqrt(4.0 * math.pi * c1 / c0)
    a = max(math.sqrt(2.0 * r_eff * abs(delta)), 4.0 * (c * r_eff) ** (2.0 / 3.0))
    for _ in range(40):
        sa = math.sqrt(a)
        g = a * a / r_eff - c * sa - delta
        dg = 2.0 * a / r_eff - 0.5 * c / sa
        step = g / dg
        a -= step
        if abs(step) <= 1e-15 * a:
            break
    a3 = a * a * a
    fne = 4.0 * c0 * a3 / (3.0 * r_eff) - math.sqrt(16.0 * math.pi * c1 * c0 * a3)
    return fne, a, 4.0 / 3.0 * c0 * a, 3.0 * math.pi * c1 * r_eff


def jkr_separation(c0, c1, r_eff):
    """δ_sep = a_c²/R* − sqrt(4πγ a_c/E*) (m, < 0), a_c³ = 9πγR*²/(4E*)."""
    ac = (9.0 * math.pi * c1 * r_eff * r_eff / (4.0 * c0)) ** (1.0 / 3.0)
    return ac * ac / r_eff - math.sqrt(4.0 * math.pi * c1 * ac / c0)


def reference(c0, c1, delta, r_eff):
    """The same relations solved independently: a from the quartic in sqrt(a) by numpy.roots."""
    delta = np.atleast_1d(np.asarray(delta, float))
    r = np.broadcast_to(np.asarray(r_eff, float), delta.shape)
    c = np.sqrt(4.0 * np.pi * c1 / c0)
    a = np.empty_like(delta)
    for k, (d, rk) in enumerate(zip(delta, r)):
        # u = sqrt(a): u⁴/R − c u − δ = 0; the largest real root
        roots = np.roots([1.0 / rk, 0.0, 0.0, -c, -d])
        a[k] = np.max(roots[np.abs(roots.imag) < 1e-9 * np.abs(roots).max()].real) ** 2
    fne = 4.0 * c0 * a**3 / (3.0 * r) - np.sqrt(16.0 * np.pi * c1 * c0 * a**3)
    return fne, a, 4.0 / 3.0 * c0 * a, 3.0 * np.pi * c1 * r


SUBMODEL = register_submodel(
    SubModel(
        "normal",
        "jkr",
        "JKR adhesive elastic contact",
        "δ = a²/R* − √(4πγa/E*),  F_ne = 4E*a³/(3R*) − √(16πγE*a³)",
        (SURFACE_ENERGY,),
        lambda v, ctx: (ctx.e_star, v["surface_energy"]),
        normal_jkr,
        reference,
        lammps="jkr {E} {damp} {nu} {surface_energy}",
        separation=jkr_separation,
        adhesive=True,
    )
)
