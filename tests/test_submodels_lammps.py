"""Contact sub-models (docs/physics.md): composed models through LAMMPS (engines/lammps/submodels.py) — the native ``collide``
and LAMMPS's ``pair_style granular`` / ``fix wall/gran granular`` agree within 1 % by
:func:`hopperflow.engines.lammps.collide_model.compare_model_collision` (the rules of
benchmarks/lammps_submodel_sweep.py, docs/lammps.md "Composed models: every combination"): the
restitution and the most compressive force relative; the most tensile force relative for the
adhesive models (jkr, dmt), to 1 % of the max force for the others (their most tensile force is
the damping force of the last sampled step, set by where the steps fall); the rebound
tangential velocity and spin relative (a floor of 1e-3 of the incident scale for head-on zeros).

Cases: the representative ones of CASES, and every normal × damping pair of the registry
(PAIRS), each with a rotating choice of tangential / rolling / twisting so that each of those
is in some case; a pair the LAMMPS translation refuses must be refused naming its sub-model.
Targets: the wall, oblique 30° with spin 20 rad/s; two spheres head-on without spin. Neither
spins about the normal, so twisting is checked on ``collide --twist`` (TWIST_CASES: at rest on
the wall under gravity, spinning about the normal; the spin-stop time and the final spin)."""

import itertools

import pytest

from hopperflow.engines.collide import CollisionSpec, simulate_collision
from hopperflow.engines.lammps.collide_model import (
    compare_model_collision,
    compare_model_twist,
    lammps_model_collision,
    lammps_model_twist,
)
from hopperflow.engines.lammps.runner import find_lammps
from hopperflow.engines.lammps.submodels import unsupported
from hopperflow.model.contact.submodels import submodel_names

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

# parameters that make each sub-model act in this collision (R = 5 mm, E = 10 MPa, 0.5 m/s)
ACTING = {
    ("normal", "hooke"): dict(normal_stiffness=2e3),
    ("normal", "hertz"): dict(normal_stiffness=1e7),
    ("normal", "dmt"): dict(surface_energy=0.05),
    ("normal", "jkr"): dict(surface_energy=0.05),
    ("damping", "velocity"): dict(normal_damping=0.2),
    ("damping", "mass_velocity"): dict(normal_damping=50.0),
    ("damping", "viscoelastic"): dict(normal_damping=1e4),
    ("tangential", "linear_history"): dict(tangential_stiffness=1e3),
    ("rolling", "sds"): dict(rolling_stiffness=50.0, rolling_damping=1e-3, rolling_friction=0.1),
    ("twisting", "sds"): dict(twisting_stiffness=1e-5, twisting_damping=1e-8, twisting_friction=1e-4),
}
TANGENTIAL = ("mindlin", "linear_history", "mindlin_rescale", "linear_nohistory")
ROLLING = ("none", "sds")
TWISTING = ("none", "sds", "marshall")


def _pairs() -> dict[str, dict]:
    """normal × damping of the registry's built-ins, the k-th with the k-th tangential, rolling
    and twisting of the rotations (marshall, which LAMMPS refuses with mindlin, moved to a
    linear tangential model)."""
    out = {}
    names = [n for n in submodel_names("normal") if ("normal", n) in ACTING or n == "hertz/material"]
    damps = [
        d
        for d in submodel_names("damping")
        if d in ("velocity", "mass_velocity", "viscoelastic", "tsuji", "coeff_restitution")
    ]
    for k, (normal, damping) in enumerate(itertools.product(names, damps)):
        tangential, rolling, twisting = TANGENTIAL[k % 4], ROLLING[k % 2], TWISTING[k % 3]
        if twisting == "marshall" and tangential.startswith("mindlin"):
            tangential = "linear_history" if tangential == "mindlin" else "linear_nohistory"
        combo = dict(normal=normal, damping=damping, tangential=tangential, rolling=rolling, twisting=twisting)
        kw: dict = dict(combo)
        for kind, name in combo.items():
            kw.update(ACTING.get((kind, name), {}))
        out["+".join(combo.values())] = kw
    return out


PAIRS = _pairs()


@pytest.fixture(scope="module", autouse=True)
def _lammps():
    try:
        find_lammps(1)
    except Exception as err:  # noqa: BLE001
        pytest.skip(f"LAMMPS not available: {err}")


def _spec(kw: dict, target: str) -> CollisionSpec:
    # the sphere–sphere frames differ in spin (LAMMPS spins one sphere) and, obliquely, in the
    # normal the restitution is measured along: head-on without spin there
    angle, spin = (30.0, 20.0) if target == "wall" else (0.0, 0.0)
    return CollisionSpec(target=target, **BASE, **kw, angle_deg=angle, spin=spin)


def _choice(kw: dict):
    """The validated choice, or None where validation refuses it (jkr/dmt with tsuji)."""
    try:
        return _spec(kw, "wall").model_choice()
    except ValueError:
        return None


def _check(spec: CollisionSpec) -> None:
    native = simulate_collision(spec)
    lmp = lammps_model_collision(spec, native)
    rows = compare_model_collision(spec, native, lmp)
    bad = [r for r in rows if not r["ok"]]
    assert not bad, "; ".join(
        f"{r['quantity']}: native {r['native']:.6g} LAMMPS {r['lammps']:.6g} ({r['rel']:.2%})" for r in bad
    )


@pytest.mark.parametrize("target", ["wall", "sphere"])
@pytest.mark.parametrize("case", list(CASES))
def test_native_and_lammps_collide_agree(case, target):
    _check(_spec(CASES[case], target))


def test_the_pairs_cover_every_kind():
    """Each tangential, rolling and twisting model LAMMPS has is in some accepted pair."""
    accepted = [kw for kw in PAIRS.values() if _choice(kw) is not None and not unsupported(_choice(kw))]
    for kind, names in (("tangential", TANGENTIAL), ("rolling", ROLLING), ("twisting", TWISTING)):
        assert {kw[kind] for kw in accepted} == set(names), kind
    assert len(accepted) == 18  # 5 normal × 4 damping, less jkr/dmt with coeff_restitution (tsuji: all refused)


@pytest.mark.parametrize("target", ["wall", "sphere"])
@pytest.mark.parametrize("pair", list(PAIRS))
def test_every_normal_damping_pair(pair, target):
    kw = PAIRS[pair]
    spec = _spec(kw, target)
    if kw["normal"] in ("jkr", "dmt") and kw["damping"] == "tsuji":
        # refused by the validation itself, naming both
        with pytest.raises(ValueError, match="tsuji.*(jkr|dmt)"):
            spec.model_choice()
        return
    bad = unsupported(spec.model_choice())
    if bad:
        # refused by name: the message names the damping (or normal) model it refuses
        assert any(repr(kw["damping"]) in b or repr(kw["normal"]) in b for b in bad), bad
        with pytest.raises(ValueError, match="--engine lammps"):
            lammps_model_collision(spec, {"timestep_s": 1e-6, "steps": 10})
        return
    _check(spec)


TWIST_CASES = {
    "sds": dict(twisting="sds", **ACTING[("twisting", "sds")]),
    "marshall+linear_history": dict(tangential="linear_history", tangential_stiffness=1e3, twisting="marshall"),
}


@pytest.mark.parametrize("case", list(TWIST_CASES))
def test_twisting_stops_the_spin_as_in_lammps(case):
    spec = CollisionSpec(target="wall", **BASE, **TWIST_CASES[case], twist=True, spin=20.0)
    native = simulate_collision(spec)
    assert native["spin_stop_time_s"] is not None  # the twisting model acts within the run
    rows = compare_model_twist(spec, native, lammps_model_twist(spec, native))
    assert all(r["ok"] for r in rows), rows
