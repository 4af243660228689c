"""The native and GPU kernels share one source for what is the same logic (docs/gpu.md).

The GPU engine compiles the native kernels' per-particle helpers as device functions
(``jitspec.retarget``); a helper written out again in ``engines/gpu/kernels.py`` would drift from
the native one unseen. These checks read the two modules' source (no numba-cuda needed): every
shared helper is a function of the native module, the GPU module binds the same name to a
retargeted copy of it and defines no function of that name itself. The numbers the shared
helpers give are compared in tests/test_gpu.py (the GPU engine in the CUDA simulator against
the native engine, to 1e-12).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "hopperflow" / "engines"
NATIVE = SRC / "native" / "kernels.py"
GPU = SRC / "gpu" / "kernels.py"

SHARED = (
    "_cell_of",
    "_sweep_cells",
    "_find",
    "_half_slot",
    "_wall_mask",
    "_escape_side",
    "_wall_r_eff",
    "_wall_forces",
    "_half_kick",
    "_drift",
    "_finish_particle",
)


def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"))


def _defs(tree: ast.Module) -> set[str]:
    return {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}


def _retargeted(tree: ast.Module) -> dict[str, str]:
    """name → the native function it is compiled from, for ``name = _device(NK.fn, ...)``."""
    out = {}
    for node in tree.body:
        if not (isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name)):
            continue
        call = node.value
        if isinstance(call, ast.Call) and isinstance(call.func, ast.Name) and call.func.id in ("_device", "retarget"):
            arg = call.args[0] if call.args else None
            if isinstance(arg, ast.Attribute) and isinstance(arg.value, ast.Name) and arg.value.id == "NK":
                out[node.targets[0].id] = arg.attr
    return out


@pytest.mark.parametrize("name", SHARED)
def test_helper_is_native_and_the_gpu_compiles_the_native_source(name):
    assert name in _defs(_tree(NATIVE)), f"{name} is not a function of {NATIVE.name}"
    gpu = _tree(GPU)
    assert name not in _defs(gpu), f"engines/gpu/kernels.py writes its own {name}: retarget the native one"
    assert _retargeted(gpu).get(name) == name, f"engines/gpu/kernels.py does not bind {name} to the native source"


def test_the_gpu_kernels_call_the_shared_helpers():
    """Each GPU kernel that the table of docs/gpu.md names calls its shared helper."""
    gpu = _tree(GPU)
    calls: dict[str, set[str]] = {}
    for fn in (n for n in gpu.body if isinstance(n, ast.FunctionDef)):
        calls[fn.name] = {c.func.id for c in ast.walk(fn) if isinstance(c, ast.Call) and isinstance(c.func, ast.Name)}
    expect = {
        "k_cell_ids": "_cell_of",
        "k_build_full": "_sweep_cells",
        "k_transfer_half": "_half_slot",
        "k_wall_candidates": "_wall_mask",
        "k_kill_escaped": "_escape_side",
        "k_finish": "_finish_particle",
        "k_initial_integrate": "_drift",
    }
    for kernel, helper in expect.items():
        assert helper in calls.get(kernel, set()), (kernel, helper)


GPU_MODEL = SRC / "gpu" / "kernels_model.py"


def test_the_gpu_composed_model_kernels_compile_the_native_source():
    """A composed contact model on the GPU (engines/gpu/kernels_model.py) takes its wall forces
    from the native composed model's source (native kernels_model._wall_forces) and the end of a
    step and its kernel from the shared ones (native kernels._finish_particle, GPU k_finish),
    retargeted with the device contact model; it writes none of them out again."""
    tree = _tree(GPU_MODEL)
    defs = _defs(tree)
    for name in ("_wall_forces", "_finish_particle", "k_finish", "_wall_r_eff", "_half_kick", "_drift"):
        assert name not in defs, f"engines/gpu/kernels_model.py writes its own {name}: retarget the native one"
    sources = set()
    for c in ast.walk(tree):
        if isinstance(c, ast.Call) and isinstance(c.func, ast.Name) and c.func.id in ("_device", "_kernel", "retarget"):
            arg = c.args[0] if c.args else None
            if isinstance(arg, ast.Attribute) and isinstance(arg.value, ast.Name):
                sources.add((arg.value.id, arg.attr))
    for src in (("NKM", "_wall_forces"), ("NK", "_finish_particle"), ("GK", "k_finish")):
        assert src in sources, f"engines/gpu/kernels_model.py does not compile {src[0]}.{src[1]}"
