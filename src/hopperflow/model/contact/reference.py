"""NumPy reference twins of the contact laws, vectorised over many contacts.

Written independently of :mod:`.laws` (array expressions, no shared code) so the tests can
compare the compiled kernels against them. Arguments are arrays of shape (M,) or (M, 3) with the
conventions of :mod:`.laws`; returns (force on i (M, 3), tangential force (M, 3), new history
(M, 3), normal force magnitude (M,)).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np


class Contacts(NamedTuple):
    """M contacts as the twins take them (conventions of :mod:`.laws`): unit normals ``n`` (M, 3),
    overlaps ``delta`` (M,) m, effective radii ``r_eff`` and masses ``m_eff`` ((M,) or scalars; m,
    kg), contact-point velocities ``v`` of i relative to j (M, 3) m/s, the tangential histories
    ``hist`` ((M, 3) m for the laws, (M, N_HIST) for a composed model) and, for a composed model,
    the relative angular velocities ``w`` = ω_i − ω_j (M, 3) rad/s."""

    n: Any
    delta: Any
    r_eff: Any
    m_eff: Any
    v: Any
    hist: Any
    w: Any = None


def _tangential(v, n):
    return v - np.sum(v * n, axis=1, keepdims=True) * n


def reference_contact_force(law: str, params: dict, contacts: Contacts, dt):
    """The force of ``law`` (``params``: kn, kt, gamma_n, gamma_t, e_star, g_star, beta, mu) on i
    at each of the ``contacts`` over one step ``dt`` (s); see the module docstring."""
    n = np.asarray(contacts.n, float)
    delta = np.asarray(contacts.delta, float)
    r_eff = np.broadcast_to(np.asarray(contacts.r_eff, float), delta.shape)
    m_eff = np.broadcast_to(np.asarray(contacts.m_eff, float), delta.shape)
    vrel = np.asarray(contacts.v, float)
    hist = contacts.hist
    vn = np.sum(vrel * n, axis=1)
    vt = _tangential(vrel, n)
    a = np.sqrt(delta * r_eff)
    s = np.asarray(hist, float) + vt * dt
    mag_before = np.linalg.norm(s, axis=1)
    s = _tangential(s, n)
    mu = params["mu"]
    if law == "hertz_history":
        kn, kt, gn, gt = params["kn"], params["kt"], params["gamma_n"], params["gamma_t"]
        fn = a * (kn * delta - m_eff * gn * vn)
        kt_eff = a * kt
        ct_eff = a * m_eff * gt
    elif law == "hertz_mindlin":
        E, G, beta = params["e_star"], params["g_star"], params["beta"]
        mag_after = np.linalg.norm(s, axis=1)
        scale = np.where(mag_after > 0, mag_before / np.where(mag_after > 0, mag_after, 1.0), 1.0)
        s = s * scale[:, None]
        Sn = 2.0 * E * a
        St = 8.0 * G * a
        fn = 4.0 / 3.0 * E * a * delta + 2.0 * np.sqrt(5.0 / 6.0) * beta * np.sqrt(Sn * m_eff) * vn
        kt_eff = St
        ct_eff = -2.0 * np.sqrt(5.0 / 6.0) * beta * np.sqrt(St * m_eff)
    else:
        raise ValueError(law)
    ft = -(kt_eff[:, None] * s + ct_eff[:, None] * vt)
    ftm = np.linalg.norm(ft, axis=1)
    lim = mu * np.abs(fn)
    slide = ftm > lim
    if np.any(slide):
        ratio = np.where(slide, lim / np.where(ftm > 0, ftm, 1.0), 1.0)
        c = (ct_eff / kt_eff)[:, None]
        s_lim = ratio[:, None] * (s + c * vt) - c * vt
        s = np.where(slide[:, None], s_lim, s)
        ft = ft * ratio[:, None]
    f = fn[:, None] * n + ft
    return f, ft, s, fn
