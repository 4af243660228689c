"""The run-cost estimate (hopperflow/cost.py) against the measured wall time (docs/analysis.md).

With a fresh speed cache: (1) the calibration records this machine's speed: ``--calibration
calibrate`` (the default) is `hopperflow calibrate` (cost.calibrate: short runs of the quick
preset at 2000 and 10 000 spheres, fill 1.5 s and discharge 1 s simulated); ``--calibration runs`` is the first procedure, two
short runs of the quick preset (300 and 1000 spheres, 1.5 s simulated; cost.py fits wall per
step = t0 + N c to them); (2) the estimate of the target run is taken from that cache, as
`hopperflow run --dry-run` prints it; (3) the target run is run and its wall time measured.
Prints one JSON line: estimate, upper bound (longest fill), measured, ratio measured/estimate.

    python benchmarks/bench_cost_estimate.py --threads 1                 # the quick preset
    python benchmarks/bench_cost_estimate.py --threads 1 --set particles.count=50000 ...

Run it once per machine; the result goes to docs/benchmarks.md by hand.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

from hopperflow.model.scenario import load_scenario
from hopperflow.workflows.api import run_scenario
from hopperflow.workflows.cost import calibrate, record_speed, run_cost

CALIBRATION = ["protocol.fill_time=0.5", "protocol.run_time=1.0"]
CALIBRATION_COUNTS = (300, 1000)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--set", action="append", default=[], help="overrides of the target run")
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--calibration", choices=("calibrate", "runs"), default="calibrate")
    a = ap.parse_args()
    common = [f"engine.threads={a.threads}", "output.vtk=false", "output.lammps_dump=false"]
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["HOPPERFLOW_CACHE_DIR"] = str(Path(tmp) / "cache")
        t0 = time.perf_counter()
        if a.calibration == "calibrate":
            calibrate(threads=a.threads or None)
        else:
            for n in CALIBRATION_COUNTS:
                cal = load_scenario("quick", CALIBRATION + common + [f"particles.count={n}"])
                sm = run_scenario(cal, Path(tmp) / f"cal{n}").summary
                record_speed("native", a.threads, sm["particles_inserted"], sm["particle_steps_per_s"])
        cal_wall = time.perf_counter() - t0
        s = load_scenario(a.preset, a.set + common)
        c = run_cost(s)
        t0 = time.perf_counter()
        sm = run_scenario(s, Path(tmp) / "target").summary
        wall = time.perf_counter() - t0
    print(
        json.dumps(
            {
                "host": platform.node(),
                "cpus": os.cpu_count(),
                "threads": a.threads,
                "preset": a.preset,
                "set": a.set,
                "calibration": a.calibration,
                "calibration_wall_s": round(cal_wall, 2),
                "estimate_speed": c.speed_particle_steps_per_s,
                "speed_source": c.speed_source,
                "estimate_s": round(c.wall_time_s, 2),
                "estimate_max_s": round(c.wall_time_max_s, 2),
                "estimated_particle_steps": c.particle_steps,
                "measured_s": round(wall, 2),
                "measured_particle_steps": sm["particle_steps"],
                "measured_speed": sm["particle_steps_per_s"],
                "stop_reason": sm["stop_reason"],
                "ratio_measured_over_estimate": round(wall / c.wall_time_s, 3),
            }
        )
    )


if __name__ == "__main__":
    main()
