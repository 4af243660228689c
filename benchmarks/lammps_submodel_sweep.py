"""Every combination of the contact sub-model registry through native ``collide`` and LAMMPS
(docs/lammps.md, "Composed models: every combination"; issue 18).

normal × damping × tangential × rolling × twisting × cohesion, the names taken from the registry
(:func:`hopperflow.model.contact.submodels.submodel_names`, plugins included), each with
parameters that make it act (:data:`PARAMETERS`), on two targets: the wall, oblique 30° with a
spin of 20 rad/s, and two spheres head-on (as tests/test_submodels_lammps.py). Per combination
and target: "invalid: <reason>" when :class:`~hopperflow.model.contact.model.ModelChoice`
validation refuses it, "refused by LAMMPS translation: <message>" when
:func:`hopperflow.engines.lammps.submodels.unsupported` does, else native
:func:`~hopperflow.engines.collide.simulate_collision` against
:func:`~hopperflow.engines.lammps.collide_model.lammps_model_collision`, compared by
:func:`~hopperflow.engines.lammps.collide_model.compare_model_collision` (the test's rules).

The composed integrator is compiled once per choice (memoised; both targets share it: ``two``
is an argument of the same signature).

    NUMBA_NUM_THREADS=1 PYTHONPATH=src nice -n 19 python benchmarks/lammps_submodel_sweep.py \
        --csv docs/lammps_submodel_sweep.csv
    ... --limit 10            # the first 10 combinations only
    ... --only normal=jkr,damping=velocity
    ... --targets twist --only 'twisting=sds|marshall' --csv docs/lammps_submodel_sweep_twist.csv

The third target, ``twist`` (not run by default), is ``collide --twist``: the sphere at rest on
the wall under gravity spinning about the normal at 20 rad/s for 0.5 s, native against
:func:`~hopperflow.engines.lammps.collide_model.lammps_model_twist` (spin-stop time and final
spin, :func:`~hopperflow.engines.lammps.collide_model.compare_model_twist`): the impacts have no
spin about the normal, so twisting acts only there.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import sys
import time
from pathlib import Path

from hopperflow.engines.collide import CollisionSpec, simulate_collision
from hopperflow.engines.lammps.collide_model import (
    compare_model_collision,
    compare_model_twist,
    lammps_model_collision,
    lammps_model_twist,
)
from hopperflow.engines.lammps.submodels import unsupported
from hopperflow.model.contact.submodels import KINDS, submodel_names

BASE = dict(radius=0.005, youngs_modulus=1e7, poisson_ratio=0.33, speed=0.5, restitution=0.7, friction=0.3)
TARGETS = {
    "wall": dict(angle_deg=30.0, spin=20.0),
    "sphere": dict(angle_deg=0.0, spin=0.0),
    # collide --twist: at rest on the wall under gravity, spinning about the normal (twisting acts)
    "twist": dict(twist=True, spin=20.0),
}

# parameters that make each sub-model act (sphere of R = 5 mm, m = 1.57 g, E = 10 MPa, 0.5 m/s);
# a sub-model absent here takes its defaults
PARAMETERS: dict[tuple[str, str], dict] = {
    ("normal", "hooke"): dict(normal_stiffness=2e3),  # N/m
    ("normal", "hertz"): dict(normal_stiffness=1e7),  # Pa
    ("normal", "dmt"): dict(surface_energy=0.05),  # J/m²
    ("normal", "jkr"): dict(surface_energy=0.05),
    ("damping", "velocity"): dict(normal_damping=0.2),  # kg/s
    ("damping", "mass_velocity"): dict(normal_damping=50.0),  # 1/s
    ("damping", "viscoelastic"): dict(normal_damping=1e4),  # 1/(m s)
    ("tangential", "linear_history"): dict(tangential_stiffness=1e3),  # N/m
    ("tangential", "linear_nohistory"): dict(tangential_damping_ratio=0.5),
    ("rolling", "sds"): dict(rolling_stiffness=50.0, rolling_damping=1e-3, rolling_friction=0.1),
    ("rolling", "epsd"): dict(rolling_friction=0.1, rolling_damping=1e-7),
    ("twisting", "sds"): dict(twisting_stiffness=1e-5, twisting_damping=1e-8, twisting_friction=1e-4),
    ("cohesion", "sjkr"): dict(cohesion_energy_density=1e4),  # J/m³
}
QUANTITIES = (
    "restitution_normal",
    "max_normal_force_N",
    "min_normal_force_N",
    "rebound_tangential_velocity_m_s",
    "rebound_angular_velocity_rad_s",
    "spin_stop_time_s",
    "final_spin_rad_s",
)


def combinations() -> list[dict]:
    """Every {kind: name} of the registry, in the registry's order."""
    names = [submodel_names(k) for k in KINDS]
    return [dict(zip(KINDS, c)) for c in itertools.product(*names)]


def spec_of(combo: dict, target: str) -> CollisionSpec:
    kw: dict = dict(combo)
    for kind, name in combo.items():
        kw.update(PARAMETERS.get((kind, name), {}))
    if target == "twist" and combo["normal"] == "jkr":
        # jkr's default step resolves its tensile range for a separation in 100 steps: 2.8e7
        # steps in this 0.5 s run (refused above 2e7); a resting contact does not separate, so
        # it takes the hertz/material default, t_c/400
        kw["timestep"] = 3.5e-6
    return CollisionSpec(target="sphere" if target == "sphere" else "wall", **BASE, **kw, **TARGETS[target])


def run_one(combo: dict, target: str) -> dict:
    row: dict = dict(combo, target=target)
    spec = spec_of(combo, target)
    try:
        spec.validate()
        choice = spec.model_choice()
    except ValueError as err:
        row["status"] = f"invalid: {err}"
        return row
    bad = unsupported(choice)
    if bad:
        msg = "; ".join(bad)
        named = any(f"'{combo[k]}'" in msg for k in KINDS if combo[k] not in ("none",))
        row["status"] = f"refused by LAMMPS translation: {msg}"
        row["refusal_names_submodel"] = named
        return row
    try:
        native = simulate_collision(spec)
    except ValueError as err:
        row["status"] = f"invalid: {err}"
        return row
    if spec.twist:
        rows = compare_model_twist(spec, native, lammps_model_twist(spec, native))
    else:
        rows = compare_model_collision(spec, native, lammps_model_collision(spec, native))
    ok = True
    for r in rows:
        q = r["quantity"]
        row[f"{q}_native"] = r["native"]
        row[f"{q}_lammps"] = r["lammps"]
        row[f"{q}_rel"] = r["rel"]
        row[f"{q}_ok"] = r["ok"]
        ok = ok and r["ok"]
    row["status"] = "pass" if ok else "fail"
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--csv", type=Path, default=None, help="write one row per combination and target here")
    ap.add_argument("--limit", type=int, default=None, help="only the first N combinations")
    ap.add_argument("--only", default="", help="kind=name[,kind=name…]: only these")
    ap.add_argument("--targets", default="wall,sphere")
    a = ap.parse_args(argv)
    only = dict(kv.split("=", 1) for kv in a.only.split(",") if kv)
    combos = [c for c in combinations() if all(c[k] in v.split("|") for k, v in only.items())]
    if a.limit is not None:
        combos = combos[: a.limit]
    targets = a.targets.split(",")
    t0 = time.time()
    rows = []
    for i, combo in enumerate(combos):
        for target in targets:
            t = time.time()
            row = run_one(combo, target)
            row["seconds"] = round(time.time() - t, 3)
            rows.append(row)
            st = row["status"]
            if st in ("pass", "fail"):
                worst = max((q for q in QUANTITIES if f"{q}_rel" in row), key=lambda q: row[f"{q}_rel"])
                st += f" (worst {worst} {row[f'{worst}_rel']:.2e})"
            print(f"[{i + 1}/{len(combos)}] {'+'.join(combo.values())} {target}: {st[:160]}", flush=True)
    wall = time.time() - t0
    cols = list(KINDS) + ["target", "status", "refusal_names_submodel"]
    for q in QUANTITIES:
        cols += [f"{q}_native", f"{q}_lammps", f"{q}_rel", f"{q}_ok"]
    cols.append("seconds")
    if a.csv is not None:
        with a.csv.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
            w.writeheader()
            for r in rows:
                w.writerow({k: (f"{v:.9g}" if isinstance(v, float) else v) for k, v in r.items()})

    def count(pred) -> int:
        return sum(1 for r in rows if pred(r["status"]))

    compared = [r for r in rows if r["status"] in ("pass", "fail")]
    print(f"combinations: {len(combos)} x {len(targets)} targets = {len(rows)} rows")
    print(f"invalid: {count(lambda s: s.startswith('invalid'))}")
    print(f"refused by LAMMPS translation: {count(lambda s: s.startswith('refused'))}")
    unnamed = [r for r in rows if r.get("refusal_names_submodel") is False]
    print(f"  refusals not naming a sub-model of the combination: {len(unnamed)}")
    print(f"compared: {len(compared)}, passed: {count(lambda s: s == 'pass')}, failed: {count(lambda s: s == 'fail')}")
    for q in QUANTITIES:
        for target in targets:
            sel = [r for r in compared if r["target"] == target and f"{q}_rel" in r]
            if sel:
                worst = max(sel, key=lambda r: r[f"{q}_rel"])
                print(
                    f"  largest {q} difference ({target}): {worst[f'{q}_rel']:.3e} "
                    f"({'+'.join(worst[k] for k in KINDS)})"
                )
    print(f"wall time: {wall:.0f} s")
    return 1 if count(lambda s: s == "fail") else 0


if __name__ == "__main__":
    sys.exit(main())
