"""The lab's vessels (issue 20, item 1) and their results (item 4): ``flat``, ``hall`` (ASTM B213),
``carney`` (ASTM B964) and ``profile`` — their fields, geometry against closed forms, bad input,
the kernels' and the LAMMPS engine's walls, a real native discharge through a small funnel, and
the flow time in s/50 g (summary.json, analyze, the lab-style table, the report)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hopperflow.analysis.funnel import flow_time_per_50g, funnel_fields
from hopperflow.engines.lammps.walls import wall_regions
from hopperflow.model import geometry as G
from hopperflow.model import walls as K
from hopperflow.model.scenario import ScenarioError, from_dict, load_scenario
from hopperflow.model.vessels import vessel_names, vessel_walls
from hopperflow.model.vessels.funnel import CARNEY_ORIFICE_M, HALL_ORIFICE_M, THROAT_LENGTH_M
from hopperflow.present.funnel import funnel_section, lab_rows, lab_table, powder_name

FINE = {"particles": {"diameter": 0.3e-3, "count": 100}}


def scen(hopper: dict, **sections):
    return from_dict({**FINE, **sections, "hopper": hopper})


# --------------------------------------------------------------------------- fields and geometry


def test_the_funnels_carry_the_standards_dimensions():
    h = scen({"shape": "hall"}).hopper
    assert h.outlet_diameter == HALL_ORIFICE_M == 2.5e-3 and h.outlet_length == THROAT_LENGTH_M == 3.2e-3
    assert h.cone_angle == 60.0
    # the 60° included angle: the cone's wall makes 30° with the axis
    assert math.degrees(math.atan((h.cylinder_radius - h.outlet_radius) / h.cone_height)) == pytest.approx(30.0)
    c = scen({"shape": "carney"}).hopper
    assert c.outlet_diameter == CARNEY_ORIFICE_M == 5.0e-3 and c.cone_angle == 60.0
    # a field given wins over the standard's value, the cone height follows the angle
    w = scen({"shape": "hall", "cylinder_radius": 0.01}).hopper
    assert w.cone_height == pytest.approx((0.01 - 1.25e-3) / math.tan(math.radians(30.0)))
    assert {"flat", "hall", "carney", "profile"} <= set(vessel_names())


def test_funnel_volume_and_radius_against_the_cone():
    h = scen({"shape": "hall"}).hopper
    R, r, L, H = h.cylinder_radius, h.outlet_radius, h.outlet_length, h.cylinder_height
    t = math.tan(math.radians(30.0))
    # the cone between orifice and rim = the cone to the apex minus the apex cone below the
    # orifice: π/(3 tan θ) (R³ − r³)
    cone = math.pi / (3.0 * t) * (R**3 - r**3)
    assert G.volume_below(h, 0.0) - G.volume_below(h, -h.cone_height) == pytest.approx(cone, rel=1e-12)
    assert G.total_volume(h) == pytest.approx(math.pi * r * r * L + cone + math.pi * R * R * H, rel=1e-12)
    # r(z) = r + (z − z_c) tan θ in the cone, r in the throat, R in the fill column
    for f in (0.1, 0.5, 0.9):
        z = -h.cone_height * (1 - f)
        assert G.wall_radius_at(h, z) == pytest.approx(r + f * h.cone_height * t, rel=1e-12)
    assert G.wall_radius_at(h, h.z_exit + 0.5 * L) == pytest.approx(r)
    assert G.wall_radius_at(h, 0.5 * H) == pytest.approx(R)
    assert h.z_exit == pytest.approx(-(h.cone_height + L))


def test_the_outline_geometry_equals_the_conical_closed_forms():
    h = load_scenario("quick").hopper
    out = vessel_walls(h).outline
    for z in np.linspace(h.z_exit, h.cylinder_height, 17):
        assert G.outline_volume_below(out, z) == pytest.approx(G.volume_below(h, z), rel=1e-12, abs=1e-15)
        if abs(z + h.cone_height) > 1e-9:
            assert G.outline_radius_at(out, z) == pytest.approx(G.wall_radius_at(h, z), rel=1e-12)


def test_flat_silo():
    h = scen({"shape": "flat", "cylinder_radius": 0.02, "cylinder_height": 0.03, "outlet_diameter": 4e-3}).hopper
    assert h.cone_height == 0.0 and h.outlet_length == 0.0 and h.z_exit == 0.0
    assert G.volume_below(h, 0.01) == pytest.approx(math.pi * 0.02**2 * 0.01, rel=1e-12)
    model = vessel_walls(h)
    assert {"flat_bottom", "cylinder", "bottom_cap", "top_cover"} <= set(model.names)
    assert model.outline[0] == (2e-3, 0.0)
    with pytest.raises(ScenarioError, match="hopper.cone_height = 0.01 m: a flat-bottomed silo"):
        scen({"shape": "flat", "cone_height": 0.01})


PROFILE = [[0.002, -0.03], [0.006, -0.02], [0.006, -0.01], [0.01, -0.005], [0.01, 0.02]]


def test_profile_vessel_fields_volume_and_round_trip():
    s = scen({"shape": "profile", "profile": PROFILE})
    h = s.hopper
    # z = 0 at the foot of the fill cylinder (-0.005): the derived hopper fields
    assert h.cylinder_radius == 0.01 and h.cylinder_height == pytest.approx(0.025)
    assert h.outlet_diameter == 0.004 and h.cone_height == pytest.approx(0.025) and h.outlet_length == 0.0
    assert h.z_exit == pytest.approx(-0.025)
    pts = [(r, z + 0.005) for r, z in PROFILE]
    np.testing.assert_allclose(vessel_walls(h).outline, pts, rtol=0, atol=1e-15)
    frusta = sum(math.pi * (zb - za) * (ra * ra + ra * rb + rb * rb) / 3.0 for (ra, za), (rb, zb) in zip(pts, pts[1:]))
    assert G.total_volume(h) == pytest.approx(frusta, rel=1e-12)
    assert G.wall_radius_at(h, -0.02) == pytest.approx(0.004)  # halfway up the lower cone
    assert G.box_bounds(h)[2, 0] == pytest.approx(-0.025 - h.box_margin)
    # the resolved scenario reads back as itself (the derived fields agree with the points)
    assert from_dict(s.to_dict()) == s
    # the conical default's scenario.toml is unchanged by the new fields
    assert not {"cone_angle", "profile", "profile_file"} & set(load_scenario("quick").to_dict()["hopper"])


def test_profile_from_a_csv_relative_to_the_scenario(tmp_path):
    (tmp_path / "wall.csv").write_text("r_m,z_m\n" + "\n".join(f"{r},{z}" for r, z in PROFILE) + "\n")
    (tmp_path / "s.toml").write_text(
        'name = "p"\n[hopper]\nshape = "profile"\nprofile_file = "wall.csv"\n'
        "[particles]\ndiameter = 3e-4\ncount = 100\n"
    )
    h = load_scenario(tmp_path / "s.toml").hopper
    assert [list(p) for p in h.profile] == PROFILE
    (tmp_path / "bad.csv").write_text("r,z\n0.002,-0.03\n0.006,oops\n")
    with pytest.raises(ScenarioError, match="line 3: expected two numbers"):
        scen({"shape": "profile", "profile_file": str(tmp_path / "bad.csv")})


@pytest.mark.parametrize(
    ("profile", "reason"),
    [
        ([[0.002, -0.03], [0.01, 0.0], [0.012, 0.02]], "last segment .* is not vertical"),
        ([[0.0, -0.03], [0.01, 0.0], [0.01, 0.02]], "point 0 has r = 0 m"),
        ([[0.002, -0.03], [0.01, 0.0], [0.008, -0.01], [0.01, 0.02]], "z falls from 0 to -0.01 m"),
        ([[0.002, 0.0], [0.008, 0.0], [0.004, 0.0], [0.01, 0.0], [0.01, 0.02]], "fold back|crosses itself"),
        ([[0.002, -0.03], [0.02, -0.01], [0.01, 0.0], [0.01, 0.02]], "wider than the fill cylinder"),
        ([[0.01, -0.03], [0.01, 0.02]], "open tube"),
        ([[0.002, -0.03], [0.002, -0.03], [0.01, 0.0], [0.01, 0.02]], "coincide"),
        ([[0.002, -0.03]], "at least 2"),
    ],
)
def test_a_profile_that_is_not_a_closed_vessel_is_refused(profile, reason):
    with pytest.raises(ScenarioError, match=f"hopper.profile: .*{reason}"):
        scen({"shape": "profile", "profile": profile})


def test_bad_vessel_input_names_the_field():
    with pytest.raises(ScenarioError, match="hopper.shape.*'hall'.*'profile'"):
        scen({"shape": "hal"})
    with pytest.raises(ScenarioError, match="hopper.shape = 'profile' needs hopper.profile"):
        scen({"shape": "profile"})
    with pytest.raises(ScenarioError, match="hopper.cone_height = 0.01 m disagrees with hopper.cone_angle = 60"):
        scen({"shape": "hall", "cone_height": 0.01})
    with pytest.raises(ScenarioError, match="hopper.cone_angle = 190 degrees"):
        scen({"shape": "hall", "cone_angle": 190.0})
    with pytest.raises(ScenarioError, match="hopper.cylinder_radius = 0.5 m disagrees with hopper.profile"):
        scen({"shape": "profile", "profile": PROFILE, "cylinder_radius": 0.5})


def test_an_orifice_not_wider_than_the_largest_particle_is_refused():
    with pytest.raises(ScenarioError, match=r"hopper.outlet_diameter = 0.0025 m .*particles.diameter = 0.003 m"):
        from_dict({"hopper": {"shape": "hall"}, "particles": {"diameter": 3e-3}})
    # a PSD: its largest sphere, not its mean, must pass the orifice
    psd = {"kind": "lognormal", "median": 1e-3, "gsd": 1.5, "max_diameter": 3e-3, "scale": 1.0}
    with pytest.raises(ScenarioError, match=r"cannot pass the largest particle \(particles.psd: d_max = 0.003 m\)"):
        from_dict({"hopper": {"shape": "hall"}, "particles": {"diameter": 1e-3, "psd": psd}})
    from_dict({"hopper": {"shape": "carney"}, "particles": {"diameter": 1e-3, "psd": psd}})  # 5 mm passes


# --------------------------------------------------------------------------- every engine's walls


@pytest.mark.parametrize(
    "hopper",
    [{"shape": "hall"}, {"shape": "carney"}, {"shape": "flat", "outlet_diameter": 4e-3, "cylinder_radius": 0.02}],
)
def test_kernel_gap_equals_the_elements_gap(hopper):
    """Every element of each vessel packs into a kind the kernels know, and the kernels' gap (the
    function the native and GPU engines compile) equals the NumPy gap of the element."""
    h = scen(hopper).hopper
    model = vessel_walls(h)
    ws = model.pack()
    assert set(ws.elements[:, K.W_TYPE]) <= set(K.ELEMENT_KINDS)
    rng = np.random.default_rng(3)
    R = h.cylinder_radius
    pts = np.column_stack(
        [rng.uniform(-R, R, 200), rng.uniform(-R, R, 200), rng.uniform(h.z_exit, h.cylinder_height, 200)]
    )
    r = 0.2 * h.outlet_radius
    for e, el in enumerate(model.elements):
        valid, gap, normal = el.gap(pts[:, 0], pts[:, 1], pts[:, 2], r)
        for k in range(len(pts)):
            ok, g, nx, ny, nz = K._wall_gap(ws.elements, e, *pts[k], r)
            assert ok == valid[k]
            if ok:
                assert g == pytest.approx(gap[k], abs=1e-12)
                np.testing.assert_allclose([nx, ny, nz], normal[k], atol=1e-12)


def test_a_sphere_resting_on_the_hall_cone_touches_it():
    h = scen({"shape": "hall"}).hopper
    model = vessel_walls(h)
    t, rad = math.tan(math.radians(30.0)), 1e-3
    z = -0.5 * h.cone_height
    rw = h.outlet_radius + 0.5 * h.cone_height * t  # wall radius at z
    # a sphere whose surface touches the cone: its centre one radius inside along the inward normal
    # (−cos 30°, +sin 30°) of the wall in the meridian plane
    x, zc = rw - rad * math.cos(math.radians(30.0)), z + rad * math.sin(math.radians(30.0))
    valid, gap, _ = model.element("cone").gap(np.array([x]), np.array([0.0]), np.array([zc]), rad)
    assert valid[0] and gap[0] == pytest.approx(0.0, abs=1e-15)


def test_the_lammps_translation_of_each_vessel():
    hall = vessel_walls(scen({"shape": "hall"}).hopper)
    h = scen({"shape": "hall"}).hopper
    lines = wall_regions(hall)
    assert lines[1] == (
        f"region w_cone cone z 0 0 {h.outlet_radius:.12g} {h.cylinder_radius:.12g} {-h.cone_height:.12g} 0 "
        "side in units box open 1 open 2"
    )
    assert lines[-1] == "region hopper union 3 w_cyl w_cone w_pipe"
    prof = wall_regions(vessel_walls(scen({"shape": "profile", "profile": PROFILE}).hopper))
    assert prof[-1] == "region hopper union 4 w_cyl w_1 w_2 w_3"
    assert prof[2] == "region w_2 cylinder z 0 0 0.006 -0.015 -0.005 side in units box open 1 open 2"
    flat = wall_regions(vessel_walls(scen({"shape": "flat", "outlet_diameter": 4e-3, "cylinder_radius": 0.02}).hopper))
    assert flat[-1] == "region hopper union 2 w_cyl w_cone"


def test_a_lammps_deck_is_written_for_the_funnel(tmp_path):
    pytest.importorskip("lammps")
    from hopperflow.engines.lammps.deck import _wall_regions
    from hopperflow.model.setup import resolve

    s = resolve(scen({"shape": "hall"}))
    assert _wall_regions(s)[-1] == "region hopper union 3 w_cyl w_cone w_pipe"


# --------------------------------------------------------------------------- flow time s/50 g


def test_flow_time_from_the_steady_rate():
    t, err = flow_time_per_50g(0.5e-3, 0.05e-3)
    assert t == pytest.approx(0.05 / 0.5e-3) and err == pytest.approx(0.05 * 0.05e-3 / 0.5e-3**2)
    assert flow_time_per_50g(0.0, None) == (None, None)
    f = funnel_fields("hall", "steady", 1e-3, 1e-4)
    assert f["funnel"] == "Hall (ASTM B213)" and f["flow_time_s_per_50g"] == pytest.approx(50.0)
    assert f["flow_time_s_per_50g_err"] == pytest.approx(5.0)
    clog = funnel_fields("carney", "clogged", None, None)
    assert clog["flow_time_s_per_50g"] is None and clog["flow_time_s_per_50g_err"] is None
    assert "clogged" in clog["flow_time_note"]
    assert funnel_fields("hall", "decaying", 1e-3, 1e-4)["flow_time_s_per_50g"] is None
    assert funnel_fields("conical", "steady", 1e-3, 1e-4) == {} and funnel_fields(None, "steady", 1.0, 0.1) == {}


def _case(label, dev, t, err, rho=1500.0, regime="steady"):
    return {
        "label": label,
        "psd_label": "32-75um",
        "funnel": dict(hall="Hall (ASTM B213)", carney="Carney (ASTM B964)")[dev],
        "flow_time_s_per_50g": t,
        "flow_time_s_per_50g_err": err,
        "bulk_density_kg_m3": rho,
        "regime": regime,
    }


def test_the_lab_table_groups_devices_and_seeds():
    assert powder_name("32-75um_dry_hall-s2") == "32-75um_dry" and powder_name("carney-fine") == "fine"
    cases = [
        _case("32-75um_dry_hall-s1", "hall", 30.0, 1.0),
        _case("32-75um_dry_hall-s2", "hall", 34.0, 1.0),
        _case("32-75um_dry_carney-s1", "carney", 8.0, 0.5, rho=1700.0),
        _case("20-75um_wet_hall-s1", "hall", None, None, regime="clogged"),
        {"label": "conical", "regime": "steady"},
    ]
    rows = {r["powder"]: r for r in lab_rows(cases)}
    assert set(rows) == {"32-75um_dry", "20-75um_wet"}
    dry = rows["32-75um_dry"]
    # two seeds of one powder and device: their mean ± the standard error of the mean
    assert dry["hall"] == pytest.approx((32.0, 2.0)) and dry["carney"] == (8.0, 0.5)
    assert dry["n_hall"] == 2 and dry["bulk_density_g_cm3"] == pytest.approx(1.5 * 2 / 3 + 1.7 / 3)
    assert rows["20-75um_wet"]["hall"] == "no flow" and rows["20-75um_wet"]["carney"] is None
    # two seeds of one powder and device: their mean ± the standard error of the mean
    tab = lab_table(cases)
    assert tab is not None and tab["headers"][2:4] == ["Hall [s/50 g]", "Carney [s/50 g]"]
    assert lab_table([{"label": "x", "regime": "steady"}]) is None

    class Doc:
        def __init__(self):
            self.out = []

        def h2(self, t):
            self.out.append(t)

        def table(self, head, rows):
            self.out.append((head, rows))

        def p(self, t):
            self.out.append(t)

    doc = Doc()
    funnel_section(doc, cases)
    assert doc.out[0].startswith("Funnels")
    assert ["32-75um_dry", "32-75um", "32.0 ± 2.00", "8.00 ± 0.500", "1.57"] in doc.out[1][1]


# --------------------------------------------------------------------------- a real discharge


FUNNEL_RUN = {
    "name": "funnel_lab",
    "hopper": {"shape": "hall", "cylinder_radius": 6e-3, "cylinder_height": 8e-3, "box_margin": 2e-3},
    "particles": {"count": 300, "diameter": 0.5e-3, "density": 3000.0},
    "material": {"youngs_modulus": 1e6},
    "protocol": {"fill_time": 0.15, "run_time": 0.5, "clog_time": 0.1},
    "output": {"sample_interval": 0.005, "vtk": False, "lammps_dump": False},
    "engine": {"threads": 1},
}


@pytest.mark.slow
def test_a_small_hall_funnel_fills_and_discharges(tmp_path):
    """300 spheres of 0.5 mm (D/d = 5) poured into a Hall funnel (narrowed to a 6 mm rim, E =
    1 MPa for a longer time step) run out through its 2.5 mm orifice; the summary gives the flow
    time from the steady rate it measured."""
    import json

    from hopperflow.workflows.api import run_scenario

    s = from_dict(FUNNEL_RUN)
    res = run_scenario(s, tmp_path / "run")
    sm = res.summary
    assert sm["particles_inserted"] == 300 and sm["discharged_mass_kg"] == pytest.approx(sm["bed_mass_kg"])
    assert sm["regime"] == "steady" and sm["stop_reason"] == "empty"
    assert sm["flow_time_s_per_50g"] == pytest.approx(0.050 / sm["steady_flow_rate_kg_s"])
    assert sm["flow_time_s_per_50g_err"] == pytest.approx(
        0.050 * sm["steady_flow_rate_err_kg_s"] / sm["steady_flow_rate_kg_s"] ** 2
    )
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["funnel"] == "Hall (ASTM B213)"
    from hopperflow.analysis.runs import analyze_run

    rec = analyze_run(tmp_path / "run").to_dict()
    assert rec["flow_time_s_per_50g"] == pytest.approx(0.050 / rec["steady_flow_rate_kg_s"])
    # the LAMMPS engine runs the same funnel (its walls: region cone/cylinder translation) and
    # measures the same steady rate within the two runs' errors
    pytest.importorskip("lammps")
    lmp = run_scenario(from_dict({**FUNNEL_RUN, "engine": {"name": "lammps"}}), tmp_path / "lammps").summary
    assert lmp["engine"] == "lammps" and lmp["regime"] == "steady" and lmp["stop_reason"] == "empty"
    assert lmp["discharged_mass_kg"] == pytest.approx(lmp["bed_mass_kg"])
    q, ql = sm["steady_flow_rate_kg_s"], lmp["steady_flow_rate_kg_s"]
    assert abs(q - ql) < 4.0 * math.hypot(sm["steady_flow_rate_err_kg_s"], lmp["steady_flow_rate_err_kg_s"])
    assert lmp["flow_time_s_per_50g"] == pytest.approx(0.050 / ql)


# --------------------------------------------------------------------------- the hall preset


def test_the_hall_preset_is_a_coarse_grained_partial_fill_of_the_hall_funnel():
    from hopperflow.model.psd import mean_particle_volume, number_mean_diameter

    s = load_scenario("hall")
    h, p = s.hopper, s.particles
    assert h.shape == "hall" and h.outlet_diameter == HALL_ORIFICE_M and h.cone_angle == 60.0
    assert p.psd is not None and p.psd.label == "32-75um" and p.coarse_grain is not None and p.coarse_grain > 1
    assert s.contact.surface_energy is None and s.contact.cohesion in (None, "none")  # dry
    # at least 5 simulated (number-mean) diameters across the orifice
    assert h.outlet_diameter / number_mean_diameter(p) >= 5.0
    # a partial fill: the settled bed (packing 0.55 to 0.64) ends inside the cone, below its rim
    solid = p.count * mean_particle_volume(p)
    for phi in (0.55, 0.64):
        assert G.volume_below(h, h.z_exit) < solid / phi < G.volume_below(h, 0.0)


def test_collinear_points_merge_and_lammps_refuses_a_downward_ledge():
    # a point in the middle of a straight wall is dropped: one segment, one LAMMPS region
    h = scen({"shape": "profile", "profile": [[0.002, -0.03], [0.004, -0.02], [0.006, -0.01], [0.006, 0.01]]}).hopper
    assert [list(p) for p in h.profile] == [[0.002, -0.03], [0.006, -0.01], [0.006, 0.01]]
    # a neck: the wall steps inwards at z = -0.01 (an annulus facing down): native walls, no LAMMPS
    neck = [[0.002, -0.03], [0.008, -0.02], [0.008, -0.01], [0.005, -0.01], [0.005, 0.0], [0.01, 0.0], [0.01, 0.02]]
    model = vessel_walls(scen({"shape": "profile", "profile": neck}).hopper)
    assert set(model.pack().elements[:, K.W_TYPE]) <= set(K.ELEMENT_KINDS)
    with pytest.raises(ValueError, match="cannot represent wall element 'wall_2' .*facing down"):
        wall_regions(model)


@pytest.mark.gpu
@pytest.mark.parametrize("shape", ["hall", "profile"])
def test_the_gpu_engine_takes_the_vessels_walls_as_native_does(shape):
    """tests/vessel_gpu_check.py through numba's CUDA simulator (a subprocess, a few seconds): one
    force evaluation on a static bed pressed into the vessel's walls, GPU = native to 1e-12."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    pytest.importorskip("numba_cuda")
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, NUMBA_ENABLE_CUDASIM="1", NUMBA_NUM_THREADS="1")
    env["PYTHONPATH"] = str(root / "src") + os.pathsep + env.get("PYTHONPATH", "")
    r = subprocess.run(
        [sys.executable, str(root / "tests" / "vessel_gpu_check.py"), shape, "300"],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])["static"]
    assert res["wall_contacts"] > 20 and max(res[k] for k in ("f", "tq", "v", "w", "whist")) <= 1e-12
    assert ("cone" if shape == "hall" else "wall_0") in res["walls"]
