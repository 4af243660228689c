"""Contact sub-models, fine powders (docs/physics.md): the granular Bond number Bo = F_pull-off / (m g) (model/contact/bond.py)
in closed form, in init's text and a run's summary, and a hopper run with strong cohesion
(Bo ≈ 3) that flows slower than the same run dry, or clogs — and says which."""

import math

import pytest

from hopperflow.model.contact.bond import bond_numbers
from hopperflow.model.scenario import load_scenario
from hopperflow.present.init_scenario import scenario_toml


def test_bond_numbers_in_closed_form():
    d, rho, g = 0.1, 3000.0, 9.81
    m = rho * math.pi * d**3 / 6
    for normal, factor in (("jkr", 3.0), ("dmt", 4.0)):
        s = load_scenario(
            "quick", [f"contact.normal={normal}", "contact.surface_energy=2.0", "contact.damping=velocity"]
        )
        bo = bond_numbers(s)
        assert bo["bond_number_median"] == pytest.approx(factor * math.pi * 2.0 * d / 4 / (m * g), rel=1e-12)
        assert bo["bond_number_smallest"] == pytest.approx(bo["bond_number_median"], rel=1e-12)  # monodisperse
    assert bond_numbers(load_scenario("quick")) == {}


def test_bond_number_of_a_polydisperse_powder_is_largest_for_the_smallest_sphere():
    s = load_scenario(
        "quick",
        [
            "particles.psd={kind='lognormal', median=1e-4, gsd=1.4, min_diameter=5e-5, max_diameter=3e-4, scale=1.0}",
            "contact.normal=jkr",
            "contact.surface_energy=0.05",
            "contact.damping=velocity",
        ],
    )
    bo = bond_numbers(s)
    assert bo["bond_number_smallest"] > bo["bond_number_median"] > 1.0  # Bo ∝ 1/d²


def test_init_reports_the_bond_number_of_a_cohesive_scenario(tmp_path):
    f = tmp_path / "coh.toml"
    f.write_text('[contact]\nnormal = "jkr"\nsurface_energy = 2.0\ndamping = "velocity"\n')
    text = scenario_toml(str(f))
    assert "granular Bond number Bo = F_pull-off / (m g)" in text
    assert "Bond number" not in scenario_toml("quick")


TINY = [
    "particles.count=400",
    "hopper.cylinder_radius=0.6",
    "hopper.cone_height=0.4",
    "hopper.outlet_diameter=0.5",
    "hopper.outlet_length=0.1",
    "hopper.cylinder_height=1.0",
    "protocol.fill_time=0.8",
    "protocol.run_time=1.5",
    "output.sample_interval=0.05",
    "contact.normal=jkr",
    "contact.damping=coeff_restitution",  # material.restitution = 0.5
]


@pytest.mark.slow
def test_strong_cohesion_flows_slower_than_dry_or_clogs(tmp_path):
    from hopperflow.workflows.api import run_scenario

    d, rho, g = 0.1, 3000.0, 9.81
    m = rho * math.pi * d**3 / 6
    gamma_bo3 = 3.0 * m * g / (3.0 * math.pi * d / 4)  # Bo = 3πγR*/(m g) = 3
    # dry: the same compiled model with a negligible γ (Bo = 1e-6). The walls are kept nearly
    # dry in both: spheres of Bo = 3 against the wall (R* = R, pull-off twice the pair's) stick
    # to the cylinder where the next insertion wave is placed (insertion checks only the wave)
    walls = f"material.wall_surface_energy={gamma_bo3 * 1e-6}"
    dry = run_scenario(
        load_scenario("quick", TINY + [f"contact.surface_energy={gamma_bo3 * 1e-6}", walls, "name='dry'"]),
        tmp_path / "dry",
    ).summary
    wet = run_scenario(
        load_scenario("quick", TINY + [f"contact.surface_energy={gamma_bo3}", walls, "name='wet'"]), tmp_path / "wet"
    ).summary
    assert wet["bond_number_median"] == pytest.approx(3.0, rel=1e-9)
    assert dry["regime"] != "clogged"
    if wet["regime"] == "clogged":
        assert wet["discharged_mass_kg"] < dry["discharged_mass_kg"]
    else:
        assert wet["discharged_mass_kg"] < 0.9 * dry["discharged_mass_kg"], (wet["regime"], dry["regime"])
    print(
        f"dry: {dry['regime']}, {dry['discharged_mass_kg']:.3g} kg; Bo = 3: {wet['regime']}, "
        f"{wet['discharged_mass_kg']:.3g} kg"
    )


def test_the_analysis_cases_table_shows_the_bond_number_of_cohesive_cases_only():
    from hopperflow.present.tables import analysis_text

    case = dict(label="c1", diameter_ratio=5.0, regime="steady", flow_rate_kg_s=1.0, pi_h=2.0)
    assert " Bo" not in analysis_text({"kind": "run", "cases": [case]})
    text = analysis_text({"kind": "run", "cases": [dict(case, bond_number_median=3.0)]}, wide=True)
    header = next(ln for ln in text.splitlines() if "regime" in ln)
    assert header.split()[-1] == "Bo" and text.splitlines()[-1].split()[-1] == "3.00"
