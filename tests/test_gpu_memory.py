"""The GPU engine's device-memory estimate and its refusal (docs/gpu.md, bad input); no device and
no simulator needed (engines/gpu/memory.py imports no numba.cuda)."""

import numpy as np
import pytest

from hopperflow.engines.gpu import memory as GM
from hopperflow.engines.native.simulation import PARTICLE_FIELDS, Simulation
from hopperflow.model.scenario import load_scenario


def test_particle_row_bytes_equal_the_native_state_tables_arrays():
    """Bytes per sphere = what the native engine's own state-table arrays take per sphere
    (allocated by it, not recounted from the field list) + 8 for the GPU's povl."""
    s = load_scenario("quick", [])
    sim = Simulation(s, threads=1)
    n = 50
    sim._alloc(n)
    nw = sim.walls.shape[0]
    held = sum(getattr(sim, fd.name).nbytes for fd in PARTICLE_FIELDS)
    assert held == n * (GM.particle_row_bytes(nw) - 8)
    # x, v, w, f, tq, x0 alone are 6 × 3 × 8 bytes, the wall histories n_walls × 3 × 8
    assert GM.particle_row_bytes(nw) >= 6 * 24 + nw * 24 + 8
    assert all(np.dtype(fd.dtype).itemsize > 0 for fd in PARTICLE_FIELDS)


def test_estimate_is_the_closed_form_by_part():
    n, nw, nc, cap = 1000, 7, 300, 16
    e = GM.estimate_device_bytes(n, nw, nc, cap)
    assert e["particle_arrays"] == 2 * n * GM.particle_row_bytes(nw)
    assert e["neighbour_lists"] == 3 * n * (cap * 28 + 4)
    assert e["binning"] == 24 * n + 24 * (nc + 1)
    assert e["total"] == sum(v for k, v in e.items() if k != "total")
    # linear in n: the per-sphere increment is the same at any size
    d1 = GM.estimate_device_bytes(2000, nw, nc, cap)["total"] - e["total"]
    d2 = GM.estimate_device_bytes(3000, nw, nc, cap)["total"] - GM.estimate_device_bytes(2000, nw, nc, cap)["total"]
    assert d1 == d2 == 1000 * (2 * GM.particle_row_bytes(nw) + 3 * (cap * 28 + 4) + 24)


def test_a_composed_models_history_rows_are_counted():
    """A composed contact model keeps N_HIST floats per list entry and per wall element (the
    native engine allocates its wall histories that wide): the estimate counts them."""
    from hopperflow.model.contact.model import N_HIST

    s = load_scenario("quick", ["contact.normal='jkr'", "contact.surface_energy=0.1"])
    sim = Simulation(s, threads=1)
    assert sim.hist_width == N_HIST
    n = 40
    sim._alloc(n)
    nw = sim.walls.shape[0]
    held = sum(getattr(sim, fd.name).nbytes for fd in PARTICLE_FIELDS)
    assert held == n * (GM.particle_row_bytes(nw, N_HIST) - 8)
    assert GM.particle_row_bytes(nw, N_HIST) - GM.particle_row_bytes(nw) == nw * (N_HIST - 3) * 8
    e = GM.estimate_device_bytes(1000, nw, 300, 16, hist_floats=N_HIST)
    assert e["neighbour_lists"] == 3 * 1000 * (16 * (4 + 8 * N_HIST) + 4)
    assert e["particle_arrays"] == 2 * 1000 * GM.particle_row_bytes(nw, N_HIST)
    f = GM.estimate_device_bytes(1000, nw, 300, 16, hist_bytes=4, hist_floats=N_HIST)
    assert f["neighbour_lists"] == 3 * 1000 * (16 * (4 + 4 * N_HIST) + 4)


def test_refusal_names_the_field_the_estimate_and_the_free_memory():
    est = GM.estimate_device_bytes(2_000_000, 10, 8_000_000)["total"]
    line = GM.refusal(2_000_000, 10, 8_000_000, free=est - 1)
    assert line is not None and "\n" not in line
    assert "particles.count = 2000000" in line
    assert f"{est / 2**30:.2f} GiB" in line and f"{(est - 1) / 2**30:.2f} GiB free" in line
    assert GM.refusal(2_000_000, 10, 8_000_000, free=est) is None  # exactly fits
    assert GM.refusal(2_000_000, 10, 8_000_000, free=None) is None  # unknown: no refusal
    m = GM.max_particles(10, 8_000_000, est)
    assert GM.estimate_device_bytes(m, 10, 8_000_000)["total"] <= est
    assert GM.estimate_device_bytes(m + 1, 10, 8_000_000)["total"] > est


def test_free_memory_can_be_injected(monkeypatch):
    monkeypatch.setenv(GM.FREE_ENV, "123456789")
    assert GM.free_device_memory() == 123456789


@pytest.mark.parametrize("field,args", [("particles", (-1, 3, 10)), ("cells", (10, 3, 0)), ("cap", (10, 3, 10, 0))])
def test_bad_numbers_are_refused_by_name(field, args):
    with pytest.raises(ValueError, match=field):
        GM.estimate_device_bytes(*args)
