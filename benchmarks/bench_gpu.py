"""GPU-engine speed on discharging beds, the native engine on the same bed, and the projected
wall time of ``study paper`` with auto Δt. Needs a CUDA device; benchmarks/gpu_check.sh runs it.

    python benchmarks/bench_gpu.py --json out.json                 # everything, time-boxed
    python benchmarks/bench_gpu.py --sizes 20000 --laws hertz_history --seconds 5 --no-native --no-paper

The beds: the paper hopper (cone half-angle 36.9°, outlet D = 1 m, d = 0.1 m: D/d = 10) with
its cylinder radius R scaled so that N spheres fill about a third of the cylinder (R = 5 m, the
paper's own hopper, for N = 4×10⁵); the spheres start on an FCC lattice at packing 0.6 (nearest
neighbours 1.07 d apart: about 12 list entries each, a dense bed's load) with the outlet open,
under gravity, Δt = auto. Each figure is particle-steps / wall second over ``--seconds`` of
stepping after a warm-up (kernel compilation excluded), with a full re-sort every 500 steps as
the driver does at each sample; GPU memory is the device's used memory after the set-up and
the engine's own arrays (particles, two neighbour lists, binning scratch).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from hopperflow.io.particles import ParticleSet  # noqa: E402
from hopperflow.model.geometry import profile_points  # noqa: E402
from hopperflow.model.scenario import load_scenario  # noqa: E402

D_PARTICLE = 0.1
PACKING = 0.6
TAN_CONE = 4.5 / 6.0  # the paper hopper: (R − D/2) / cone height


def bed_overrides(n: int, law: str) -> list[str]:
    """The paper hopper with R scaled for n spheres (R = 5 m at n = 4×10⁵, the paper's)."""
    R = 5.0 * (n / 4.0e5) ** (1.0 / 3.0)
    D = min(1.0, 0.6 * R)  # D = 1 m from N ≈ 2×10⁴ up (smaller only for smoke tests)
    return [
        f"hopper.cylinder_radius={R!r}",
        f"hopper.cone_height={(R - 0.5 * D) / TAN_CONE!r}",
        f"hopper.outlet_diameter={D!r}",
        f"hopper.cylinder_height={3.0 * R!r}",
        f"particles.count={n}",
        "protocol.timestep='auto'",
        f"contact.law='{law}'",
        "name='bench-gpu'",
    ]


def lattice_bed(s, n: int) -> ParticleSet:
    """n spheres on an FCC lattice (packing PACKING) inside the hopper, from the outlet up."""
    h = s.hopper
    d = s.particles.diameter
    a = d * (0.7405 / PACKING) ** (1.0 / 3.0)  # nearest-neighbour distance
    c = a * math.sqrt(2.0)  # cubic cell
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]) * c
    prof = np.array(profile_points(h))
    R = h.cylinder_radius
    k = int(math.ceil(R / c)) + 1
    z0 = h.z_exit + 0.6 * d
    pts = []
    total = 0
    iz = 0
    g = np.arange(-k, k + 1) * c
    X, Y = np.meshgrid(g, g, indexing="ij")
    cell = np.column_stack([X.ravel(), Y.ravel()])
    while total < n:
        layer = []
        for b in basis:
            z = z0 + iz * c + b[2]
            if z > h.cylinder_height - 0.6 * d:
                raise SystemExit(f"{n} spheres do not fit in the bench hopper")
            xy = cell + b[:2]
            rw = np.interp(z, prof[:, 1], prof[:, 0]) - 0.6 * d
            ok = np.hypot(xy[:, 0], xy[:, 1]) <= rw
            q = np.column_stack([xy[ok], np.full(ok.sum(), z)])
            layer.append(q)
        q = np.concatenate(layer)
        pts.append(q)
        total += len(q)
        iz += 1
    x = np.concatenate(pts)
    x = x[np.argsort(x[:, 2], kind="stable")][:n]
    return ParticleSet(x, np.full(n, d), s.particles.density)


def _device_memory() -> tuple[float, float]:
    from numba import cuda

    free, total = cuda.current_context().get_memory_info()
    return (total - free) / 2**30, total / 2**30


def _engine_bytes(sim) -> int:
    b = sum(int(a.nbytes) for a in sim.d.values() if a is not None)
    for L in (sim.lists, sim.spare_lists):
        if L is not None:
            b += L.nbytes()
    b += sum(int(a.nbytes) for a in sim.scratch.values())
    return b


def _step_for(sim, seconds: float, rebuild_every: int = 500) -> dict:
    from numba import cuda

    ps0, r0, st0 = sim.particle_steps, sim.rebuilds, sim.steps
    t0 = time.perf_counter()
    since = 0
    chunk = 50
    while True:
        sim.advance(chunk)
        since += chunk
        if since >= rebuild_every:
            sim.full_rebuild()
            since = 0
        cuda.synchronize()
        el = time.perf_counter() - t0
        if el >= seconds:
            break
        # chunks of about a second
        rate = (sim.steps - st0) / el
        chunk = int(min(max(10, rate * 1.0), rebuild_every - since if since < rebuild_every else rebuild_every))
    return {
        "wall_s": el,
        "steps": sim.steps - st0,
        "particle_steps_per_s": (sim.particle_steps - ps0) / el,
        "skin_rebuilds": sim.rebuilds - r0,
        "particles_end": sim.n,
    }


def measure_gpu(n: int, law: str, seconds: float, half_list: bool = False) -> dict:
    from numba import cuda

    from hopperflow.engines.gpu.simulation import GpuSimulation, device_name

    s = load_scenario("paper", bed_overrides(n, law))
    t = time.perf_counter()
    bed = lattice_bed(s, n)
    sim = GpuSimulation(s, half_list=half_list)
    sim.add_particles(bed)
    sim.wallset.set_cap(False)
    sim.full_rebuild()
    sim.advance(5)  # compiles the kernels (first call) and warms up
    cuda.synchronize()
    setup = time.perf_counter() - t
    used, total = _device_memory()
    row = {
        "engine": "gpu",
        "lists": "half (atomics)" if half_list else "full",
        "device": device_name(),
        "law": law,
        "particles": n,
        "timestep_s": sim.dt,
        "setup_s": setup,
        "gpu_memory_used_gib": used,
        "gpu_memory_total_gib": total,
        "engine_arrays_gib": _engine_bytes(sim) / 2**30,
        "list_capacity": sim.lists.cap,
    }
    row.update(_step_for(sim, seconds))
    del sim
    return row


def measure_native(n: int, law: str, seconds: float, threads: int) -> dict:
    from hopperflow.engines.native.simulation import Simulation

    s = load_scenario("paper", bed_overrides(n, law))
    sim = Simulation(s, threads=threads)
    sim.add_particles(lattice_bed(s, n))
    sim.wallset.set_cap(False)
    sim.full_rebuild()
    sim.advance(3)  # compile / warm up
    ps0, st0 = sim.particle_steps, sim.steps
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        sim.advance(20)
    el = time.perf_counter() - t0
    return {
        "engine": "native",
        "threads": sim.nchunk,
        "law": law,
        "particles": n,
        "wall_s": el,
        "steps": sim.steps - st0,
        "particle_steps_per_s": (sim.particle_steps - ps0) / el,
    }


def study_paper_auto_particle_steps() -> float:
    from hopperflow.workflows import study as S

    st = S.load_study("paper", engine="gpu")
    total = 0.0
    for c in st.cases:
        sc = copy.deepcopy(c.scenario)
        sc["protocol"]["timestep"] = "auto"
        total += S.estimate_cost(sc, c.name).particle_steps
    return total


def paper_case(seconds: float, throughput_guess: float, n: int = 400_000, run_time: float | None = None) -> dict:
    """The paper's D/d = 10 case through the whole GPU protocol (runner, driver, reporters,
    checkpoints, run directory) from a lattice bed of its 4×10⁵ spheres, for a few simulated
    seconds (as many as fit in about ``seconds`` of wall time at ``throughput_guess``)."""
    from hopperflow.model.timestep import choose_timestep
    from hopperflow.workflows.api import run_scenario

    base = load_scenario("paper", ["protocol.timestep='auto'"])
    dt = choose_timestep(base).dt
    sim_s = float(np.clip(seconds * throughput_guess * dt / n, 0.2, 5.0)) if run_time is None else run_time
    sim_s = round(sim_s, 4)
    s = load_scenario(
        "paper",
        [
            "protocol.timestep='auto'",
            "engine.name='gpu'",
            f"protocol.run_time={sim_s}",
            f"particles.count={n}",
            "output.sample_interval=0.1",
            "name='paper-gpu'",
        ],
    )
    bed = lattice_bed(s, n)
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        res = run_scenario(s, Path(tmp) / "run", from_bed=bed)
        wall = time.perf_counter() - t
    sm = res.summary
    ps = study_paper_auto_particle_steps()
    thr = sm["particle_steps_per_s"]
    return {
        "case": "paper D/d=10",
        "simulated_s": sm["simulated_time_s"],
        "wall_s": wall,
        "particle_steps_per_s": thr,
        "discharged_mass_kg": sm["discharged_mass_kg"],
        "study_paper_auto_particle_steps": ps,
        "study_paper_projected_h": ps / thr / 3600.0,
        "device": sm["engine_info"].get("device"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="400000,2000000,20000")
    ap.add_argument("--laws", default="hertz_history,hertz_mindlin")
    ap.add_argument("--seconds", type=float, default=12.0, help="stepping time per GPU figure")
    ap.add_argument("--native-threads", type=int, default=16)
    ap.add_argument("--native-seconds", type=float, default=20.0)
    ap.add_argument("--no-native", action="store_true")
    ap.add_argument("--no-half", action="store_true", help="skip the half-list (atomics) variant")
    ap.add_argument("--paper-seconds", type=float, default=45.0)
    ap.add_argument("--no-paper", action="store_true")
    ap.add_argument("--paper-particles", type=int, default=400_000, help="(smaller only for smoke tests)")
    ap.add_argument("--paper-run-time", type=float, default=None, help="simulated s (default: fit the time)")
    ap.add_argument("--budget", type=float, default=290.0, help="skip what would start after this many s")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args()
    t_start = time.perf_counter()
    rows: list[dict] = []
    skipped: list[str] = []

    def left() -> float:
        return a.budget - (time.perf_counter() - t_start)

    def save():
        if a.json:
            a.json.write_text(json.dumps({"rows": rows, "skipped": skipped}, indent=2) + "\n")

    sizes = [int(float(x)) for x in a.sizes.split(",") if x]
    laws = [x for x in a.laws.split(",") if x]
    plan = []
    # the target figures first (4×10⁵ hertz_history, the native ratio, the paper projection),
    # then the half-list variant, the other law, the other sizes
    for n in sizes:
        for law in laws:
            plan.append(("gpu", n, law))
            if n == 400_000 and law == "hertz_history":
                if not a.no_native:
                    plan.append(("native", n, law))
                if not a.no_paper:
                    plan.append(("paper", n, law))
                if not a.no_half:
                    plan.append(("gpu-half", n, law))
    if not a.no_paper and not any(k == "paper" for k, _, _ in plan):
        plan.append(("paper", 400_000, "hertz_history"))
    for kind, n, law in plan:
        need = {
            "gpu": a.seconds + 10 + n / 1e5,
            "gpu-half": a.seconds + 10 + n / 1e5,
            "native": a.native_seconds + 40,
            "paper": a.paper_seconds + 30,
        }[kind]
        if left() < need:
            skipped.append(f"{kind} {n} {law} (budget)")
            print(f"skipped {kind} N={n} {law}: not enough of the time budget left", flush=True)
            continue
        try:
            if kind in ("gpu", "gpu-half"):
                r = measure_gpu(n, law, a.seconds, half_list=kind == "gpu-half")
            elif kind == "native":
                r = measure_native(n, law, a.native_seconds, a.native_threads)
            else:
                g = [
                    x
                    for x in rows
                    if x.get("engine") == "gpu"
                    and x["particles"] == 400_000
                    and x["law"] == "hertz_history"
                    and "particle_steps_per_s" in x
                ]
                r = paper_case(
                    a.paper_seconds, g[0]["particle_steps_per_s"] if g else 1e8, a.paper_particles, a.paper_run_time
                )
        except Exception as err:  # noqa: BLE001 - one failed figure must not lose the others
            r = {"engine": kind, "particles": n, "law": law, "error": f"{type(err).__name__}: {err}"}
        rows.append(r)
        print(json.dumps(r), flush=True)
        save()
    # the summary table
    print("\n== GPU engine benchmark ==")
    ratio_ref = {
        (r["particles"], r["law"]): r["particle_steps_per_s"]
        for r in rows
        if r.get("engine") == "native" and "particle_steps_per_s" in r
    }
    for r in rows:
        if "error" in r:
            print(f"{r['engine']:>6} N={r['particles']:>8} {r['law']:<14} ERROR {r['error']}")
        elif r.get("engine") == "gpu":
            nat = ratio_ref.get((r["particles"], r["law"]))
            extra = f"  ×{r['particle_steps_per_s'] / nat:.1f} native" if nat else ""
            print(
                f"   gpu N={r['particles']:>8} {r['law']:<14} {r['lists']:<14} {r['particle_steps_per_s']:.3g} "
                f"particle-steps/s  "
                f"GPU memory used {r['gpu_memory_used_gib']:.2f} GiB (engine arrays "
                f"{r['engine_arrays_gib']:.2f} GiB){extra}  [{r['device']}]"
            )
        elif r.get("engine") == "native":
            print(
                f"native N={r['particles']:>8} {r['law']:<14} {r['particle_steps_per_s']:.3g} particle-steps/s "
                f"({r['threads']} threads)"
            )
        else:
            print(
                f" paper D/d=10: {r['simulated_s']:.3g} s simulated in {r['wall_s']:.0f} s, "
                f"{r['particle_steps_per_s']:.3g} particle-steps/s -> study paper (auto dt, "
                f"{r['study_paper_auto_particle_steps']:.3g} particle-steps) projected "
                f"{r['study_paper_projected_h']:.2f} h on this GPU"
            )
    for sk in skipped:
        print(f"skipped: {sk}")
    save()


if __name__ == "__main__":
    main()
