"""Side by side: the native engine and LAMMPS on the same settled discharge (docs/lammps.md).

The same bed (benchmarks/bench_native.py's: the paper-mini hopper widened to R_max = 1.5 m,
24 000 spheres of d = 0.1 m, D/d = 10, filled by the native engine once and cached), the same
law constants and time step, the outlet opened at t = 0, ``--steps`` steps. Reported:
particle-steps per second = Σ particles × steps / wall second of the stepping only (native:
after a warm-up that compiles the kernels; LAMMPS: the "Loop time" of the discharge run, which
excludes its setup), for native on all cores, LAMMPS on 1 MPI rank and LAMMPS on as many ranks
as cores (z slabs, ``balance``/``fix balance shift z`` for the tall, bottom-heavy domain,
``neighbor 0.2d bin``, ``neigh_modify delay 0``), and the ratios.

    python benchmarks/bench_lammps.py                   # both laws, 3000 steps
    python benchmarks/bench_lammps.py --steps 2000 --laws hertz_mindlin --ranks 1 2
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import bench_native  # noqa: E402  (same bed, same native measurement)

from hopperflow.engines.lammps import deck as D  # noqa: E402
from hopperflow.engines.lammps.engine import loop_stats  # noqa: E402
from hopperflow.engines.lammps.runner import check_granular, find_lammps, run_lammps  # noqa: E402
from hopperflow.io.particles import load_bed  # noqa: E402
from hopperflow.model.scenario import load_scenario  # noqa: E402
from hopperflow.model.timestep import choose_timestep  # noqa: E402


def measure_lammps(law: str, steps: int, ranks: int) -> dict:
    base = bench_native.BED_OVERRIDES + [f"contact.law='{law}'"]
    s0 = load_scenario("paper-mini", base)
    dt = choose_timestep(s0).dt
    s = load_scenario(
        "paper-mini",
        base
        + [
            f"protocol.run_time={steps * dt!r}",
            f"output.sample_interval={600 * dt!r}",
            "protocol.stop_when_empty=false",
            f"engine.ranks={ranks}",
            "engine.name='lammps'",
        ],
    )
    s.protocol.clog_time = None
    bed = load_bed(bench_native.make_bed())
    inst = find_lammps(ranks)
    with tempfile.TemporaryDirectory() as tmp:
        wd = Path(tmp)
        check_granular(inst, wd)
        info = D.write_deck(s, wd, bed=bed, ranks=ranks)
        run_lammps(inst, info.path, wd)
        runs = loop_stats(wd / "log.lammps")
    # the discharge is the last run: particles × steps with the mean of the start and end counts
    loop, nsteps, n_end = runs[-1]
    ps = nsteps * 0.5 * (len(bed) + n_end)
    return {
        "engine": f"lammps x{ranks}",
        "law": law,
        "particles": len(bed),
        "steps": nsteps,
        "wall_s": loop,
        "particle_steps_per_s": ps / loop,
        "ranks": ranks,
        "timestep_s": dt,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--laws", nargs="+", default=["hertz_history", "hertz_mindlin"])
    ap.add_argument("--ranks", nargs="+", type=int, default=None, help="LAMMPS rank counts (default 1 and all cores)")
    ap.add_argument("--threads", type=int, default=None, help="native threads (default: all cores)")
    ap.add_argument(
        "--repeat",
        type=int,
        default=1,
        help="measure each case this many times, keep the fastest (a shared machine's load only ever slows a run down)",
    )
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args()
    cores = os.cpu_count() or 1
    ranks = a.ranks or sorted({1, cores})
    rows = []
    for law in a.laws:
        best = lambda f: max((f() for _ in range(max(1, a.repeat))), key=lambda r: r["particle_steps_per_s"])  # noqa: E731
        nat = best(lambda: bench_native.measure(law, a.steps, a.threads))
        nat["engine"] = f"native ({nat['threads']} threads)"
        rows.append(nat)
        for r in ranks:
            rows.append(best(lambda: measure_lammps(law, a.steps, r)))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"machine: {platform.processor() or platform.machine()}, {cores} cores; {a.steps} steps; "
        f"best of {a.repeat}; load average at the end {load:.2f}"
    )
    print(f"{'law':<14} {'engine':<22} {'N':>7} {'wall s':>8} {'particle-steps/s':>17} {'native / this':>13}")
    for law in a.laws:
        lr = [r for r in rows if r["law"] == law]
        ref = lr[0]["particle_steps_per_s"]
        for r in lr:
            print(
                f"{law:<14} {r['engine']:<22} {r['particles']:7d} {r['wall_s']:8.2f} "
                f"{r['particle_steps_per_s']:17.3g} {ref / r['particle_steps_per_s']:13.2f}"
            )
    if a.json:
        a.json.write_text(json.dumps({"cores": cores, "results": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
