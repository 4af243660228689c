"""Fields from the LAMMPS engine (docs/fields.md, part 7): its deck dumps the bed's contacts at the
opening (engines/lammps/fields.py) and hopperflow computes the fields from them; the fields of
the same bed from the two engines agree."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(importlib.util.find_spec("lammps") is None, reason="LAMMPS (lammps[mpi]) not installed"),
]

from hopperflow.io.particles import ParticleSet, load_bed  # noqa: E402
from hopperflow.model.scenario import load_scenario  # noqa: E402
from hopperflow.workflows.api import run_scenario  # noqa: E402

BASE = [
    "particles.count=400",
    "protocol.fill_time=1.0",
    "hopper.cylinder_radius=0.5",
    "hopper.cylinder_height=1.5",
    "hopper.outlet_diameter=0.5",
    "output.fields=true",
]


def test_deck_dumps_the_contacts_only_with_fields(tmp_path):
    from hopperflow.engines.lammps.deck import write_deck

    on = write_deck(load_scenario("quick", BASE), tmp_path / "on").path.read_text()
    off = write_deck(load_scenario("quick", BASE[:-1]), tmp_path / "off").path.read_text()
    assert "compute hf_pl all pair/local fx fy fz" in on and "region hopper contacts" in on
    assert "hf_pl" not in off and "region hopper contacts" not in off and "NULL contacts" not in off
    # the discharge's dumps come after the opening (the cap's fix is gone: only the region's array)
    assert on.index("dump hf_da all custom") > on.index("unfix cap") and "hf_d" not in off
    assert "f_cap" not in on[on.index("unfix cap") :]


@pytest.fixture(scope="module")
def native_bed(tmp_path_factory):
    """A native fill of 400 spheres: its summary and its bed with the velocities and contact
    histories dropped, so that both engines start from the same state."""
    d = tmp_path_factory.mktemp("fill")
    # one thread: the bed (and its 1 % force balance at the end of this short fill) the same
    # whatever the machine's core count
    native = run_scenario(
        load_scenario("quick", BASE + ["protocol.run_time=0.1", "engine.threads=1"]), d / "fill", resume=False
    )
    b = load_bed(d / "fill" / "bed.npz")
    return native.summary, ParticleSet(b.positions, b.diameters, b.densities)


def test_native_and_lammps_fields_of_the_same_bed_agree(tmp_path, native_bed):
    """A native bed (histories and velocities dropped, so that both engines start from the same
    state) run from by both engines: the fields of the bed at the opening agree within 3 % (of
    each field's largest magnitude), and so do the force balances."""
    summary, bed = native_bed
    assert summary["static_force_balance"]["imbalance"] == pytest.approx(0.0, abs=0.01)
    out = {}
    summaries = {}
    for eng in ("native", "lammps"):
        s = load_scenario("quick", BASE + ["protocol.run_time=0.05", f"engine.name={eng}"])
        r = run_scenario(s, tmp_path / eng, resume=False, from_bed=bed)
        summaries[eng] = r.summary
        out[eng] = np.load(tmp_path / eng / "fields" / "fill_end.npz")
    a, c = out["native"], out["lammps"]
    for k in ("phi", "vz", "sigma_rr", "sigma_zz", "sigma_rz", "sigma_tt", "rho"):
        scale = float(np.abs(a[k]).max()) or 1.0
        assert float(np.abs(a[k] - c[k]).max()) <= 0.03 * scale, k
    assert float(np.abs(a["sigma_zz"]).max()) > 1000.0  # a loaded bed, not two empty grids
    fa, fc = summaries["native"]["static_force_balance"], summaries["lammps"]["static_force_balance"]
    for k in ("weight_N", "walls_z_N", "bottom_z_N"):
        assert fc[k] == pytest.approx(fa[k], rel=0.03)
    assert (tmp_path / "lammps" / "wall_stress_fill_end.csv").exists()


def _v0_samples(run_dir, s) -> np.ndarray:
    """v₀/√(gD) of each field sample's orifice profile (the same fit as the summary's)."""
    from hopperflow.measure.fields_run import fit_orifice_profile

    z = np.load(run_dir / "fields" / "orifice_samples.npz")
    h = s.hopper
    v0 = [fit_orifice_profile(z["r"], vz, h.outlet_radius)[0] for vz in z["vz"]]
    return np.array(v0) / np.sqrt(9.81 * h.outlet_diameter)


def test_native_and_lammps_discharge_fields_agree(tmp_path, native_bed):
    """The discharge from the same bed on both engines (1 s, two windows, a field sample at every
    row): the same files with the same columns and grids; at the opening's row (the same state on
    both) p_outlet agrees to 1e-6 (3e-10 measured) and the wall force within 1 % (0.11 %: the
    junction's vertex, below); on LAMMPS the CG mass of each window is the mean mass of the spheres
    on the grid within 1 % (0.2 % measured) and the orifice identity holds within 3 % (0.988);
    v₀/√(gD) of the two engines agree within 3 standard errors of the per-sample fits (measured:
    native 0.846, LAMMPS 0.833, σ of the difference 0.066; the flows part after the first steps,
    so only statistics can be compared)."""
    import csv
    import json

    from hopperflow.engines.lammps.fields import DISCHARGE_ATOMS, frames

    _, bed = native_bed
    runs, scen = {}, {}
    more = ["protocol.run_time=1.0", "output.fields_window=0.5", "output.fields_interval=0.05"]
    for eng in ("native", "lammps"):
        scen[eng] = load_scenario("quick", BASE + more + [f"engine.name={eng}"])
        run_scenario(scen[eng], tmp_path / eng, resume=False, from_bed=bed)
        runs[eng] = json.loads((tmp_path / eng / "summary.json").read_text())
    nat, lam = tmp_path / "native", tmp_path / "lammps"
    windows = ("discharge_0_0.5", "discharge_0.5_1")
    for w in windows:
        a, c = np.load(nat / "fields" / f"{w}.npz"), np.load(lam / "fields" / f"{w}.npz")
        assert set(a.files) == set(c.files)
        assert np.array_equal(a["r"], c["r"]) and np.array_equal(a["z"], c["z"])
        assert float(c["vz"].min()) < -0.5  # the spheres fall through the outlet
        for d in (nat, lam):
            assert (d / "fields" / f"{w}.vtu").stat().st_size > 0
            assert (d / f"wall_stress_{w}.csv").read_text().splitlines()[0] == "s_m,r_m,z_m,sigma_n_Pa,tau_Pa"
    # orifice.csv: the same columns and radii
    on, ol = (list(csv.reader(open(d / "orifice.csv"))) for d in (nat, lam))
    assert on[0] == ol[0] == ["r_m", "vz_m_s", "phi"] and [r[0] for r in on] == [r[0] for r in ol]
    # the time series: the same columns; at the opening (the same bed, cap removed) the same values
    tn = np.genfromtxt(nat / "timeseries.csv", delimiter=",", names=True)
    tl = np.genfromtxt(lam / "timeseries.csv", delimiter=",", names=True)
    assert tn.dtype.names == tl.dtype.names and tl.dtype.names[-2:] == ("wall_force_z_N", "p_outlet_Pa")
    for k in ("wall_force_z_N", "p_outlet_Pa"):
        assert np.all(np.isfinite(tl[k])) and np.all(np.isfinite(tn[k]))
    assert tl["p_outlet_Pa"][0] == pytest.approx(tn["p_outlet_Pa"][0], rel=1e-6)
    # the walls: LAMMPS gives a sphere at the cone-pipe junction the vertex contact twice (the open
    # edges of both regions), native once (its Rim): 0.11 % of the total here
    assert tl["wall_force_z_N"][0] == pytest.approx(tn["wall_force_z_N"][0], rel=0.01)
    assert tl["wall_force_z_N"][0] < 0 and tl["p_outlet_Pa"][0] > 0
    # LAMMPS's columns come from the outlet slab and the force sums (fields._replay); at every row
    # (each a full frame here: a field sample at every row) p_outlet is the recorder's own
    # row_values of the frame's ContactSample to the CSV's 10 digits; the wall force is the walls'
    # share of the frame's total forces, −(Σ fz + g Σ m), to the dump's 12 digits, and differs
    # from the sum of the frame's wall contacts (the restored second ones included) within 1 %
    # (0.39 % measured): a restored contact carries its pairs' damping term at the end-of-step
    # velocities of pair/local, the total force the step's own
    from hopperflow.engines.lammps.fields import DISCHARGE_CONTACTS, _paired, _sample_from, _State
    from hopperflow.engines.lammps.resolved import deck_setup
    from hopperflow.measure.fields_run import FieldRecorder

    setup = deck_setup(scen["lammps"])
    rec = FieldRecorder(setup, None)
    dt_l = runs["lammps"]["engine_info"]["timestep_s"]
    checked = 0
    for step, cols, a, pc in _paired(lam / "lammps", DISCHARGE_ATOMS, DISCHARGE_CONTACTS):
        k = {n: q for q, n in enumerate(cols)}
        x, v = a[:, [k["x"], k["y"], k["z"]]], a[:, [k["vx"], k["vy"], k["vz"]]]
        st = _State(step * dt_l, x, v, a[:, k["radius"]].copy(), a[:, k["mass"]].copy(), setup.walls)
        c = _sample_from(a[:, k["id"]], x, setup.walls, pc, a, [(k["f_walls[1]"], False)], radii=st.rad, masses=st.mass)
        want = rec.row_values(st, c)
        row = int(np.argmin(np.abs(tl["time_s"] - step * dt_l)))
        assert tl["p_outlet_Pa"][row] == pytest.approx(want["p_outlet_Pa"], rel=1e-9, abs=1e-6), step
        total = -(float(a[:, k["fz"]].sum()) + 9.81 * float(st.mass.sum()))
        assert tl["wall_force_z_N"][row] == pytest.approx(total, rel=1e-9, abs=1e-6), step
        assert tl["wall_force_z_N"][row] == pytest.approx(want["wall_force_z_N"], rel=0.01), step
        checked += 1
    assert checked == len(tl["time_s"])
    # the summaries: the same keys; the same flow pattern
    sn, sl = runs["native"], runs["lammps"]
    assert set(sl["orifice"]) == set(sn["orifice"]) and "error" not in sl["orifice"]
    assert [w["window"] for w in sl["flow_pattern"]["windows"]] == list(windows)
    assert sl["flow_pattern"]["pattern"] == sn["flow_pattern"]["pattern"]
    # LAMMPS on its own: the CG mass of a window = the mean mass of the spheres on the grid (their
    # centres above its lowest row) over the window's samples, from the dumps the fields came from
    s = scen["lammps"]
    dt = sl["engine_info"]["timestep_s"]
    for w in windows:
        f = np.load(lam / "fields" / f"{w}.npz")
        r, z = f["r"], f["z"]
        g = r[1] - r[0]
        area = 2 * np.pi * r * g
        area[0] = np.pi * (g / 2) ** 2
        cg = float(np.sum(f["rho"] * area[:, None] * (z[1] - z[0])))
        held = []
        for step, cols, a in frames(lam / "lammps" / DISCHARGE_ATOMS):
            if float(f["t_first"]) - 1e-9 <= step * dt <= float(f["t_last"]) + 1e-9:
                held.append(float(a[a[:, cols.index("z")] >= z[0], cols.index("mass")].sum()))
        assert len(held) == int(f["samples"]) >= 5
        assert cg == pytest.approx(np.mean(held), rel=0.01), w
    o = sl["orifice"]
    assert o["cg_mass_flux_kg_s"] + o["pipe_storage_kg_s"] == pytest.approx(o["measured_flow_rate_kg_s"], rel=0.03)
    # v0/sqrt(gD): within 3 standard errors of the difference (one sample per row, 0.05 s apart,
    # about a sphere's transit time through the outlet plane: treated as independent)
    vn, vl = _v0_samples(nat, scen["native"]), _v0_samples(lam, s)
    assert len(vn) >= 15 and len(vl) >= 15
    sigma = float(np.hypot(vn.std(ddof=1) / np.sqrt(len(vn)), vl.std(ddof=1) / np.sqrt(len(vl))))
    a, c = sn["orifice"]["v0_over_sqrt_gD"], o["v0_over_sqrt_gD"]
    assert 0.3 < a < 3.0 and 0.3 < c < 3.0
    assert abs(a - c) <= 3.0 * sigma, (a, c, sigma)
    # the figures (drawn by `hopperflow analyze RUN`) and analyze's outlet pressure, as for a native run
    from typer.testing import CliRunner

    from hopperflow.cli import app

    res = CliRunner().invoke(app, ["analyze", str(lam)])
    assert res.exit_code == 0, res.output
    for png in ("map_discharge_0_0.5", "orifice", "outlet_pressure", "wall_stress"):
        assert (lam / "fields" / f"{png}.png").stat().st_size > 1000, png
    from hopperflow.analysis import analyze

    case = analyze(lam).results.cases[0]
    assert case.outlet_pressure_fraction is not None and case.outlet_pressure_fraction > 0


def test_lammps_fill_contacts_are_complete_and_balance_the_weight(tmp_path):
    """A LAMMPS fill (settled: KE/n < 1e-5 J): every atom's contacts as hopperflow reads them
    (pairs with their tangential part, the region's and the cap's wall contacts, the region's
    second contacts restored) plus its weight are LAMMPS's own total force on it (to 1e-6 of the
    largest contact force; 1e-9 N measured); the static force balance holds within 1 % (0.3 %
    measured; without the pairs' tangential part and the second contacts it was 2.5 % off); the
    fill's time series gets the two columns, its last row's wall force −(weight) within 2 %."""
    from hopperflow.engines.lammps.fields import WALLS, _table, read_contacts
    from hopperflow.engines.lammps.resolved import deck_setup
    from hopperflow.io.particles import read_lammps_dump

    s = load_scenario(
        "quick", BASE + ["protocol.run_time=0.05", "protocol.settle_kinetic_energy=1e-5", "engine.name=lammps"]
    )
    r = run_scenario(s, tmp_path / "run", resume=False)
    bal = r.summary["static_force_balance"]
    assert bal["walls_z_N"] + bal["bottom_z_N"] == pytest.approx(bal["weight_N"], rel=0.01)
    wd = tmp_path / "run" / "lammps"
    bed = read_lammps_dump(wd / "bed.dump")
    p = bed.particles
    model = deck_setup(s).walls
    c = read_contacts(wd, np.asarray(bed.ids), p.positions, model, 0.5 * p.diameters, p.masses)
    cols, wa = _table(wd / WALLS)
    f_lmp = wa[:, [cols.index("fx"), cols.index("fy"), cols.index("fz")]]
    f = np.zeros_like(p.positions)
    np.add.at(f, c.pair_i, c.pair_f)
    np.add.at(f, c.pair_j, -c.pair_f)
    np.add.at(f, c.wall_i, c.wall_f)
    f[:, 2] -= p.masses * 9.81
    scale = float(np.abs(c.pair_f).max())
    assert float(np.abs(f - f_lmp).max()) <= 1e-6 * scale
    # a frictional bed: the tangential parts are there (some at the Coulomb limit)
    b = c.pair_b / np.linalg.norm(c.pair_b, axis=1, keepdims=True)
    fn = np.sum(c.pair_f * b, axis=1)
    ft = np.linalg.norm(c.pair_f - fn[:, None] * b, axis=1)
    assert float(np.max(ft / np.maximum(fn, 1e-12))) == pytest.approx(s.material.friction, rel=1e-6)
    fill = np.genfromtxt(tmp_path / "run" / "fill_timeseries.csv", delimiter=",", names=True)
    assert fill.dtype.names[-2:] == ("wall_force_z_N", "p_outlet_Pa")
    assert np.all(np.isfinite(fill["wall_force_z_N"])) and np.all(np.isfinite(fill["p_outlet_Pa"]))
    assert fill["wall_force_z_N"][-1] == pytest.approx(-bal["weight_N"], rel=0.02)
