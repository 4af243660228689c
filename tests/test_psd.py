"""PSD reading, validation and sampling (hopperflow.model.psd)."""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from hopperflow.model import psd as P
from hopperflow.model.scenario import PSD, Particles

EX = Path(__import__("hopperflow").__file__).resolve().parent / "examples"


def particles(file, diameter=0.01, scale="auto"):
    return Particles(count=10, diameter=diameter, psd=PSD(kind="sieve", file=str(file), unit="um", scale=scale))


@pytest.mark.parametrize("name", ["psd_20-75um.csv", "psd_32-75um.csv"])
def test_sampled_diameters_reproduce_mass_fractions(name):
    """Chi-square on the mass per sieve class of a large sample against the file's fractions.

    Mass per class is a sum of many d³ terms; its sampling variance is estimated from the sample
    (the per-particle mass indicator's variance), so the statistic is approximately χ²(K−1)."""
    table = P.read_sieve_csv(EX / name)
    p = particles(EX / name, scale=1.0)
    rng = np.random.default_rng(7)
    n = 200_000
    d = P.sample_diameters(p, n, rng)
    edges = np.unique(np.concatenate([table.lower, table.upper]))
    assert d.min() >= edges[0] * (1 - 1e-12) and d.max() <= edges[-1] * (1 + 1e-12)
    k = np.clip(np.searchsorted(edges, d, side="right") - 1, 0, len(edges) - 2)
    v = d**3
    total = v.sum()
    # per-particle contribution to class j's mass share: x_ij = v_i 1[k_i=j] / mean(v)
    stat = 0.0
    for j in range(len(table.mass)):
        x = np.where(k == j, v, 0.0) / v.mean() - table.mass[j] * v / v.mean()
        obs = np.sum(np.where(k == j, v, 0.0)) / total
        se = x.std(ddof=1) / math.sqrt(n)
        stat += ((obs - table.mass[j]) / se) ** 2
    dof = len(table.mass) - 1
    assert stat < chi2.ppf(0.999, dof), stat
    # and a wrong distribution fails the same test: uniform number sampling in each class
    wrong = rng.choice(len(table.mass), n, p=table.mass)
    dw = rng.uniform(table.lower[wrong], table.upper[wrong])
    obs_w = np.array([np.sum(dw[wrong == j] ** 3) for j in range(len(table.mass))]) / np.sum(dw**3)
    assert np.max(np.abs(obs_w - table.mass)) > 0.01


def test_number_fractions_formula():
    t = P.read_sieve_csv(EX / "psd_32-75um.csv")
    a, b, w = t.lower, t.upper, t.mass
    f = w * (a**-2 - b**-2) / (2 * (b - a))
    assert np.allclose(t.number, f / f.sum())
    assert abs(t.mass.sum() - 1) < 1e-12


def test_auto_scale_matches_number_mean():
    p = particles(EX / "psd_20-75um.csv", diameter=0.1)
    d = P.sample_diameters(p, 400_000, np.random.default_rng(3))
    assert abs(d.mean() / 0.1 - 1) < 3e-3
    assert abs(P.number_mean_diameter(p) - 0.1) < 1e-12
    lo, hi = P.diameter_bounds(p)
    assert lo <= d.min() and d.max() <= hi
    assert hi / lo == pytest.approx(75 / 20)


def test_fixed_scale_and_mean_volume():
    p = particles(EX / "psd_32-75um.csv", scale=1000.0)  # µm → mm sized
    lo, hi = P.diameter_bounds(p)
    assert lo == pytest.approx(32e-3) and hi == pytest.approx(75e-3)
    d = P.sample_diameters(p, 300_000, np.random.default_rng(5))
    assert P.mean_particle_volume(p) == pytest.approx(np.mean(math.pi / 6 * d**3), rel=5e-3)


def test_lognormal_sampling():
    p = Particles(count=10, diameter=0.05, psd=PSD(kind="lognormal", median=45e-6, gsd=1.3, scale="auto"))
    d = P.sample_diameters(p, 200_000, np.random.default_rng(1))
    assert d.mean() == pytest.approx(0.05, rel=3e-3)
    lo, hi = P.diameter_bounds(p)
    assert lo <= d.min() and d.max() <= hi
    s = P.scale_factor(p)
    assert np.median(d) / s == pytest.approx(45e-6, rel=1e-2)
    assert np.std(np.log(d)) == pytest.approx(math.log(1.3), rel=2e-2)


def test_monodisperse_unchanged():
    p = Particles(count=3, diameter=0.2)
    assert np.all(P.sample_diameters(p, 3, np.random.default_rng(0)) == 0.2)
    assert P.diameter_bounds(p) == (0.2, 0.2)


def write(tmp_path, text, name="bad.csv"):
    f = tmp_path / name
    f.write_text(text)
    return f


def test_fractions_not_summing_to_one(tmp_path):
    f = write(tmp_path, "# c\nlower,upper,mass_fraction\n20,32,0.5\n32,45,0.3\n")
    with pytest.raises(P.PSDError) as e:
        P.read_sieve_csv(f)
    msg = str(e.value)
    assert str(f) in msg and "mass_fraction" in msg and "0.8" in msg and "lines 3-4" in msg


def test_masses_are_normalised(tmp_path):
    f = write(tmp_path, "lower,upper,mass_retained\n20,32,5.0\n32,45,15.0\n")
    t = P.read_sieve_csv(f)
    assert np.allclose(t.mass, [0.25, 0.75])


@pytest.mark.parametrize(
    "text,line,field",
    [
        ("lower,upper\n20,32\n", 1, "mass_fraction"),
        ("lower,mass_fraction\n20,1\n", 1, "upper"),
        ("lower,upper,mass_fraction\n20,32,abc\n", 2, "mass_fraction"),
        ("lower,upper,mass_fraction\n0,32,1\n", 2, "lower"),
        ("lower,upper,mass_fraction\n20,32,0.5\n40,30,0.5\n", 3, "upper"),
    ],
)
def test_bad_files_name_line_and_field(tmp_path, text, line, field):
    f = write(tmp_path, text)
    with pytest.raises(P.PSDError) as e:
        P.read_sieve_csv(f)
    msg = str(e.value)
    assert str(f) in msg and f"line {line}" in msg and field in msg
