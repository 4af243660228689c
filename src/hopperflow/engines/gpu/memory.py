"""How much device memory a GPU simulation needs, and the refusal of one that would not fit
(docs/gpu.md, bad input): checked when the simulation is set up, before the fill.

The estimate counts the engine's own device arrays at their peak (see
:mod:`.kernels` and :mod:`.simulation` for the layout), in bytes:

  particle arrays   P · N, twice (a full re-sort gathers every array into a new one while the
                    old one is still held); P = Σ over the state table's fields of itemsize ×
                    the field's row size (n_walls for the wall histories), + 8 (``povl``)
  neighbour lists   3 · N · (cap · (4 + W · h) + 4): the list being built, the one in use and
                    the spare (double buffering; a re-sort that changes N holds all three for a
                    moment); int32 neighbours, histories (W, cap, N) of h = 8 bytes (float64)
                    or 4 (float32, the mixed-precision option), int32 counts; W = 3 floats per
                    entry for the preset laws, contact.model.N_HIST = 9 for a composed model
                    (which also widens the wall histories of the particle arrays to W)
  binning scratch   3 · 8 · N (cell ids, items, the re-sort's own items) + 3 · 8 · n_cells
                    (counts, starts, fill)
  context reserve   CONTEXT_RESERVE bytes for the CUDA context, numba's and CuPy's pools
                    (a margin, not a measurement)

``cap`` is the list capacity (entries per sphere): the engine starts at kernels.INITIAL_CAP
= 32 and grows it to the largest row + 8 when a build overflows; a dense bed with the default
skin has about 12 to 14 entries. Nothing here imports numba.cuda: the estimate is a function
of numbers (tested without a device), the free memory is asked for separately
(:func:`free_device_memory`) and can be given instead (tests, or ``HOPPERFLOW_GPU_FREE_BYTES``).
"""

from __future__ import annotations

import os

import numpy as np

CONTEXT_RESERVE = 512 * 2**20  # bytes: the CUDA context and the allocators' pools (a margin)
LIST_CAP = 32  # = kernels.INITIAL_CAP (not imported: that module needs numba.cuda)
FREE_ENV = "HOPPERFLOW_GPU_FREE_BYTES"  # give the free device memory (bytes) instead of asking


def particle_row_bytes(n_walls: int, hist_floats: int = 3) -> int:
    """Bytes per sphere of the device's per-particle arrays: the native state table's fields
    (:data:`hopperflow.engine.native.simulation.PARTICLE_FIELDS`, wall histories of
    ``hist_floats`` per element) plus the scratch ``povl``."""
    from ..native.simulation import PARTICLE_FIELDS, _tail

    b = 0
    for fd in PARTICLE_FIELDS:
        b += np.dtype(fd.dtype).itemsize * int(np.prod(_tail(fd, n_walls, hist_floats), dtype=np.int64))
    return b + 8


def estimate_device_bytes(
    n: int, n_walls: int, n_cells: int, cap: int = LIST_CAP, hist_bytes: int = 8, hist_floats: int = 3
) -> dict:
    """The peak device memory (bytes) of a GPU simulation of ``n`` spheres, ``n_walls`` wall
    elements, ``n_cells`` binning cells and a list capacity of ``cap`` entries per sphere, by
    part (see the module docstring) and in all (``"total"``); ``hist_bytes``: 8 (float64
    histories) or 4 (the mixed-precision option); ``hist_floats``: history floats per contact
    (3 for the preset laws, contact.model.N_HIST for a composed model)."""
    if hist_bytes not in (4, 8):
        raise ValueError(f"estimate_device_bytes: hist_bytes = {hist_bytes!r}, expected 4 or 8")
    for name, val, lo in (
        ("particles", n, 0),
        ("walls", n_walls, 0),
        ("cells", n_cells, 1),
        ("cap", cap, 1),
        ("hist_floats", hist_floats, 1),
    ):
        if int(val) != val or val < lo:
            raise ValueError(f"estimate_device_bytes: {name} = {val!r}, expected an integer >= {lo}")
    n, n_walls, n_cells, cap, hw = int(n), int(n_walls), int(n_cells), int(cap), int(hist_floats)
    parts = {
        "particle_arrays": 2 * particle_row_bytes(n_walls, hw) * n,
        "neighbour_lists": 3 * n * (cap * (4 + hw * hist_bytes) + 4),
        "binning": 3 * 8 * n + 3 * 8 * (n_cells + 1),
        "context_reserve": CONTEXT_RESERVE,
    }
    parts["total"] = sum(parts.values())
    return parts


def free_device_memory() -> int | None:
    """Free memory of the current CUDA device (bytes); ``HOPPERFLOW_GPU_FREE_BYTES`` when set;
    None where it cannot be asked (numba's CUDA simulator)."""
    env = os.environ.get(FREE_ENV)
    if env:
        return int(float(env))
    try:
        from numba import cuda

        from .kernels import SIMULATOR

        if SIMULATOR:
            return None
        free, _total = cuda.current_context().get_memory_info()
        return int(free)
    except Exception:  # noqa: BLE001 - no answer: no refusal
        return None


def refusal(
    n: int,
    n_walls: int,
    n_cells: int,
    free: int | None,
    cap: int = LIST_CAP,
    hist_bytes: int = 8,
    hist_floats: int = 3,
) -> str | None:
    """None when the estimate fits in ``free`` bytes (or ``free`` is unknown), else one line
    naming the field (particles.count), the estimate and the free memory."""
    if free is None:
        return None
    est = estimate_device_bytes(n, n_walls, n_cells, cap, hist_bytes, hist_floats)
    if est["total"] <= free:
        return None
    gib = 2.0**30
    return (
        f"particles.count = {n}: the GPU engine needs about {est['total'] / gib:.2f} GiB of device memory "
        f"(particle arrays {est['particle_arrays'] / gib:.2f}, neighbour lists {est['neighbour_lists'] / gib:.2f} "
        f"at {cap} entries per sphere, binning {est['binning'] / gib:.2f}, reserve "
        f"{est['context_reserve'] / gib:.2f}) and the device has {free / gib:.2f} GiB free: use fewer spheres "
        f"(at most about {max_particles(n_walls, n_cells, free, cap, hist_bytes, hist_floats)}) or --engine native"
    )


def max_particles(
    n_walls: int, n_cells: int, free: int, cap: int = LIST_CAP, hist_bytes: int = 8, hist_floats: int = 3
) -> int:
    """The largest sphere count whose estimate fits in ``free`` bytes (0 if none)."""
    e0 = estimate_device_bytes(0, n_walls, n_cells, cap, hist_bytes, hist_floats)["total"]
    per = estimate_device_bytes(1, n_walls, n_cells, cap, hist_bytes, hist_floats)["total"] - e0
    return max(0, int((free - e0) // per))
