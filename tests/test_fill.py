"""Fills that give the requested, settled bed (docs/physics.md): polydisperse insertion waves, a fill
that goes on until every sphere is in and the bed has settled, and the flags in summary.json."""

import numpy as np
import pytest

from hopperflow.engines.native.insertion import make_wave
from hopperflow.model.psd import diameter_bounds, number_mean_diameter
from hopperflow.model.scenario import load_scenario
from hopperflow.workflows.api import run_scenario

PSD_20_75 = "particles.psd={kind='sieve', file='psd_20-75um.csv', unit='um', scale='auto'}"


def poly(*extra):
    """The quick hopper (R = 1 m, D = 0.7 m) with the shipped 20–75 µm powder scaled to a mean
    diameter of 0.1 m (d from 0.06 to 0.23 m, the paper-mini powder cases' spread)."""
    return load_scenario("quick", [PSD_20_75, "protocol.run_time=0.05", "name='poly'", *extra])


def test_polydisperse_wave_is_dense_non_overlapping_and_follows_the_psd():
    s = poly("particles.count=100000")
    rng = np.random.default_rng(3)
    z_lo, z_hi = 0.0, 1.9
    w = make_wave(s, 100000, z_lo, z_hi, rng)
    x, r = w.positions, 0.5 * w.diameters
    R = s.hopper.cylinder_radius
    assert np.all(np.hypot(x[:, 0], x[:, 1]) + r <= R + 1e-12)
    assert np.all(x[:, 2] - r >= z_lo - 1e-12) and np.all(x[:, 2] + r <= z_hi + 1e-12)
    d2 = np.sum((x[:, None, :] - x[None, :, :]) ** 2, axis=2)
    np.fill_diagonal(d2, np.inf)
    assert np.all(np.sqrt(d2) >= (r[:, None] + r[None, :]) * (1 - 1e-12))
    # solid fraction 0.75 × insertion_packing (0.3): a lattice sized for d_max held 0.04
    phi = np.sum(np.pi / 6 * w.diameters**3) / (np.pi * R * R * (z_hi - z_lo))
    assert 0.28 < phi < 0.32, phi
    assert np.mean(w.diameters) == pytest.approx(number_mean_diameter(s.particles), rel=0.03)
    dmin, dmax = diameter_bounds(s.particles)
    assert w.diameters.min() >= dmin and w.diameters.max() <= dmax


def test_polydisperse_fill_inserts_all_and_settles_into_a_random_packing(tmp_path):
    """2000 spheres of the 20–75 µm powder (d_max/d_min = 3.75). The bed at the opening holds all
    of them, has settled, and its packing fraction lies in the range of random packings of such
    mixtures: 0.55 (random loose packing of frictional spheres, Onoda & Liniger, Phys. Rev.
    Lett. 64, 2727 (1990)) to 0.68 (random close packing of polydisperse spheres of this spread,
    ~0.66–0.68: Desmond & Weeks, Phys. Rev. E 90, 022204 (2014); Farr & Groot, J. Chem. Phys.
    131, 244104 (2009)). Before docs/physics.md the same fill inserted 555 of the 2000 spheres."""
    s = poly("particles.count=2000", "protocol.fill_time=1.5")
    sm = run_scenario(s, tmp_path).summary
    assert sm["particles_requested"] == 2000
    assert sm["particles_inserted"] == 2000 and sm["particles_in_bed"] == 2000
    assert sm["bed_settled"] is True and sm["fill_complete"] is True and sm["fill_problem"] == ""
    assert sm["bed_kinetic_energy_per_particle_J"] < sm["settle_threshold_J"]
    assert 0.55 <= sm["packing_fraction"] <= 0.68, sm["packing_fraction"]


def test_a_fill_cut_short_is_marked_in_the_summary(tmp_path):
    """A fill capped before the spheres are in and settled: the summary says so and why."""
    s = poly("particles.count=4000", "protocol.fill_time=0.3", "protocol.max_fill_time=0.3")
    sm = run_scenario(s, tmp_path).summary
    assert sm["particles_inserted"] < 4000
    assert sm["fill_complete"] is False and sm["bed_settled"] is False
    assert f"{sm['particles_in_bed']} of 4000 spheres" in sm["fill_problem"]
    assert "not settled" in sm["fill_problem"]
    assert sm["fill_time_s"] == pytest.approx(0.3, abs=1e-3)


EXTENDED = (
    "particles.count=600",
    "protocol.fill_time=0.4",
    "protocol.max_fill_time=3.0",
    "output.snapshot_interval=0.1",
)


@pytest.fixture(scope="module")
def extended_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("extended")
    return out, run_scenario(poly(*EXTENDED), out).summary


def test_fill_goes_on_past_fill_time_until_settled(extended_run):
    """fill_time too short to insert and settle: the fill goes on (up to max_fill_time) and the
    fill time series is shifted to end at the opening, t = 0."""
    from hopperflow.workflows.runner import read_timeseries

    out, sm = extended_run
    assert sm["fill_complete"] is True, sm["fill_problem"]
    assert 0.4 < sm["fill_time_s"] < 3.0
    t = read_timeseries(out / "fill_timeseries.csv")["time_s"]
    assert t[-1] == pytest.approx(0.0, abs=1e-9) and t[0] == pytest.approx(-sm["fill_time_s"], abs=1e-6)


def test_an_extended_fill_s_snapshots_end_at_the_opening(extended_run):
    """The snapshots of an extended fill are on the fill time series' clock (they end at the
    opening, t = 0), so particles.pvd plays fill then discharge in step order, and each dump's
    ITEM: TIME says the same."""
    from hopperflow.io.particles import read_lammps_dump
    from hopperflow.io.vtk import read_pvd

    out, sm = extended_run
    entries = read_pvd(out / "snapshots" / "particles.pvd")  # in time order
    steps = [int(f.split(".")[1]) for _, f in entries]
    assert steps == sorted(steps) and len(set(steps)) == len(steps)  # time order = step order
    times = [t for t, _ in entries]
    fill = [t for t in times if t < -1e-9]
    assert len(fill) >= 10 and fill[0] == pytest.approx(-sm["fill_time_s"], abs=1e-6)
    assert max(fill) < 0.0 < times[-1] and sum(abs(t) < 1e-9 for t in times) <= 1
    for t, f in entries:
        dump = read_lammps_dump(out / "snapshots" / f.replace(".vtu", ".dump"))
        assert dump.time == pytest.approx(t, abs=1e-8), f


class _Interrupt:
    def __init__(self, after):
        self.after, self.calls = after, 0

    def update(self, **kw):
        self.calls += 1
        if self.calls == self.after:
            raise KeyboardInterrupt


def test_a_run_interrupted_in_the_extended_fill_resumes_bit_for_bit(extended_run, tmp_path):
    out, sm = extended_run
    s = poly(*EXTENDED, "output.checkpoint_interval=0.000001")
    with pytest.raises(KeyboardInterrupt):  # 8 samples of nominal fill, then 4 of the extension
        run_scenario(s, tmp_path, progress=_Interrupt(12))
    assert (tmp_path / "checkpoint.npz").exists() and not (tmp_path / "summary.json").exists()
    sm2 = run_scenario(s, tmp_path).summary
    for f in ("fill_timeseries.csv", "timeseries.csv", "snapshots/particles.pvd"):
        assert (tmp_path / f).read_text() == (out / f).read_text(), f
    assert sm2["fill_time_s"] == sm["fill_time_s"] and sm2["fill_problem"] == sm["fill_problem"]


def test_max_fill_time_below_fill_time_is_refused():
    from hopperflow.model.scenario import ScenarioError

    with pytest.raises(ScenarioError, match="max_fill_time = 1 s must be >= protocol.fill_time = 2 s"):
        load_scenario("quick", ["protocol.max_fill_time=1.0"])


def test_a_full_hopper_is_not_a_fill_problem(tmp_path):
    """More spheres requested than the hopper holds: the fill stops when the settled bed leaves no
    room, the summary says the hopper is full, and the bed (the hopper filled to the top, like
    the D/d = 5 and 8 cases of the paper-mini study) is not flagged."""
    s = load_scenario(
        "quick",
        [
            "particles.count=2000",
            "particles.diameter=0.15",
            "hopper.cylinder_radius=0.6",
            "hopper.cone_height=0.4",
            "hopper.outlet_diameter=0.5",
            "hopper.outlet_length=0.1",
            "hopper.cylinder_height=1.0",
            "protocol.fill_time=1.0",
            "protocol.run_time=0.05",
        ],
    )
    sm = run_scenario(s, tmp_path).summary
    assert sm["particles_inserted"] < 2000
    assert sm["hopper_full"] is True and sm["bed_settled"] is True
    assert sm["fill_problem"] == "" and sm["fill_complete"] is True
