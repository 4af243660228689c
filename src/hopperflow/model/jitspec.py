"""Recompile numba kernels with some of their global functions replaced (a law's own scalar
force function, a new wall gap), from the same source: the kernels are written once, against
the names ``contact_force`` and ``wall_gap``, and :func:`specialise` builds copies that resolve
those names to other compiled functions. The module-level kernels (the built-in laws) stay
cached on disk; specialised copies are compiled in memory (``cache=False``) on first use.
"""

from __future__ import annotations

import types
from types import SimpleNamespace

import numba


def specialise(module_globals: dict, names: tuple[str, ...], **replace) -> SimpleNamespace:
    """Copies of the jitted functions ``names`` of a module (its ``globals()``) whose globals
    ``replace`` maps to other functions; the copies call each other. Returns them by name."""
    g = dict(module_globals)
    g.update(replace)
    for name in names:
        disp = module_globals[name]
        py = disp.py_func
        f = types.FunctionType(py.__code__, g, py.__name__, py.__defaults__, py.__closure__)
        f.__doc__ = py.__doc__
        opts = {k: v for k, v in disp.targetoptions.items() if k not in ("nopython", "boundscheck")}
        g[name] = numba.njit(**opts)(f)
    return SimpleNamespace(**{name: g[name] for name in names})


def retarget(fn, decorator, **replace):
    """Compile the Python source of ``fn`` (a jitted function's ``py_func``, or a plain
    function) with another ``decorator`` — ``numba.cuda.jit(device=True)`` for the GPU engine —
    with its globals ``replace``-d (the device versions of the functions it calls). One source,
    two targets: the native kernels' per-particle helpers (``_sweep_cells``, ``_wall_mask``,
    ``_half_slot``, ``_escape_side``, ``_wall_forces``, ``_finish_particle``, …; docs/gpu.md) are
    the GPU engine's device functions."""
    py = getattr(fn, "py_func", fn)
    g = dict(py.__globals__)
    g.update(replace)
    f = types.FunctionType(py.__code__, g, py.__name__, py.__defaults__, py.__closure__)
    f.__doc__ = py.__doc__
    return decorator(f)
