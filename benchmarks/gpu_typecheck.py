"""Type-check and lower every GPU kernel for sm_90 without a GPU (no driver, no NVVM needed).

numba-cuda's type inference and lowering to NVVM IR run on the host; only the last step (NVVM IR
→ PTX) needs the CUDA libraries. This script runs the first two for every kernel of
``hopperflow.engines.gpu.kernels`` with the argument types the engine launches them with, so a
typing error shows here, not in the device check. ``python benchmarks/gpu_typecheck.py``
prints one line per kernel and exits 1 if any fails.
"""

from __future__ import annotations

import importlib
import sys
import traceback
import types as pytypes
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from numba import cuda  # noqa: E402
from numba import types as T  # noqa: E402

# device functions are compiled for the current device's compute capability: pretend an H100
# (numba-cuda internals: exit 3 = this numba-cuda has not the hooks, nothing was checked)
try:
    _disp = importlib.import_module(cuda.dispatcher.__name__)
    assert hasattr(_disp, "get_current_device")
    _disp.get_current_device = lambda: pytypes.SimpleNamespace(compute_capability=(9, 0))
    _compiler = importlib.import_module(cuda.compiler.__name__)
    assert hasattr(_compiler, "compile_cuda")
except (AttributeError, AssertionError, ImportError) as _err:
    print(f"this numba-cuda has not the internals the type check uses ({_err!r}); nothing checked")
    sys.exit(3)

from hopperflow.engines.gpu import kernels as GK  # noqa: E402

f1, f2, f3 = T.float64[::1], T.float64[:, ::1], T.float64[:, :, ::1]
h3 = T.float32[:, :, ::1]  # the mixed-precision option's histories
i1, i32, i32_2, u8 = T.int64[::1], T.int32[::1], T.int32[:, ::1], T.uint8[::1]
F, INT, B = T.float64, T.int64, T.boolean

SIGS = {
    "k_zero1": [(i1,)],
    "k_cell_ids": [(f2, u8, f1, F, i1, i1, i1)],
    "k_scan_chunks": [(i1, i1, INT)],
    "k_scan_apply": [(i1, i1, i1, INT)],
    "k_scan_serial": [(i1, i1)],
    "k_place": [(i1, i1, i1, i1)],
    "k_sort_cells": [(i1, i1)],
    "k_build_full": [(f2, f1, u8, F, f1, F, i1, i1, i1, i32_2, i32, i1, B)],
    "k_transfer_full": [(i32_2, i32, i32_2, i32, f3, i1, INT, f3, B), (i32_2, i32, i32_2, i32, h3, i1, INT, h3, B)],
    "k_transfer_half": [(i32_2, i32, i1, i1, f2, i1, INT, f3), (i32_2, i32, i1, i1, f2, i1, INT, h3)],
    "k_wall_candidates": [(f2, f1, u8, f2, F, i1, f3)],
    "k_kill_escaped": [(f2, u8, f1, f1, i1)],
    "k_copy_rows": [(f2, f2)],
    "k_gather1": [(f1, i1, f1), (u8, i1, u8), (i1, i1, i1)],
    "k_gather2": [(f2, i1, f2)],
    "k_gather3": [(f3, i1, f3)],
    "k_pair_forces": [
        (f2, f2, f2, f1, f1, i32_2, i32, f3, f1, F, f2, f2, f1, i1),
        (f2, f2, f2, f1, f1, i32_2, i32, h3, f1, F, f2, f2, f1, i1),
    ],
    "k_pair_forces_half": [
        (f2, f2, f2, f1, f1, i32_2, i32, f3, f1, F, f2, f2, f1, i1),
        (f2, f2, f2, f1, f1, i32_2, i32, h3, f1, F, f2, f2, f1, i1),
    ],
    "k_zero_forces": [(f2, f2, i1)],
    "k_finish": [(f2, f2, f2, f2, f2, f1, f1, f1, u8, f2, i1, f3, f1, f1, F, f1, B, f2, F, i1)],
    "k_initial_integrate": [(f2, f2, f2, f2, f2, f1, f1, u8, f2, F, F, i1)],
    "k_gate_clear": [(i1, B)],
}


def _composed():
    from hopperflow.model.contact.model import ModelChoice

    return (
        ModelChoice("jkr", "viscoelastic", "mindlin", "epsd", "marshall"),
        ModelChoice("dmt", "coeff_restitution", "mindlin_rescale", "sds", "sds"),
        ModelChoice("hertz/material", "velocity", "linear_history", "none", "none", "sjkr"),
    )


def main() -> int:
    bad = 0
    kernels = sorted(n for n in dir(GK) if n.startswith("k_"))
    missing = set(kernels) - set(SIGS)
    for name in kernels:
        for sig in SIGS.get(name, []):
            try:
                _compiler.compile_cuda(getattr(GK, name).py_func, T.void, sig, cc=(9, 0))
                print(f"ok    {name}{tuple(str(a) for a in sig)}")
            except Exception:  # noqa: BLE001
                bad += 1
                print(f"FAIL  {name}")
                traceback.print_exc()
    for name in sorted(missing):
        bad += 1
        print(f"FAIL  {name}: no signature in SIGS")
    # a composed contact model's kernels (engines/gpu/kernels_model.py), for two choices that
    # between them use every rolling and twisting sub-model and both adhesive normal models
    from hopperflow.engines.gpu import kernels_model as GKM

    for choice in _composed():
        ns = GKM.specialise(choice)
        tag = "/".join(choice.key())
        for name in ("k_pair_forces", "k_pair_forces_half", "k_finish"):
            for sig in SIGS[name]:
                try:
                    _compiler.compile_cuda(getattr(ns, name).py_func, T.void, sig, cc=(9, 0))
                    print(f"ok    {name}[{tag}]{tuple(str(a) for a in sig)}")
                except Exception:  # noqa: BLE001
                    bad += 1
                    print(f"FAIL  {name}[{tag}]")
                    traceback.print_exc()
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
