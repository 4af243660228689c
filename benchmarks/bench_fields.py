"""The cost of ``[output] fields`` (issue 19): the same small discharge with fields off and on
(default interval, width and windows), wall time of each, alternating OFF, ON, OFF, ON so that
the machine's drift affects both alike. Compile time is paid by a warm-up run first.

    python benchmarks/bench_fields.py [--count 1500] [--run-time 3.0] [--repeats 2]

Prints one line per run and the overhead ON/OFF − 1 of the medians. Figures: docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from hopperflow.api import run_scenario
from hopperflow.scenario import load_scenario


def one(over: list[str], out: Path) -> float:
    s = load_scenario("quick", over)
    t = time.perf_counter()
    run_scenario(s, out, resume=False)
    return time.perf_counter() - t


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
        for k in range(a.repeats):
            for mode in ("off", "on"):
                over = base + (["output.fields=true"] if mode == "on" else [])
                t = one(over, Path(tmp) / f"{mode}{k}")
                times[mode].append(t)
                print(f"{mode:3s} run {k}: {t:.2f} s wall")
    off, on = statistics.median(times["off"]), statistics.median(times["on"])
    print(f"median off {off:.2f} s, on {on:.2f} s: fields add {100 * (on / off - 1):.1f} %")


if __name__ == "__main__":
    main()
