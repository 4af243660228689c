"""The cost of ``[output] fields`` (docs/fields.md): the same small discharge with fields off and on
(default interval, width and windows), wall time of each, alternating OFF, ON, OFF, ON so that
the machine's drift affects both alike. Compile time is paid by a warm-up run first.

    python benchmarks/bench_fields.py [--count 1500] [--run-time 3.0] [--repeats 2]

Prints one line per run and the overhead ON/OFF − 1 of the medians, and — less sensitive to
the shared machine's drift — the time spent inside the field recorder's methods
(``hopperflow.measure.fields_run``: the time-series columns, the fill-end bed, the discharge samples,
the files, the orifice report) as a share of the rest of the same run's wall time. Per run also:
the engine's own wall time and particle-steps, and with fields the time spent drawing the field
figures (``present.plot_fields.plot_run_fields``, the same for every engine: since 2026-12-18
drawn by ``hopperflow analyze RUN``, not by the run, so timed here after the run and apart from
its wall time) and, on LAMMPS, reading its field dumps back (``engines.lammps.fields.run_fields``,
the recorder's calls included).
Figures: docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from hopperflow.engines.lammps import fields as _lammps_fields
from hopperflow.measure import fields_run
from hopperflow.model.scenario import load_scenario
from hopperflow.present import plot_fields as _plot_fields
from hopperflow.workflows.api import run_scenario

SPENT = {"s": 0.0, "figures": 0.0, "lammps_read": 0.0}


def _timed(fn, key="s"):
    def wrapper(*a, **k):
        t = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            SPENT[key] += time.perf_counter() - t

    return wrapper


for _name in ("row_values", "fill_end", "sample", "finish"):
    setattr(fields_run.FieldRecorder, _name, _timed(getattr(fields_run.FieldRecorder, _name)))
fields_run.orifice_report = _timed(fields_run.orifice_report)
# the field figures (drawn by the workflow for any engine) and the LAMMPS engine's read-back of its
# field dumps (which includes the recorder's calls above)
_plot_fields.plot_run_fields = _timed(_plot_fields.plot_run_fields, "figures")
_lammps_fields.run_fields = _timed(_lammps_fields.run_fields, "lammps_read")


def one(over: list[str], out: Path) -> tuple[float, float, float]:
    """Wall time of one run (s), the engine's own wall time (the LAMMPS process: its
    ``wall_time_s``) and its particle-steps (a driven LAMMPS fill ends when the bed has settled,
    so two runs of the same scenario may step differently long)."""
    s = load_scenario("quick", over)
    t = time.perf_counter()
    r = run_scenario(s, out, resume=False)
    info = r.summary.get("engine_info", {})
    return (
        time.perf_counter() - t,
        float(info.get("wall_time_s", float("nan"))),
        float(info.get("particle_steps", float("nan"))),
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int, default=1500)
    ap.add_argument("--run-time", type=float, default=3.0)
    ap.add_argument("--fill-time", type=float, default=1.5)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], help="more section.field=value overrides")
    a = ap.parse_args()
    base = [f"particles.count={a.count}", f"protocol.run_time={a.run_time}", f"protocol.fill_time={a.fill_time}"]
    base += ["protocol.stop_when_empty=false"] + a.set
    with tempfile.TemporaryDirectory() as tmp:
        one(base + ["output.fields=true"], Path(tmp) / "warm")  # compile everything once
        times: dict[str, list[float]] = {"off": [], "on": []}
        shares: list[float] = []
        figures: list[float] = []
        for k in range(a.repeats):
            for mode in ("off", "on"):
                over = base + (["output.fields=true"] if mode == "on" else [])
                for key in SPENT:
                    SPENT[key] = 0.0
                t, engine, steps = one(over, Path(tmp) / f"{mode}{k}")
                times[mode].append(t)
                extra = f" (engine {engine:.2f} s, {steps:.4g} particle-steps"
                if mode == "on":
                    shares.append(SPENT["s"] / (t - SPENT["s"]))
                    if not SPENT["figures"]:  # drawn by `hopperflow analyze RUN`, after the run: timed apart
                        _plot_fields.plot_run_fields(Path(tmp) / f"{mode}{k}")
                    figures.append(SPENT["figures"])
                    extra += f", field figures {SPENT['figures']:.2f} s"
                    if SPENT["lammps_read"]:
                        extra += f", LAMMPS dumps read back {SPENT['lammps_read']:.2f} s"
                    extra += f"), {SPENT['s']:.2f} s in the field recorder = {100 * shares[-1]:.1f} % of the rest"
                else:
                    extra += ")"
                print(f"{mode:3s} run {k}: {t:.2f} s wall{extra}")
    off, on = statistics.median(times["off"]), statistics.median(times["on"])
    print(f"median off {off:.2f} s, on {on:.2f} s: fields add {100 * (on / off - 1):.1f} % (wall, noisy)")
    print(f"field recorder: {100 * statistics.median(shares):.1f} % of the run's other wall time (median)")
    fig = statistics.median(figures)
    print(
        f"field figures (present.plot_fields, any engine; drawn by `hopperflow analyze RUN`, not in the run's wall "
        f"time above): median {fig:.2f} s = {100 * fig / off:.1f} % of the off run"
    )


if __name__ == "__main__":
    main()
