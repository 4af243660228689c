"""GPU-engine field checks against the native engine (docs/fields.md), run by tests/test_fields_gpu.py
in a subprocess (numba's CUDA simulator must be switched on before numba.cuda is imported; see
tests/gpu_checks.py). Usage: python tests/gpu_fields_checks.py CHECK [ARG ...]; prints one JSON
line; an AssertionError (exit 1) is a failure."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from gpu_checks import SMALL, _random_history, _static_bed  # noqa: E402
from hopperflow.engines.native.simulation import Simulation  # noqa: E402
from hopperflow.measure.contacts import sample_contacts  # noqa: E402
from hopperflow.model.scenario import load_scenario  # noqa: E402


def _by_key(keys, values) -> dict:
    return {tuple(int(v) for v in k): val for k, val in zip(keys, values, strict=True)}


def contacts(law: str = "hertz_mindlin", n: str = "120") -> dict:
    """The per-contact forces sampled from a GPU simulation's state equal those sampled from
    the native one on the same state (pairs by (i, j), wall contacts by (i, element))."""
    from hopperflow.engines.gpu.simulation import GpuSimulation

    s = load_scenario("quick", SMALL + [f"contact.law='{law}'"])
    nat = Simulation(s, threads=1)
    nat.add_particles(_static_bed(s, int(n), 5))
    st = _random_history(nat.state(), np.random.default_rng(6))
    nat.load_state(st)
    gpu = GpuSimulation(s)
    gpu.load_state(st)
    a, b = sample_contacts(nat), sample_contacts(gpu)
    pa = _by_key(np.column_stack([a.pair_i, a.pair_j]), a.pair_f)
    pb = _by_key(np.column_stack([b.pair_i, b.pair_j]), b.pair_f)
    wa = _by_key(np.column_stack([a.wall_i, a.wall_e]), a.wall_f)
    wb = _by_key(np.column_stack([b.wall_i, b.wall_e]), b.wall_f)
    assert set(pa) == set(pb) and set(wa) == set(wb), (len(pa), len(pb), len(wa), len(wb))
    scale = max(max(np.abs(v).max() for v in pa.values()), 1e-300)
    dp = max(float(np.abs(pa[k] - pb[k]).max()) for k in pa) / scale
    dw = max((float(np.abs(wa[k] - wb[k]).max()) for k in wa), default=0.0) / scale
    assert dp < 1e-12 and dw < 1e-12, (dp, dw)
    return {"pairs": len(pa), "walls": len(wa), "pair_rel_diff": dp, "wall_rel_diff": dw}


if __name__ == "__main__":
    name, *args = sys.argv[1:]
    print(json.dumps({name: globals()[name](*args)}))
