#!/usr/bin/env bash
# The GPU engine's one prepared check (docs/gpu.md), for a machine with an NVIDIA GPU (written for
# the device tool's nvidia-h100-x1: no network there; its image has Python 3.12 with numba,
# numba-cuda, CuPy, nvidia-ml-py, numpy, scipy, matplotlib, typer, rich, pytest). One call,
# every figure, in this order, each stage under its own time limit so that a slow stage cannot
# eat the next one's (the limits add up to 7 min; nominal about 5.5 min):
#
#   0. the device (nvidia-smi, numba-cuda, CuPy)                                   limit  20 s
#   1. benchmarks/bench_gpu.py --stage bench: lattice beds of 4e5 and 2e6 spheres in the paper
#      hopper, both laws (hertz_history, hertz_mindlin), in the order 4e5 hh, 2e6 hh, 4e5 hm,
#      2e6 hm, then the half list (atomics), the mixed-precision option (histories in float32)
#      and the native engine on 16 cores, all three at 4e5 hertz_history:
#      particle-steps/s, PEAK GPU memory (NVML sampled every 5 ms; also nvidia-smi every 200 ms
#      into nvsmi.csv), the memory estimate beside it, per-kernel times by CUDA events, host
#      reads of the step gate per step                                     budget 190 s, limit 215 s
#   2. the GPU tests (tests/test_gpu.py) on the device instead of numba's simulator  limit 110 s
#   3. benchmarks/bench_gpu.py --stage paper: the paper's D/d = 10 case (4e5 spheres) through
#      the whole protocol for a few simulated seconds, the projected `study paper` wall time,
#      and the measured speed into benchmarks/gpu_speed.json (what `study paper --dry-run
#      --engine gpu` reads; copied under $OUT: commit it)                       limit 110 s
#
# GPU_CHECK_STAGES=bench,tests,paper (default all) reruns only some stages (e.g. a rerun of a
# stage that failed, in the same 15-minute lease). GPU_CHECK_SMOKE=1: the same plumbing on numba's
# CUDA simulator with tiny sizes and the tests marked gpu_smoke (no GPU needed; < 2 min).
#
# Before the call, on the development machine (the missing pure-Python dependencies travel as
# wheels; .whl/ is git-ignored, never commit it):
#
#   python3 -m pip download --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
#     --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
#     -d .whl pydantic==2.14.4 pydantic-core==2.50.5 annotated-types==0.8.0 typing-inspection==0.4.5 \
#     tomli-w==1.2.0 typing-extensions==4.16.0 meshio==5.3.5
#
# (meshio: the runs write .vtu snapshots, output.vtk = true by default; the image has not it)
#
# The call (device tool): run(command="bash benchmarks/gpu_check.sh", carry=[".whl"], timeout_s=480)
# Results under $OUT (7 files, the tool brings back 8 at most): summary.md (the one table, also
# the last lines of the output), check.json (every row, the device, the stages' exit codes and
# times), gpu_speed.json, bench.log, tests.log, paper.log, nvsmi.csv. Record them in
# docs/benchmarks.md and docs/gpu.md with the GPU named; commit benchmarks/gpu_speed.json.
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/gpu_check}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
PY=${PYTHON:-python3}
STAGES=",${GPU_CHECK_STAGES:-bench,tests,paper},"
t0=$(date +%s)
el() { echo $(( $(date +%s) - t0 )); }
if [ "${GPU_CHECK_SMOKE:-0}" != 1 ] && ls .whl/*.whl >/dev/null 2>&1; then
  $PY -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site .whl/*.whl \
    || { echo "wheel install failed"; exit 1; }
  export PYTHONPATH=/tmp/site
fi
export PYTHONPATH=$PWD/src${PYTHONPATH:+:$PYTHONPATH}
if [ "${GPU_CHECK_SMOKE:-0}" = 1 ]; then
  # the plumbing only: numba's CUDA simulator, tiny sizes, the gpu_smoke tests; nothing is
  # written into benchmarks/ (a simulator's speed is no measurement)
  export NUMBA_ENABLE_CUDASIM=1
  DEVICE_TESTS=0
  TEST_ARGS=(-m gpu_smoke)
  BENCH_ARGS=(--sizes 80 --laws hertz_history,hertz_mindlin --seconds 0.3 --kernel-steps 1 --no-native
              --budget 40)
  PAPER_ARGS=(--paper-particles 120 --paper-run-time 0.0005 --paper-seconds 30 --budget 40)
  SPEED_FILE=$OUT/gpu_speed.json
  LIM_BENCH=70; LIM_TESTS=100; LIM_PAPER=60
else
  unset NUMBA_ENABLE_CUDASIM
  DEVICE_TESTS=1
  # -s: the MIXED_DISCHARGE line of the mixed-precision device test; the composed-model tests
  # are left out of this stage (each compiles the native composed kernels, not disk-cached,
  # which the stage's limit was not sized for): tests/test_gpu.py -k composed on a device
  TEST_ARGS=(-s -k "not composed")
  BENCH_ARGS=(--seconds 6 --kernel-steps 20 --native-seconds 10 --budget 190)
  PAPER_ARGS=(--paper-seconds 60 --budget 95)
  SPEED_FILE=benchmarks/gpu_speed.json
  LIM_BENCH=215; LIM_TESTS=110; LIM_PAPER=110
fi
rc_bench=-; rc_tests=-; rc_paper=-; t_bench=-; t_tests=-; t_paper=-

echo "== 0. device"
timeout 20 nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.sm,temperature.gpu --format=csv 2>&1 \
  | tee "$OUT/device.txt"
timeout 20 $PY - <<'EOF' 2>&1 | tee -a "$OUT/device.txt"
import platform, numpy, numba
from numba import cuda
import numba_cuda
print("python", platform.python_version(), "numpy", numpy.__version__, "numba", numba.__version__,
      "numba-cuda", getattr(numba_cuda, "__version__", "?"))
try:
    import cupy
    print("cupy", cupy.__version__)
except Exception as e:
    print("no cupy:", e)
print("cuda available:", cuda.is_available())
d = cuda.get_current_device()
print("device:", getattr(d, "name", "?"), "compute capability", getattr(d, "compute_capability", "?"))
EOF
SMI=""
if [ "${GPU_CHECK_SMOKE:-0}" != 1 ] && command -v nvidia-smi >/dev/null; then
  nvidia-smi --query-gpu=timestamp,memory.used,utilization.gpu,clocks.sm,power.draw --format=csv -lms 200 \
    > "$OUT/nvsmi.csv" 2>&1 &
  SMI=$!
fi

if [[ $STAGES == *,bench,* ]]; then
  echo "== 1. benchmark (limit ${LIM_BENCH} s; elapsed $(el) s)"
  s0=$(date +%s)
  timeout $LIM_BENCH $PY benchmarks/bench_gpu.py --stage bench "${BENCH_ARGS[@]}" --json "$OUT/bench_rows.json" \
    --speed-file "$SPEED_FILE" --speed-copy "$OUT/gpu_speed.json" 2>&1 | tee "$OUT/bench.log"
  rc_bench=${PIPESTATUS[0]}; t_bench=$(( $(date +%s) - s0 ))
  echo "bench exit: $rc_bench ($t_bench s)"
fi

if [[ $STAGES == *,tests,* ]]; then
  echo "== 2. GPU tests (limit ${LIM_TESTS} s; elapsed $(el) s)"
  s0=$(date +%s)
  HOPPERFLOW_GPU_DEVICE=$DEVICE_TESTS NUMBA_NUM_THREADS=16 timeout $LIM_TESTS $PY -m pytest -q -p no:cacheprovider \
    tests/test_gpu.py "${TEST_ARGS[@]}" --durations=8 2>&1 | tee "$OUT/tests.log"
  rc_tests=${PIPESTATUS[0]}; t_tests=$(( $(date +%s) - s0 ))
  echo "tests exit: $rc_tests ($t_tests s)"
fi

if [[ $STAGES == *,paper,* ]]; then
  echo "== 3. the paper's D/d = 10 case (limit ${LIM_PAPER} s; elapsed $(el) s)"
  s0=$(date +%s)
  timeout $LIM_PAPER $PY benchmarks/bench_gpu.py --stage paper "${PAPER_ARGS[@]}" --json "$OUT/bench_rows.json" \
    --speed-file "$SPEED_FILE" --speed-copy "$OUT/gpu_speed.json" 2>&1 | tee "$OUT/paper.log"
  rc_paper=${PIPESTATUS[0]}; t_paper=$(( $(date +%s) - s0 ))
  echo "paper exit: $rc_paper ($t_paper s)"
fi
[ -n "$SMI" ] && kill "$SMI" 2>/dev/null

# one JSON and one table under $OUT
RC_BENCH=$rc_bench RC_TESTS=$rc_tests RC_PAPER=$rc_paper T_BENCH=$t_bench T_TESTS=$t_tests T_PAPER=$t_paper \
  T_ALL=$(el) SMOKE=${GPU_CHECK_SMOKE:-0} OUTDIR=$OUT timeout 30 $PY - <<'EOF'
import json, os, re, sys
from pathlib import Path
sys.path.insert(0, "benchmarks")
from bench_gpu import summary_lines
out = Path(os.environ["OUTDIR"])
rows_f = out / "bench_rows.json"
data = json.loads(rows_f.read_text()) if rows_f.exists() else {"rows": [], "skipped": []}
tests = ""
if (out / "tests.log").exists():
    tl = [ln for ln in (out / "tests.log").read_text().splitlines() if re.search(r"\d+ (passed|failed|error)", ln)]
    tests = tl[-1].strip("= ") if tl else "no pytest summary line"
mixed = None
if (out / "tests.log").exists():
    ml = re.findall(r"MIXED_DISCHARGE (\{.*?\})", (out / "tests.log").read_text())
    mixed = json.loads(ml[-1]) if ml else None
peak_smi = None
if (out / "nvsmi.csv").exists():
    vals = [int(m.group(1)) for m in re.finditer(r", (\d+) MiB", (out / "nvsmi.csv").read_text())]
    peak_smi = max(vals) if vals else None
stages = {k: {"exit": os.environ[f"RC_{k.upper()}"], "wall_s": os.environ[f"T_{k.upper()}"]} for k in ("bench", "tests", "paper")}
check = {
    "smoke": os.environ["SMOKE"] == "1",
    "device": (out / "device.txt").read_text() if (out / "device.txt").exists() else "",
    "stages": stages,
    "total_wall_s": int(os.environ["T_ALL"]),
    "tests": tests,
    "nvidia_smi_peak_used_mib": peak_smi,
    "mixed_precision_discharge": mixed,
    **data,
}
(out / "check.json").write_text(json.dumps(check, indent=2) + "\n")
lines = summary_lines(data["rows"], data["skipped"])
dev = [ln for ln in check["device"].splitlines() if ln.strip()]
smi = [ln for ln in dev if "MiB" in ln and not ln.startswith("name")]  # nvidia-smi's row
lines.insert(0, "device: " + " / ".join(smi[:1] + [ln for ln in dev if ln.startswith(("device:", "python"))]) + "\n")
lines.append("")
lines.append(f"tests: {tests or '(not run)'}; stages (exit, s): " + ", ".join(f"{k} {v['exit']} {v['wall_s']}" for k, v in stages.items())
             + f"; total {os.environ['T_ALL']} s; nvidia-smi peak used {peak_smi} MiB")
if mixed:
    lines.append(f"mixed precision discharge: {mixed['mixed_kg']:.4g} kg; native seeds {mixed['native_kg']} kg")
(out / "summary.md").write_text("\n".join(lines) + "\n")
print("\n== summary (" + ("SMOKE: simulator, not a measurement" if check["smoke"] else "device") + ")")
print("\n".join(lines))
EOF
rm -f "$OUT/device.txt" "$OUT/bench_rows.json"   # both are inside check.json (8 files come back at most)
[ "$rc_tests" = 0 ] || [ "$rc_tests" = - ]
