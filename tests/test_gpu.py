"""The GPU engine against the native engine, through numba's CUDA simulator (CI has no GPU).

The simulator must be switched on before numba.cuda is first imported and must not change the
other tests' numba, so every check runs in a subprocess (tests/gpu_checks.py) with
NUMBA_ENABLE_CUDASIM=1. On a machine with a GPU, benchmarks/gpu_check.sh runs the same checks
on the device (HOPPERFLOW_GPU_DEVICE=1: no simulator).
"""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HAVE_NUMBA_CUDA = importlib.util.find_spec("numba_cuda") is not None
ON_DEVICE = os.environ.get("HOPPERFLOW_GPU_DEVICE") == "1"

needs_numba_cuda = pytest.mark.skipif(not HAVE_NUMBA_CUDA, reason="needs the gpu extra (numba-cuda)")
pytestmark = pytest.mark.gpu
# gpu_smoke: the subset benchmarks/gpu_check.sh runs with GPU_CHECK_SMOKE=1 (the simulator, < 2 min)
smoke = pytest.mark.gpu_smoke


def _env(simulator: bool) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("NUMBA_ENABLE_CUDASIM", None)
    if simulator:
        env["NUMBA_ENABLE_CUDASIM"] = "1"
    env.setdefault("NUMBA_NUM_THREADS", "2")
    return env


def check(name: str, *args: str, simulator: bool | None = None) -> dict:
    sim = (not ON_DEVICE) if simulator is None else simulator
    r = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "gpu_checks.py"), name, *args],
        env=_env(sim),
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])[name]


@needs_numba_cuda
@pytest.mark.parametrize(
    "law,lists",
    [
        pytest.param("hertz_history", "full", marks=smoke),
        ("hertz_mindlin", "full"),
        pytest.param("hertz_history", "half", marks=smoke),
    ],
)
def test_static_forces_torques_histories_equal_native(law, lists):
    """300 polydisperse spheres pressed into each other and into the hopper walls, random
    velocities, spins and histories: one force evaluation agrees with the native engine (the
    default full list on both laws; the alternative half list with atomics)."""
    r = check("static", law, "300", lists)
    for k in ("f", "tq", "v", "w", "whist", "hist"):
        assert r[k] <= 1e-12, (k, r)
    assert r["touching"] > 100 and r["wall_contacts"] > 20


@needs_numba_cuda
@pytest.mark.parametrize(
    "model,lists",
    [("jkr-epsd-marshall", "full"), ("jkr-sds-sds", "half")],
)
def test_composed_model_static_forces_torques_histories_equal_native(model, lists):
    """A contact model composed of sub-models (gpu_checks.MODELS: jkr + mindlin + epsd rolling
    + marshall twisting on the full list; jkr + mindlin_rescale + sds rolling + sds twisting on
    the half list with atomics) on the 300 pressed spheres with random velocities, spins and
    history rows (slip, a_prev, rolling, twist, touch flag), some pairs and wall contacts placed
    just apart inside and beyond jkr's beyond-contact range: one force evaluation gives the
    native kernels_model's forces, torques and every history column within 1e-12, and contacts
    apart but kept (flag set, δ_sep < δ < 0) exist. About 25-55 s each in the simulator (most of
    it the native composed kernels' compile, which is not disk-cached)."""
    r = check("static", model, "300", lists)
    for k in ("f", "tq", "v", "w", "whist", "hist"):
        assert r[k] <= 1e-12, (k, r)
    assert r["touching"] > 100 and r["wall_contacts"] > 20
    assert r["kept_apart"] >= 5 and r["wall_kept_apart"] >= 2, r


@needs_numba_cuda
def test_composed_model_step_loop_follows_native():
    """The composed model (jkr + mindlin + epsd + marshall) through the batched step loop: 40
    falling spheres, 40 steps with skin rebuilds (history rows carried by k_transfer_full): the
    same rebuilds and trajectory as the native kernels_model (positions to 1e-12 m)."""
    r = check("steploop", "jkr-epsd-marshall", "40", "40")
    assert r["rebuilds"] >= 2 and r["dx"] < 1e-12 and r["dv"] < 1e-12 and r["touching"] > 0, r


@needs_numba_cuda
def test_step_loop_with_the_half_list_follows_native():
    """The half list with atomics through the batched step loop (its force zeroing gated too):
    the same rebuilds and trajectory as the native engine over 40 steps."""
    r = check("steploop", "hertz_history", "40", "40", "float64", "half")
    assert r["rebuilds"] >= 2 and r["dx"] < 1e-12 and r["dv"] < 1e-12


@needs_numba_cuda
def test_mixed_precision_runs_and_stays_close_to_float64():
    """The mixed-precision option (pair histories stored in float32, contacts computed in
    float64; off by default): one force evaluation within 1e-6 of the native float64 engine,
    and not equal to it (the float32 storage is in effect); 40 steps with skin rebuilds: the
    same rebuilds, positions within 1e-9 m, velocities within 1e-5. Whether it keeps the
    discharge within the native seed-to-seed spread is for the device check to measure."""
    r = check("static", "hertz_mindlin", "300", "full", "mixed")
    assert r["hist"] <= 1e-6 and r["f"] <= 1e-6
    assert r["hist"] > 1e-10, r  # rounded to float32: not the float64 result
    r = check("steploop", "hertz_mindlin", "40", "40", "mixed")
    assert r["rebuilds"] >= 2 and r["dx"] < 1e-9


@needs_numba_cuda
def test_unknown_precision_is_refused_by_name():
    r = check("bad_precision", "half")
    assert all("'half'" in m and "float64, mixed" in m for m in r["messages"]) and len(r["messages"]) == 2


@needs_numba_cuda
@smoke
def test_wall_candidates_closed_extent_rule_equal_native():
    """After a rebuild the GPU wall-candidate masks equal the native engine's, sphere by sphere
    (by pid): the closed-extent rule wall_reach < r + skin (docs/physics.md), which on this bed gives
    other masks than the old face-region rule; the simulation built without a scenario."""
    r = check("candidates", "hertz_history", "300")
    assert r["differ_from_face_rule"] > 0 and r["candidates"] > 0


@needs_numba_cuda
@smoke
def test_law_with_its_own_scalar_is_refused_in_one_line():
    """The GPU kernels are compiled for the built-in laws: a registered law's own scalar is
    refused with a line naming the law and the way out (--engine native)."""
    r = check("own_scalar_law")
    assert "toy_law" in r["message"]


@needs_numba_cuda
@pytest.mark.slow
def test_resume_from_checkpoint_state_is_exact():
    """A GPU simulation restarted from a checkpoint state (skin rebuilds and a re-sort after it)
    follows the uninterrupted one bit for bit; the native engine resumes the GPU state too."""
    r = check("resume", "hertz_history", "80")
    assert r["rebuilds"] > 2
    assert r["native_vs_gpu_dx"] < 1e-12


@needs_numba_cuda
def test_bed_with_history_from_gpu_starts_native_and_gpu_alike():
    """bed.npz as the GPU engine writes it (pairs and wall histories) restores the same
    histories in the native and the GPU engine, and both then follow the same trajectory."""
    r = check("bed", "hertz_mindlin", "80")
    assert r["pairs"] > 10 and r["native_vs_gpu_dx"] < 1e-12


@needs_numba_cuda
@pytest.mark.slow
def test_fill_and_discharge_agrees_with_native():
    """The whole protocol (insertion waves, fill with the cap, release, discharge, removal at the
    box) on 100 spheres: the same inserted count as the native engine, and a discharged mass
    within the native engine's run-to-run spread (three seeds)."""
    g = check("discharge", "hertz_history", "gpu", "12345")
    assert g["engine"] == "gpu" and g["device"]
    assert g["versions_engine"] == "gpu" and g["versions_device"] == g["device"]  # versions.json names the GPU
    natives = [check("discharge", "hertz_history", "native", seed, simulator=False) for seed in ("12345", "1", "2")]
    assert g["inserted"] == natives[0]["inserted"] == 100
    lo = min(n["discharged"] for n in natives)
    hi = max(n["discharged"] for n in natives)
    m = 3000 * 3.141592653589793 / 6 * 0.06**3  # one sphere
    assert lo - m <= g["discharged"] <= hi + m, (g, natives)
    assert g["discharged"] > 20 * m


@needs_numba_cuda
@smoke
def test_step_loop_reads_the_device_only_per_batch_and_follows_native():
    """The step loop without a host read per step (docs/gpu.md): 40 falling spheres over 40 steps
    in two advances, with several skin rebuilds decided on the device: the same rebuilds and the
    same trajectory as the native engine, and the host read the device's gate at most twice per
    rebuild (plus the advances' ends), under half as often as there were steps."""
    r = check("steploop", "hertz_history", "40", "40")
    assert r["rebuilds"] >= 2 and r["dx"] < 1e-12 and r["dv"] < 1e-12
    assert r["gate_reads"] < 20 and r["launched_steps"] >= r["steps"] == 40


@needs_numba_cuda
@smoke
def test_scenario_larger_than_the_device_memory_is_refused_before_the_fill():
    """With the free device memory given as 1 GiB (HOPPERFLOW_GPU_FREE_BYTES), a 4e5-sphere
    scenario (about 1.8 GiB) is refused when the GPU simulation is set up, before any sphere is
    inserted: one line with the field, the estimate and the free memory; 100 spheres fit."""
    r = check("memory_refusal", "400000", str(2**30))
    assert r["refused"] and "particles.count = 400000" in r["message"] and "1.00 GiB free" in r["message"]
    r = check("memory_refusal", "100", str(2**30))
    assert not r["refused"]


@needs_numba_cuda
@pytest.mark.slow
@pytest.mark.skipif(not ON_DEVICE, reason="a device check (minutes in the simulator): benchmarks/gpu_check.sh")
def test_mixed_precision_discharge_within_the_native_seed_spread():
    """On a device only: the whole protocol on 100 spheres with the mixed-precision option
    (histories in float32): the discharged mass within the native engine's spread over three
    seeds (± one sphere), as the float64 GPU engine is. One line MIXED_DISCHARGE {...} in the
    output (gpu_check.sh runs pytest with -s and puts it into check.json)."""
    g = check("discharge", "hertz_history", "gpu-mixed", "12345")
    natives = [check("discharge", "hertz_history", "native", seed, simulator=False) for seed in ("12345", "1", "2")]
    lo = min(n["discharged"] for n in natives)
    hi = max(n["discharged"] for n in natives)
    m = 3000 * 3.141592653589793 / 6 * 0.06**3  # one sphere
    print(
        "MIXED_DISCHARGE " + json.dumps({"mixed_kg": g["discharged"], "native_kg": [n["discharged"] for n in natives]})
    )
    assert g["precision"] == "mixed" and g["inserted"] == natives[0]["inserted"]
    assert lo - m <= g["discharged"] <= hi + m, (g, natives)


@needs_numba_cuda
def test_every_kernel_types_and_lowers_for_sm90():
    """The simulator runs the kernels as Python; this compiles them (type inference and lowering
    to NVVM IR, no GPU needed) for an H100 with the engine's argument types."""
    r = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "gpu_typecheck.py")],
        env=_env(False),
        capture_output=True,
        text=True,
        timeout=600,
    )
    if r.returncode == 3:
        pytest.skip(r.stdout.strip())
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-4000:]
    assert r.stdout.count("ok ") >= 20


def _cli_gpu(tmp_path, prelude: str = "", verb: str = "run", what: str = "quick") -> subprocess.CompletedProcess:
    code = (
        f"import sys\n{prelude}\nfrom hopperflow.cli import main\n"
        f"sys.argv = ['hopperflow', {verb!r}, {what!r}, '--engine', 'gpu', '--out', {str(tmp_path / 'run')!r}]\n"
        "main()\n"
    )
    return subprocess.run([sys.executable, "-c", code], env=_env(False), capture_output=True, text=True, timeout=300)


def _one_line_exit_2(r, *words):
    assert r.returncode == 2, r.stdout + r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for w in words:
        assert w in lines[0], lines[0]


def test_engine_gpu_without_the_extra_exits_2_with_one_line(tmp_path):
    r = _cli_gpu(tmp_path, "sys.modules['numba_cuda'] = None  # as if the gpu extra were not installed")
    _one_line_exit_2(r, "numba-cuda", "hopperflow[gpu]")
    assert not (tmp_path / "run").exists()


@needs_numba_cuda
def test_engine_gpu_without_a_device_exits_2_with_one_line(tmp_path):
    r0 = subprocess.run(
        [sys.executable, "-c", "from numba import cuda; print(cuda.is_available())"],
        env=_env(False),
        capture_output=True,
        text=True,
        timeout=300,
    )
    if r0.stdout.strip() == "True":
        pytest.skip("this machine has a CUDA device")
    r = _cli_gpu(tmp_path)
    _one_line_exit_2(r, "CUDA device", "hopperflow[gpu]")
    assert not (tmp_path / "run").exists()


@needs_numba_cuda
def test_study_engine_gpu_without_a_device_exits_2_with_one_line(tmp_path):
    r0 = subprocess.run(
        [sys.executable, "-c", "from numba import cuda; print(cuda.is_available())"],
        env=_env(False),
        capture_output=True,
        text=True,
        timeout=300,
    )
    if r0.stdout.strip() == "True":
        pytest.skip("this machine has a CUDA device")
    r = _cli_gpu(tmp_path, verb="study", what="paper-mini")
    _one_line_exit_2(r, "CUDA device", "hopperflow[gpu]")
    assert not (tmp_path / "run").exists()
