"""The static bed (docs/fields.md, part 2): the force balance at the end of the fill and the Janssen
fit of the vertical stress.

Force balance. At rest the walls and the bottom cap carry the bed's weight: with F_e the total
force of wall element e on the particles (from the sampled contacts,
:mod:`hopperflow.measure.contacts`),

    weight_N = g Σ_i m_i,   walls_z_N = Σ_{e ≠ cap} F_e,z,   bottom_z_N = F_cap,z,

and walls_z_N + bottom_z_N = weight_N when the bed is static. ``walls_z_N`` does not include the
bottom cap: that is ``bottom_z_N``, separately.

Janssen (1895; Sperl 2006). In a vertical cylinder of diameter D_c, a slab's balance with a wall
shear τ = μ_w σ_n and a wall normal stress σ_n = K P gives the mean vertical (compressive)
stress P(z) = −⟨σ_zz⟩ (Pa) below the free surface H

    P(z) = ρ_b g λ (1 − exp(−(H − z)/λ)),     λ = D_c / (4 μ_w K)                (J1)

(hydrostatic P = ρ_b g (H − z) for λ → ∞, frictionless walls). :func:`janssen_fit` fits λ
(and H, which the kernel smears over its width) to P(z), the cross-section mean of the CG σ_zz
(:mod:`hopperflow.measure.fields`), and measures the two factors of λ independently from the wall
contacts of the cylinder over the same heights: the mobilised wall friction μ_w = Σ|F_t,z| /
Σ F_n and K = (Σ F_n / (2π R_c L)) / ⟨P⟩ (the mean wall normal stress over the mean vertical
stress). The report: ``janssen`` = {lambda_m, K, mu_wall, fit_rms_Pa, lambda_predicted_m, ...}.
"""

from __future__ import annotations

import math

import numpy as np

from .fields import Fields


def static_force_balance(masses, contacts, cap_index: int, gravity: float = 9.81) -> dict:
    """{weight_N, walls_z_N, bottom_z_N, bottom_in_walls: False, imbalance} (N, 1) from the
    particle masses (kg) in the vessel and a :class:`~hopperflow.measure.contacts.ContactSample`;
    ``cap_index``: the bottom cap's wall row (−1: none, then bottom_z_N = 0)."""
    weight = float(gravity * np.sum(masses))
    fz = contacts.wall_f[:, 2] if len(contacts.wall_f) else np.zeros(0)
    cap = contacts.wall_e == cap_index if cap_index >= 0 else np.zeros(len(fz), bool)
    bottom = float(np.sum(fz[cap]))
    walls = float(np.sum(fz[~cap]))
    return {
        "weight_N": weight,
        "walls_z_N": walls,
        "bottom_z_N": bottom,
        "bottom_in_walls": False,
        "imbalance": (walls + bottom - weight) / weight if weight > 0 else None,
    }


def mean_vertical_stress(f: Fields, area: float) -> np.ndarray:
    """P(z) = −∫ σ_zz dA / area (Pa) over the whole grid's cross-section at each z_k: the
    kernel's smear across the wall is included, so ∫ P area dz is exact."""
    return -f.cross_section("sigma_zz") / area


def bulk_density(f: Fields, area: float) -> np.ndarray:
    """ρ_b(z) = ∫ ρ dA / area (kg/m³): mass per unit height over the column's area."""
    return f.cross_section("rho") / area


def _fit(z, p, rho_b, g):
    """Least-squares λ, H of (J1); returns (λ, H, rms)."""
    from scipy.optimize import least_squares

    def model(q):
        lam, h = q
        return rho_b * g * lam * (1.0 - np.exp(-(h - z) / lam))

    h0 = float(z.max() + p[np.argmax(z)] / (rho_b * g))
    span = float(z.max() - z.min())
    res = least_squares(
        lambda q: model(q) - p,
        x0=[span, h0],
        bounds=([1e-6 * span, z.max() - span], [1e4 * span, z.max() + span]),
        x_scale=[span, span],
    )
    lam, h = (float(v) for v in res.x)
    rms = float(np.sqrt(np.mean((model(res.x) - p) ** 2)))
    return lam, h, rms


def janssen_fit(
    f: Fields,
    contacts,
    *,
    radius: float,
    z_lo: float,
    z_hi: float,
    cylinder_elements,
    gravity: float = 9.81,
    wall_friction: float | None = None,
) -> dict:
    """The Janssen description of the static bed in the cylinder r ≤ ``radius`` (m) between
    ``z_lo`` and ``z_hi`` (m; keep a kernel cut-off away from the floor and the surface):
    {lambda_m, H_m, K, mu_wall, fit_rms_Pa, lambda_predicted_m = D_c/(4 μ_w K), rho_b_kg_m3,
    mu_wall_input, z_range_m} (module docstring). ``cylinder_elements``: the wall rows of the
    cylinder; ``wall_friction``: the input μ, reported beside the mobilised one."""
    area = math.pi * radius * radius
    z = f.grid.z
    sel = (z >= z_lo) & (z <= z_hi)
    if sel.sum() < 4:
        raise ValueError(f"janssen: the range z in [{z_lo:g}, {z_hi:g}] m holds fewer than 4 grid rows")
    p = mean_vertical_stress(f, area)[sel]
    rho_b = float(np.mean(bulk_density(f, area)[sel]))
    lam, h, rms = _fit(z[sel], p, rho_b, gravity)
    # the wall contacts of the cylinder at these heights
    on = np.isin(contacts.wall_e, np.asarray(list(cylinder_elements), int))
    cz = contacts.wall_c[:, 2] if len(contacts.wall_c) else np.zeros(0)
    on &= (cz >= z_lo) & (cz <= z_hi)
    fw = contacts.wall_f[on]
    nw = contacts.wall_n[on]
    fn = np.sum(fw * nw, axis=1)  # pushes the particles inwards: > 0
    ft_z = fw[:, 2] - fn * nw[:, 2]
    sum_fn = float(np.sum(fn))
    mu = float(np.sum(np.abs(ft_z)) / sum_fn) if sum_fn > 0 else math.nan
    length = float(z_hi - z_lo)
    sigma_n = sum_fn / (2.0 * math.pi * radius * length)
    p_mean = float(np.trapezoid(mean_vertical_stress(f, area)[sel], z[sel]) / (z[sel][-1] - z[sel][0]))
    k = sigma_n / p_mean if p_mean > 0 else math.nan
    pred = 2.0 * radius / (4.0 * mu * k) if mu > 0 and k > 0 else math.inf
    return {
        "lambda_m": lam,
        "H_m": h,
        "K": k,
        "mu_wall": mu,
        "mu_wall_input": wall_friction,
        "fit_rms_Pa": rms,
        "lambda_predicted_m": pred,
        "rho_b_kg_m3": rho_b,
        "z_range_m": [float(z_lo), float(z_hi)],
    }
