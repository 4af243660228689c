"""The shared pair kinematics (model/contact/pair.py) against NumPy — n, δ, R*, m*, the contact-point
velocity and n × F_t around the NumPy reference law — and the kernels that call it instead of
writing it out again (docs/INTERFACES.md: parts a second backend reuses)."""

import ast
from pathlib import Path

import numpy as np
import pytest

from hopperflow.model import materials as mat
from hopperflow.model.contact.pair import pair_contact
from hopperflow.model.contact.reference import Contacts, reference_contact_force

SRC = Path(__file__).resolve().parents[1] / "src" / "hopperflow"
E, NU, DT = 7.1e7, 0.33, 1e-4


def _touching_pairs(rng, m=150):
    """Rows 2k (a) and 2k + 1 (b): polydisperse spheres overlapping by up to 5 % of r_b."""
    rad = rng.uniform(0.01, 0.05, 2 * m)
    mass = 3000.0 * 4.0 / 3.0 * np.pi * rad**3
    u = rng.normal(size=(m, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    ra, rb = rad[0::2], rad[1::2]
    dist = (ra + rb) - rng.uniform(1e-4, 0.05, m) * rb
    x = rng.normal(size=(2 * m, 3))
    x[1::2] = x[0::2] - dist[:, None] * u
    v = rng.normal(size=(2 * m, 3))
    w = rng.normal(scale=20.0, size=(2 * m, 3))
    hist = rng.normal(scale=1e-4, size=(m, 3))
    hist -= np.sum(hist * u, axis=1, keepdims=True) * u
    return x, v, w, rad, mass, hist


def _params(law, mu):
    lp = mat.law_parameters(
        law, mat.MaterialPair(E, NU, 0.5, mu, E, NU), constants=mat.HertzHistoryConstants(gamma_n=50.0)
    )
    d = dict(kn=lp.kn, kt=lp.kt, gamma_n=lp.gamma_n, gamma_t=lp.gamma_t, e_star=lp.e_star, g_star=lp.g_star)
    return lp.pack(), dict(d, beta=lp.beta, mu=mu)


def _call(p, x, v, w, rad, mass, a, b, s):
    d = x[a] - x[b]
    return pair_contact(
        int(p[0]), p, d[0], d[1], d[2], float(d @ d), rad[a], rad[b], mass[a], mass[b], v, w, a, b, *s, DT
    )


@pytest.mark.parametrize("law", ["hertz_history", "hertz_mindlin"])
@pytest.mark.parametrize("mu", [0.05, 50.0])
def test_pair_contact_is_the_pair_kinematics_around_the_law(law, mu):
    rng = np.random.default_rng(11)
    x, v, w, rad, mass, hist = _touching_pairs(rng)
    p, params = _params(law, mu)
    A, B = np.arange(0, len(rad), 2), np.arange(1, len(rad), 2)
    # the equations of the module docstring, in NumPy
    d = x[A] - x[B]
    dist = np.linalg.norm(d, axis=1)
    n = d / dist[:, None]
    delta = rad[A] + rad[B] - dist
    r_eff = rad[A] * rad[B] / (rad[A] + rad[B])
    m_eff = mass[A] * mass[B] / (mass[A] + mass[B])
    vrel = v[A] - v[B] + np.cross(n, rad[A, None] * w[A] + rad[B, None] * w[B])
    f_ref, ft_ref, s_ref, fn_ref = reference_contact_force(
        law, params, Contacts(n, delta, r_eff, m_eff, vrel, hist), DT
    )
    c_ref = np.cross(n, ft_ref)
    for k, (a, b) in enumerate(zip(A, B)):
        fx, fy, fz, cx, cy, cz, sx, sy, sz, fn, dl = _call(p, x, v, w, rad, mass, a, b, hist[k])
        scale = abs(fn_ref[k])
        np.testing.assert_allclose([fx, fy, fz], f_ref[k], rtol=1e-9, atol=1e-9 * scale)
        np.testing.assert_allclose([cx, cy, cz], c_ref[k], rtol=1e-9, atol=1e-9 * scale)
        np.testing.assert_allclose([sx, sy, sz], s_ref[k], rtol=1e-8, atol=1e-15)
        assert fn == pytest.approx(fn_ref[k], rel=1e-9)
        assert dl == pytest.approx(delta[k], rel=1e-9)
        # seen from b (n → −n, v_rel → −v_rel, s → −s): the reaction −F and the same lever c, so
        # τ_b = −r_b c — what each kernel applies to the other body
        gx, gy, gz, ex, ey, ez, tx, ty, tz, gn, _ = _call(p, x, v, w, rad, mass, b, a, -hist[k])
        np.testing.assert_allclose([gx, gy, gz], [-fx, -fy, -fz], rtol=1e-12, atol=1e-12 * scale)
        np.testing.assert_allclose([ex, ey, ez], [cx, cy, cz], rtol=1e-12, atol=1e-12 * scale)
        np.testing.assert_allclose([tx, ty, tz], [-sx, -sy, -sz], rtol=1e-12, atol=1e-18)
        assert gn == pytest.approx(fn, rel=1e-12)
    if mu < 1:  # the Coulomb branch is exercised
        assert (np.linalg.norm(ft_ref, axis=1) >= mu * np.abs(fn_ref) * (1 - 1e-9)).mean() > 0.3


def _function(path: Path, name: str) -> ast.FunctionDef:
    tree = ast.parse(path.read_text())
    return next(f for f in ast.walk(tree) if isinstance(f, ast.FunctionDef) and f.name == name)


def _calls(fn: ast.FunctionDef) -> set[str]:
    return {c.func.id for c in ast.walk(fn) if isinstance(c, ast.Call) and isinstance(c.func, ast.Name)}


@pytest.mark.parametrize(
    "path,name",
    [
        ("engines/native/kernels.py", "compute_pair_forces"),
        ("engines/gpu/kernels.py", "k_pair_forces"),
        ("engines/gpu/kernels.py", "k_pair_forces_half"),
        ("engines/collide.py", "_integrate"),
    ],
)
def test_pair_loops_call_the_shared_kinematics_not_a_copy(path, name):
    """Every sphere–sphere contact goes through pair_contact: the loops neither call the law
    themselves nor compute the normal from sqrt(d²) (collide's wall contact still calls the law)."""
    fn = _function(SRC / path, name)
    assert "pair_contact" in _calls(fn)
    text = ast.unparse(fn)
    assert "math.sqrt(d2)" not in text and "1.0 / dist" not in text
    if name != "_integrate":
        assert "contact_force" not in _calls(fn)
