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
the driver does at each sample. GPU memory: the PEAK of the device's used memory over the row
(set-up, stepping and re-sorts), sampled every 5 ms by a thread through NVML (nvidia-ml-py;
else nvidia-smi), with the used memory before the row, the engine's own arrays at the end and
the estimate of engines/gpu/memory.py beside it. Per-kernel times: CUDA events around each
launch of ``--kernel-steps`` steps (pair forces, finish, a skin rebuild, a full re-sort, the
gate read), on the first size of each law.

Stages (``--stage``): ``bench`` (the GPU rows, both laws, the sizes in order 4×10⁵, 2×10⁶,
then the half-list variant and the native ratio, each skipped when ``--budget`` is spent) and
``paper`` (the paper's D/d = 10 case for a few simulated seconds, the study projection, and
the measured speed written to ``--speed-file`` for ``study paper --dry-run --engine gpu``).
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

    from hopperflow.engines.gpu.kernels import SIMULATOR

    if SIMULATOR:
        return float("nan"), float("nan")
    free, total = cuda.current_context().get_memory_info()
    return (total - free) / 2**30, total / 2**30


class MemSampler:
    """The device's used memory (bytes), sampled every ``period`` s on a thread, through NVML
    (nvidia-ml-py) or else ``nvidia-smi -lms``; ``peak()`` since the last ``reset()``. None
    where neither is there (the simulator)."""

    def __init__(self, period: float = 0.005):
        import threading

        self.period = period
        self.source = None
        self._peak = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._proc = None
        try:
            import pynvml

            pynvml.nvmlInit()
            h = pynvml.nvmlDeviceGetHandleByIndex(0)
            self._read = lambda: int(pynvml.nvmlDeviceGetMemoryInfo(h).used)
            self._read()
            self.source = "nvml"
        except Exception:  # noqa: BLE001 - no NVML: nvidia-smi, or nothing
            self._read = None
        if self.source is None:
            import shutil
            import subprocess

            if shutil.which("nvidia-smi"):
                self._proc = subprocess.Popen(
                    ["nvidia-smi", "--query-gpu=memory.used", "--format=csv,noheader,nounits", "-lms", "50"],
                    stdout=subprocess.PIPE,
                    stderr=subprocess.DEVNULL,
                    text=True,
                )
                self.source = "nvidia-smi 50 ms"
        if self.source is not None:
            self._t = threading.Thread(target=self._run, daemon=True)
            self._t.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                if self._read is not None:
                    u = self._read()
                    self._stop.wait(self.period)
                else:
                    line = self._proc.stdout.readline()  # type: ignore[union-attr]
                    if not line:
                        return
                    u = int(float(line.strip().split()[0])) * 2**20
            except Exception:  # noqa: BLE001
                return
            with self._lock:
                self._peak = max(self._peak, u)

    def reset(self) -> None:
        with self._lock:
            self._peak = 0

    def peak(self) -> int | None:
        if self.source is None:
            return None
        with self._lock:
            return self._peak

    def close(self) -> None:
        self._stop.set()
        if self._proc is not None:
            self._proc.terminate()


SAMPLER: MemSampler | None = None


def _free_pending() -> None:
    """Let numba free what it has queued (deallocations are deferred), so that the next row's
    baseline is its own."""
    import gc

    from numba import cuda

    gc.collect()
    try:
        cuda.current_context().deallocations.clear()
    except Exception:  # noqa: BLE001 - the simulator has none
        pass


class _HostEvent:
    """The simulator's stand-in for a CUDA timing event (its own Event takes no arguments and
    times nothing): the host clock at record(); the smoke mode runs the plumbing with it."""

    def record(self) -> None:
        self.t = time.perf_counter()

    def synchronize(self) -> None:
        pass


def _event():
    from numba import cuda

    from hopperflow.engines.gpu.kernels import SIMULATOR

    return _HostEvent() if SIMULATOR else cuda.event(timing=True)


def _elapsed_ms(a, b) -> float:
    if isinstance(a, _HostEvent):
        return 1e3 * (b.t - a.t)
    from numba import cuda

    return float(cuda.event_elapsed_time(a, b))


def kernel_times(sim, steps: int) -> dict:
    """Milliseconds per launch of each kernel of the step loop, by CUDA events around each
    launch over ``steps`` steps (launched as run_steps does, no host read in between), and of a
    skin rebuild (rebuild_lists), a full re-sort (full_rebuild) and one gate read (host clock).
    In the simulator: host-clock stand-ins (the plumbing only, no figure)."""
    from hopperflow.engines.gpu import kernels as GK

    gate = GK.new_gate()
    ev = [_event() for _ in range(2 * steps + 1)]
    ev[0].record()
    for j in range(steps):
        GK.pair_forces(sim, gate)
        ev[2 * j + 1].record()
        GK.finish(sim, j + 1 < steps, gate)  # the last without the next first half (as run_steps)
        ev[2 * j + 2].record()
    ev[-1].synchronize()
    pair = [_elapsed_ms(ev[2 * j], ev[2 * j + 1]) for j in range(steps)]
    fin = [_elapsed_ms(ev[2 * j + 1], ev[2 * j + 2]) for j in range(steps)]
    halted = int(gate.copy_to_host()[GK.GATE_MOVED])
    out = {
        "steps_timed": steps,
        "stale_during_timing": halted,  # 1: some launches were gated no-ops (times then low)
        "pair_forces_ms": float(np.median(pair)),
        "finish_ms": float(np.median(fin)),
        "step_ms": float(np.median(np.add(pair, fin))),
    }
    a, b = _event(), _event()
    t = time.perf_counter()
    gate.copy_to_host()
    out["gate_read_ms"] = 1e3 * (time.perf_counter() - t)
    a.record()
    GK.rebuild_lists(sim)
    b.record()
    b.synchronize()
    out["skin_rebuild_ms"] = _elapsed_ms(a, b)
    t = time.perf_counter()
    a.record()
    sim.full_rebuild()
    b.record()
    b.synchronize()
    out["full_resort_ms"] = _elapsed_ms(a, b)
    out["full_resort_wall_ms"] = 1e3 * (time.perf_counter() - t)
    sim._touch()
    return out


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
    chunk = 10  # the first chunk short (then about a second of steps each)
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


def measure_gpu(
    n: int, law: str, seconds: float, half_list: bool = False, kernel_steps: int = 0, precision: str = "float64"
) -> dict:
    from numba import cuda

    from hopperflow.engines.gpu import memory as GM
    from hopperflow.engines.gpu.simulation import GpuSimulation, device_name

    s = load_scenario("paper", bed_overrides(n, law))
    _free_pending()
    base_used, total = _device_memory()
    if SAMPLER is not None:
        SAMPLER.reset()
    t = time.perf_counter()
    bed = lattice_bed(s, n)
    sim = GpuSimulation(s, half_list=half_list, precision=precision)
    sim.add_particles(bed)
    sim.wallset.set_cap(False)
    sim.full_rebuild()
    sim.advance(5)  # compiles the kernels (first call) and warms up
    cuda.synchronize()
    setup = time.perf_counter() - t
    used, total = _device_memory()
    est = GM.estimate_device_bytes(
        sim.n, int(sim.walls.shape[0]), sim.ncell, sim.lists.cap, np.dtype(sim.hist_dtype).itemsize
    )
    row = {
        "engine": "gpu",
        "lists": ("half (atomics)" if half_list else "full") + (" mixed" if precision == "mixed" else ""),
        "precision": precision,
        "device": device_name(),
        "law": law,
        "particles": n,
        "timestep_s": sim.dt,
        "setup_s": setup,
        "gpu_memory_before_gib": base_used,
        "gpu_memory_used_after_setup_gib": used,
        "gpu_memory_total_gib": total,
        "list_capacity": sim.lists.cap,
        "estimate_gib": est["total"] / 2**30,
    }
    sim.step_stats.clear()
    row.update(_step_for(sim, seconds))
    st = dict(sim.step_stats)
    row["gate_reads_per_step"] = st.get("gate_reads", 0) / max(1, st.get("steps", 1))
    row["launched_per_step"] = st.get("launched_steps", 0) / max(1, st.get("steps", 1))
    if kernel_steps:
        row["kernels"] = kernel_times(sim, kernel_steps)
    cuda.synchronize()
    row["engine_arrays_gib"] = _engine_bytes(sim) / 2**30
    peak = SAMPLER.peak() if SAMPLER is not None else None
    row["gpu_memory_peak_gib"] = None if peak is None else peak / 2**30
    row["gpu_memory_peak_source"] = None if SAMPLER is None else SAMPLER.source
    del sim
    _free_pending()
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


def speed_record(rows: list[dict], paper: dict | None, simulator: bool) -> dict:
    """What ``study paper --dry-run --engine gpu`` reads (benchmarks/gpu_speed.json): the
    device, when, and the measured particle-steps/s (the paper case through the whole protocol
    when it ran, else the 4×10⁵ hertz_history bench row)."""
    import datetime

    bench = {
        f"{r['law']} N={r['particles']} {r['lists']}": r["particle_steps_per_s"]
        for r in rows
        if r.get("engine") == "gpu" and "particle_steps_per_s" in r
    }
    thr, src = None, None
    if paper and "particle_steps_per_s" in paper:
        thr, src = (
            paper["particle_steps_per_s"],
            "paper D/d=10 case through the whole protocol (bench_gpu.py --stage paper)",
        )
    else:
        g = [
            r
            for r in rows
            if r.get("engine") == "gpu"
            and r.get("law") == "hertz_history"
            and r.get("lists") == "full"
            and "particle_steps_per_s" in r
        ]
        if g:
            thr, src = g[0]["particle_steps_per_s"], f"bench row hertz_history N={g[0]['particles']} (bench_gpu.py)"
    dev = (paper or {}).get("device") or next((r.get("device") for r in rows if r.get("device")), None)
    return {
        "device": dev,
        "simulator": simulator,
        "measured_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "command": "bash benchmarks/gpu_check.sh",
        "particle_steps_per_s": thr,
        "source": src,
        "bench_particle_steps_per_s": bench,
        "study_paper_projected_h": (paper or {}).get("study_paper_projected_h"),
    }


def summary_lines(rows: list[dict], skipped: list[str]) -> list[str]:
    """The one table of the check (rows of the bench and the paper stage)."""
    nat = {
        (r["particles"], r["law"]): r["particle_steps_per_s"]
        for r in rows
        if r.get("engine") == "native" and "particle_steps_per_s" in r
    }

    def g(x, fmt):
        return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)

    out = [
        "| what | N | law | lists | particle-steps/s | peak GPU mem GiB | estimate GiB | step ms (pair+finish) "
        "| rebuild ms | re-sort ms | gate reads/step | vs native |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        if "error" in r:
            out.append(f"| {r.get('engine')} | {r.get('particles')} | {r.get('law')} | | ERROR {r['error']} |||||||")
        elif r.get("engine") == "gpu":
            k = r.get("kernels") or {}
            ref = nat.get((r["particles"], r["law"]))
            out.append(
                f"| gpu | {r['particles']} | {r['law']} | {r['lists']} | {r['particle_steps_per_s']:.3g} "
                f"| {g(r.get('gpu_memory_peak_gib'), '.2f')} | {r['estimate_gib']:.2f} "
                f"| {g(k.get('step_ms'), '.3f')} ({g(k.get('pair_forces_ms'), '.3f')}+{g(k.get('finish_ms'), '.3f')}) "
                f"| {g(k.get('skin_rebuild_ms'), '.2f')} | {g(k.get('full_resort_ms'), '.1f')} "
                f"| {r['gate_reads_per_step']:.3f} | {'x%.1f' % (r['particle_steps_per_s'] / ref) if ref else '-'} |"
            )
        elif r.get("engine") == "native":
            out.append(
                f"| native ({r['threads']} threads) | {r['particles']} | {r['law']} | half CSR "
                f"| {r['particle_steps_per_s']:.3g} | | | | | | | |"
            )
        elif r.get("case"):
            out.append(
                f"| {r['case']}: {r['simulated_s']:.3g} s simulated in {r['wall_s']:.0f} s | {r.get('particles', '')} "
                f"| hertz_history | full | {r['particle_steps_per_s']:.3g} | | | | | | | "
                f"study paper (auto dt) projected {r['study_paper_projected_h']:.2f} h |"
            )
    for sk in skipped:
        out.append(f"| skipped: {sk} |||||||||||")
    return out


def main() -> None:
    global SAMPLER
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stage", choices=("bench", "paper", "all"), default="all")
    ap.add_argument("--sizes", default="400000,2000000")
    ap.add_argument("--laws", default="hertz_history,hertz_mindlin")
    ap.add_argument("--seconds", type=float, default=8.0, help="stepping time per GPU figure")
    ap.add_argument("--kernel-steps", type=int, default=20, help="steps timed by CUDA events (0: none)")
    ap.add_argument("--native-threads", type=int, default=16)
    ap.add_argument("--native-seconds", type=float, default=15.0)
    ap.add_argument("--no-native", action="store_true")
    ap.add_argument("--no-half", action="store_true", help="skip the half-list (atomics) variant")
    ap.add_argument("--no-mixed", action="store_true", help="skip the mixed-precision variant")
    ap.add_argument("--paper-seconds", type=float, default=40.0)
    ap.add_argument("--paper-particles", type=int, default=400_000, help="(smaller only for smoke tests)")
    ap.add_argument("--paper-run-time", type=float, default=None, help="simulated s (default: fit the time)")
    ap.add_argument("--budget", type=float, default=200.0, help="skip what would start after this many s")
    ap.add_argument("--json", type=Path, default=None, help="all rows (updated after each)")
    ap.add_argument("--table", type=Path, default=None, help="the summary table (markdown)")
    ap.add_argument("--speed-file", type=Path, default=None, help="(paper stage) where to write the measured speed")
    ap.add_argument("--speed-copy", type=Path, default=None, help="a second copy of it (e.g. under $OUT)")
    a = ap.parse_args()
    t_start = time.perf_counter()
    rows: list[dict] = []
    skipped: list[str] = []
    if a.json and a.json.exists() and a.stage == "paper":  # the bench stage's rows, then the paper row
        old = json.loads(a.json.read_text())
        rows, skipped = old.get("rows", []), old.get("skipped", [])
    from hopperflow.engines.gpu.kernels import SIMULATOR

    SAMPLER = None if SIMULATOR else MemSampler()

    def left() -> float:
        return a.budget - (time.perf_counter() - t_start)

    def save():
        if a.json:
            a.json.write_text(json.dumps({"rows": rows, "skipped": skipped}, indent=2) + "\n")

    sizes = [int(float(x)) for x in a.sizes.split(",") if x]
    laws = [x for x in a.laws.split(",") if x]
    plan: list[tuple[str, int, str]] = []
    if a.stage in ("bench", "all"):
        # the target figures first, every size of the first law, then the other law; then the
        # half-list variant and the native ratio (a failed or skipped row loses no other)
        for law in laws:
            for n in sizes:
                plan.append(("gpu", n, law))
        if not a.no_half:
            plan.append(("gpu-half", sizes[0], laws[0]))
        if not a.no_mixed:
            plan.append(("gpu-mixed", sizes[0], laws[0]))
        if not a.no_native:
            plan.append(("native", sizes[0], laws[0]))
    if a.stage in ("paper", "all"):
        plan.append(("paper", a.paper_particles, "hertz_history"))
    timed = set()
    for kind, n, law in plan:
        need = {
            "gpu": a.seconds + 5 + n / 2e5,
            "gpu-half": a.seconds + 5 + n / 2e5,
            "gpu-mixed": a.seconds + 5 + n / 2e5,
            "native": a.native_seconds + 30,
            "paper": 0.5 * a.paper_seconds,
        }[kind]
        if left() < need:
            skipped.append(f"{kind} {n} {law} (budget)")
            print(f"skipped {kind} N={n} {law}: not enough of the time budget left", flush=True)
            continue
        t_row = time.perf_counter()
        try:
            if kind in ("gpu", "gpu-half", "gpu-mixed"):
                ks = a.kernel_steps if (kind, law) not in timed else 0
                timed.add((kind, law))
                r = measure_gpu(
                    n,
                    law,
                    a.seconds,
                    half_list=kind == "gpu-half",
                    kernel_steps=ks,
                    precision="mixed" if kind == "gpu-mixed" else "float64",
                )
            elif kind == "native":
                r = measure_native(n, law, a.native_seconds, a.native_threads)
            else:
                g = [
                    x
                    for x in rows
                    if x.get("engine") == "gpu" and x["law"] == "hertz_history" and "particle_steps_per_s" in x
                ]
                pps = min(a.paper_seconds, max(10.0, left() - 20.0))
                r = paper_case(pps, g[0]["particle_steps_per_s"] if g else 1e8, n, a.paper_run_time)
                r["particles"] = n
        except Exception as err:  # noqa: BLE001 - one failed figure must not lose the others
            r = {"engine": kind, "particles": n, "law": law, "error": f"{type(err).__name__}: {err}"}
        r["row_wall_s"] = time.perf_counter() - t_row
        rows.append(r)
        print(json.dumps(r), flush=True)
        save()
    if SAMPLER is not None:
        SAMPLER.close()
    if a.speed_file or a.speed_copy:  # the bench rows' speed, replaced by the paper case's when it ran
        paper = next((r for r in rows if r.get("case")), None)
        rec = speed_record(rows, paper, SIMULATOR)
        for f in (a.speed_file, a.speed_copy):
            if f is not None and rec["particle_steps_per_s"]:
                f.write_text(json.dumps(rec, indent=2) + "\n")
                print(f"wrote {f}", flush=True)
    lines = summary_lines(rows, skipped)
    print("\n== GPU engine check ==")
    print("\n".join(lines))
    if a.table:
        a.table.write_text("\n".join(lines) + "\n")
    save()


if __name__ == "__main__":
    main()
