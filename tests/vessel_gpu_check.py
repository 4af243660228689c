"""The GPU engine's walls in the lab vessels (issue 20): tests/gpu_checks.py's ``static`` check
(one force evaluation on a static, overlapping bed: forces, torques, velocities, wall histories
of the GPU engine equal the native engine's to 1e-12) run in a vessel chosen by name instead of
the quick hopper. Usage (tests/test_vessels_lab.py runs it with NUMBA_ENABLE_CUDASIM=1):
python tests/vessel_gpu_check.py SHAPE [N]; prints one JSON line."""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import gpu_checks  # noqa: E402
from hopperflow.model.scenario import from_dict  # noqa: E402

# the vessels scaled to gpu_checks' spheres (0.035-0.05 m): a 0.2 m orifice, 0.3 m rim
VESSELS = {
    "hall": {
        "shape": "hall",
        "cylinder_radius": 0.3,
        "cylinder_height": 0.5,
        "outlet_diameter": 0.2,
        "outlet_length": 0.05,
        "box_margin": 0.1,
    },
    "profile": {
        "shape": "profile",
        "box_margin": 0.1,
        "profile": [[0.1, -0.3], [0.1, -0.25], [0.2, -0.2], [0.2, -0.1], [0.3, 0.0], [0.3, 0.5]],
    },
}


def main() -> None:
    shape = sys.argv[1]
    n = sys.argv[2] if len(sys.argv) > 2 else "200"

    def vessel_scenario(_preset, overrides):
        law = next(o.split("=", 1)[1].strip("'") for o in overrides if o.startswith("contact.law="))
        return from_dict(
            {"hopper": VESSELS[shape], "particles": {"diameter": 0.05}, "contact": {"law": law}}, f"vessel {shape}"
        )

    gpu_checks.load_scenario = vessel_scenario  # static() builds its scenario with this name
    from hopperflow.engines.gpu.simulation import GpuSimulation
    from hopperflow.model.vessels import vessel_walls

    s = vessel_scenario(None, ["contact.law='hertz_history'"])
    names = GpuSimulation(s).wallset.names
    assert names == vessel_walls(s.hopper).names, names  # the GPU engine builds the vessel's walls
    out = gpu_checks.static("hertz_history", n)
    print(json.dumps({"static": {**out, "walls": names}}))


if __name__ == "__main__":
    main()
