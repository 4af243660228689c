"""Contact sub-models (docs/physics.md): composed models through LAMMPS (engines/lammps/submodels.py) — the native ``collide``
and LAMMPS's ``pair_style granular`` / ``fix wall/gran granular`` agree on the restitution and
the most compressive force within 1 %, and on the most tensile force of the adhesive models
(jkr, dmt) within 1 %. (The most tensile force of a non-adhesive contact is the damping force of
its last sampled step, set by where the steps fall, so it is not compared.) Each LAMMPS
sub-model is in at least one case."""

import pytest

from hopperflow.engines.collide import CollisionSpec, simulate_collision
from hopperflow.engines.lammps.collide_model import lammps_model_collision
from hopperflow.engines.lammps.runner import find_lammps

pytestmark = [pytest.mark.slow, pytest.mark.lammps]

BASE = dict(radius=0.005, youngs_modulus=1e7, poisson_ratio=0.33, speed=0.5, restitution=0.7, friction=0.3)
CASES = {
    "hertz/material+coeff_restitution+mindlin": dict(normal="hertz/material"),
    "dmt+velocity": dict(normal="dmt", surface_energy=0.05, damping="velocity", normal_damping=0.0),
    "jkr+velocity": dict(normal="jkr", surface_energy=0.05, damping="velocity", normal_damping=0.0),
    "hooke+velocity+mindlin": dict(normal="hooke", normal_stiffness=2e3, damping="velocity", normal_damping=0.01),
    "hertz+viscoelastic+linear_history+sds+marshall": dict(
        normal="hertz",
        normal_stiffness=1e7,
        damping="viscoelastic",
        normal_damping=1e4,
        tangential="linear_history",
        tangential_stiffness=1e3,
        rolling="sds",
        rolling_stiffness=50.0,
        rolling_friction=0.1,
        twisting="marshall",
    ),
    "mass_velocity+mindlin_rescale+sds+sds": dict(
        damping="mass_velocity",
        normal_damping=50.0,
        tangential="mindlin_rescale",
        twisting="sds",
        twisting_stiffness=1e-5,
        twisting_friction=1e-4,
        rolling="sds",
        rolling_stiffness=10.0,
        rolling_friction=0.2,
    ),
    "linear_nohistory": dict(tangential="linear_nohistory"),
}


@pytest.fixture(scope="module", autouse=True)
def _lammps():
    try:
        find_lammps(1)
    except Exception as err:  # noqa: BLE001
        pytest.skip(f"LAMMPS not available: {err}")


@pytest.mark.parametrize("target", ["wall", "sphere"])
@pytest.mark.parametrize("case", list(CASES))
def test_native_and_lammps_collide_agree(case, target):
    # the sphere–sphere frames differ in spin (LAMMPS spins one sphere) and, obliquely, in the
    # normal the restitution is measured along: head-on without spin there
    angle, spin = (30.0, 20.0) if target == "wall" else (0.0, 0.0)
    spec = CollisionSpec(target=target, **BASE, **CASES[case], angle_deg=angle, spin=spin)
    native = simulate_collision(spec)
    lmp = lammps_model_collision(spec, native)
    assert native["restitution_normal"] == pytest.approx(lmp["restitution_normal"], rel=0.01)
    assert native["max_normal_force_N"] == pytest.approx(lmp["max_normal_force_N"], rel=0.01)
    if spec.normal in ("jkr", "dmt"):
        assert native["min_normal_force_N"] == pytest.approx(lmp["min_normal_force_N"], rel=0.01)
