#!/usr/bin/env bash
# The GPU engine's one prepared check, for a machine with an NVIDIA GPU (written for the device
# tool's nvidia-h100-x1: no network there; Python 3.12 with numba, numba-cuda, CuPy, numpy,
# scipy, matplotlib, typer, rich installed). Whole run: about 6 minutes (limit 8), each part
# under its own timeout, so that a rerun fits in the same 15-minute lease.
#
#   1. the GPU tests (tests/test_gpu.py) on the device instead of numba's simulator;
#   2. benchmarks/bench_gpu.py: settled discharging beds of 4e5, 2e6 and 2e4 spheres on both
#      laws (particle-steps/s, GPU memory), the native engine on the same 4e5 bed with all 16
#      cores (the ratio), the paper's D/d = 10 case for a few simulated seconds through the
#      whole protocol, and the projected wall time of `study paper` with auto dt.
#
# Before the call, on the development machine (the missing pure-Python dependencies travel as
# wheels; .whl/ is git-ignored, never commit it):
#
#   python3 -m pip download --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
#     --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
#     -d .whl pydantic==2.14.4 pydantic-core==2.50.5 annotated-types==0.8.0 typing-inspection==0.4.5 \
#     tomli-w==1.2.0 typing-extensions==4.16.0
#
# The call (device tool): run(command="bash benchmarks/gpu_check.sh", carry=[".whl"], timeout_s=480)
# Results: $OUT/tests.log, $OUT/bench.log, $OUT/bench_gpu.json (the last lines of the output are
# the summary table). Record them in docs/benchmarks.md with the GPU named.
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/gpu_check}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
PY=${PYTHON:-python3}
t0=$(date +%s)
if [ "${GPU_CHECK_SMOKE:-0}" != 1 ] && ls .whl/*.whl >/dev/null 2>&1; then
  $PY -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site .whl/*.whl \
    || { echo "wheel install failed"; exit 1; }
  export PYTHONPATH=/tmp/site
fi
export PYTHONPATH=$PWD/src${PYTHONPATH:+:$PYTHONPATH}
# GPU_CHECK_SMOKE=1: the plumbing only, on numba's CUDA simulator with tiny sizes (no GPU needed)
if [ "${GPU_CHECK_SMOKE:-0}" = 1 ]; then
  export NUMBA_ENABLE_CUDASIM=1
  DEVICE_TESTS=0
  TEST_ARGS=(-m "not slow")
  BENCH_ARGS=(--sizes 400 --laws hertz_history --seconds 1 --no-native --no-half --paper-particles 300
              --paper-run-time 0.002 --paper-seconds 1 --budget 600)
else
  unset NUMBA_ENABLE_CUDASIM
  DEVICE_TESTS=1
  TEST_ARGS=()
  BENCH_ARGS=(--seconds 8 --native-seconds 15 --paper-seconds 40 --budget 220)
fi

echo "== device"
nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.sm,temperature.gpu --format=csv 2>&1 | tee "$OUT/device.txt"
$PY - <<'EOF' 2>&1 | tee -a "$OUT/device.txt"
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

echo "== 1. GPU tests on the device"
HOPPERFLOW_GPU_DEVICE=$DEVICE_TESTS NUMBA_NUM_THREADS=16 timeout 200 $PY -m pytest -q -p no:cacheprovider \
  tests/test_gpu.py "${TEST_ARGS[@]}" --durations=8 2>&1 | tee "$OUT/tests.log"
echo "tests exit: ${PIPESTATUS[0]}  (elapsed $(( $(date +%s) - t0 )) s)"

echo "== 2. benchmarks"
timeout 245 $PY benchmarks/bench_gpu.py "${BENCH_ARGS[@]}" --json "$OUT/bench_gpu.json" 2>&1 | tee "$OUT/bench.log"
echo "bench exit: ${PIPESTATUS[0]}  (elapsed $(( $(date +%s) - t0 )) s)"
nvidia-smi --query-gpu=name,memory.used,memory.total --format=csv 2>&1 | tail -1
