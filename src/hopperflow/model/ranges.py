"""The physical range of every numeric scenario field (docs/ranges.md), checked when a
scenario is made (:meth:`hopperflow.model.scenario.Scenario` validators) and again by
:func:`hopperflow.workflows.checks.check_start` before a run."""

from __future__ import annotations

from typing import Any

PHYSICAL_RANGES: dict[str, tuple[float, float, str, bool]] = {
    "hopper.cylinder_radius": (1e-4, 1e3, "m", False),
    "hopper.cylinder_height": (1e-4, 1e4, "m", False),
    "hopper.cone_height": (1e-6, 1e4, "m", True),
    "hopper.outlet_diameter": (1e-5, 1e3, "m", False),
    "hopper.outlet_length": (1e-6, 1e4, "m", True),
    "hopper.box_margin": (1e-7, 1e3, "m", False),
    "hopper.cone_angle": (0.01, 179.99, "degrees (included angle)", False),
    # each point's r and z; the vessel's r and heights are then held to the hopper ranges above
    # through the fields derived from the points (model/vessels/profile.py)
    "hopper.profile": (-1e4, 1e4, "m (each r, z; r > 0)", False),
    "particles.count": (1, 1e9, "spheres", False),
    "particles.diameter": (1e-6, 10.0, "m", False),
    "particles.density": (1.0, 1e5, "kg/m^3", False),
    "particles.initial_velocity": (-1e3, 1e3, "m/s (each component)", True),
    "particles.psd.median": (1e-7, 10.0, "m", False),
    "particles.psd.gsd": (1.0, 100.0, "", False),
    "particles.psd.d10": (1e-8, 10.0, "m", False),
    "particles.psd.d50": (1e-8, 10.0, "m", False),
    "particles.psd.d90": (1e-8, 10.0, "m", False),
    "particles.coarse_grain": (1.0, 1000.0, "", False),
    "particles.psd.min_diameter": (1e-7, 10.0, "m", False),
    "particles.psd.max_diameter": (1e-7, 10.0, "m", False),
    "particles.psd.scale": (1e-6, 1e6, "", False),
    "material.youngs_modulus": (1e3, 1e13, "Pa", False),
    "material.wall_youngs_modulus": (1e3, 1e13, "Pa", False),
    "material.friction": (0.0, 100.0, "", True),
    "material.wall_friction": (0.0, 100.0, "", True),
    "contact.kn": (1.0, 1e16, "Pa", False),
    "contact.kt": (1.0, 1e16, "Pa", False),
    "contact.gamma_n": (1e-12, 1e16, "1/(m s)", True),
    "contact.gamma_t": (1e-12, 1e16, "1/(m s)", True),
    "protocol.timestep": (1e-12, 1.0, "s", False),
    "protocol.steps_per_contact": (10.0, 1e5, "", False),
    "protocol.fill_time": (1e-6, 1e6, "s", True),
    "protocol.max_fill_time": (1e-6, 1e7, "s", False),
    "protocol.settle_kinetic_energy": (1e-30, 1e12, "J", False),
    "protocol.insertion_interval": (1e-9, 1e6, "s", False),
    "protocol.run_time": (1e-6, 1e6, "s", False),
    "protocol.clog_time": (1e-6, 1e6, "s", False),
    "output.sample_interval": (1e-9, 1e6, "s", False),
    "output.snapshot_interval": (1e-9, 1e6, "s", False),
    "output.checkpoint_interval": (1e-9, 1e7, "wall s", False),
    "engine.threads": (0, 4096, "", True),
    "engine.ranks": (1, 1e6, "", False),
    "output.fields_interval": (1e-09, 1000000.0, "s", False),
    "output.fields_width": (1e-08, 1000.0, "m", False),
    "output.fields_window": (1e-06, 1000000.0, "s", False),
    "output.fields_windows": (0.0, 1000000.0, "s (each end)", True),
    # up to 1e6 J/m²: a simulated sphere larger than the real one needs a scaled γ to keep its
    # Bond number (Bo = 3 at d = 0.1 m, 3000 kg/m³ is γ ≈ 196 J/m²)
    "contact.surface_energy": (1e-09, 1e6, "J/m^2", True),
    "contact.cohesion_energy_density": (0.001, 1000000000000.0, "J/m^3", True),
    "contact.rolling_friction": (1e-09, 10.0, "-", True),
    "contact.rolling_stiffness": (1e-09, 1e16, "N/m", True),
    "contact.rolling_damping": (1e-12, 1e16, "kg/s (sds) or N m s (epsd)", True),
    "contact.twisting_stiffness": (1e-12, 1e16, "N m/rad", True),
    "contact.twisting_damping": (1e-12, 1e16, "N m s/rad", True),
    "contact.twisting_friction": (1e-12, 1000.0, "m", True),
    "material.wall_surface_energy": (1e-09, 1e6, "J/m^2", True),
    "material.wall_cohesion_energy_density": (0.001, 1000000000000.0, "J/m^3", True),
    "material.wall_rolling_friction": (1e-09, 10.0, "-", True),
    "material.wall_rolling_stiffness": (1e-09, 1e16, "N/m", True),
    "material.wall_rolling_damping": (1e-12, 1e16, "kg/s (sds) or N m s (epsd)", True),
    "material.wall_twisting_stiffness": (1e-12, 1e16, "N m/rad", True),
    "material.wall_twisting_damping": (1e-12, 1e16, "N m s/rad", True),
    "material.wall_twisting_friction": (1e-12, 1000.0, "m", True),
    "contact.normal_stiffness": (1e-06, 1e16, "N/m (hooke) or Pa (hertz)", False),
    "contact.normal_damping": (1e-12, 1e16, "kg/s or 1/s or 1/(m s) (per damping model)", True),
    "contact.tangential_stiffness": (1e-06, 1e16, "N/m or Pa", False),
    "contact.tangential_damping_ratio": (1e-09, 1000.0, "-", True),
    "contact.parameters": (-1e30, 1e30, "each plugin parameter (its sub-model checks its own range)", True),
}
MAX_STEPS = 1e10  # (fill cap + run time) / Δt: beyond this a run would not end on any machine


def _describe_range(lo: float, hi: float, unit: str, zero: bool) -> str:
    u = f" {unit}" if unit else ""
    if lo < 0:
        return f"|value| <= {hi:g}{u}"
    return f"{'0 or ' if zero and lo > 0 else ''}{lo:g} to {hi:g}{u}"


def _values(d: Any, path: str):
    node = d
    for p in path.split("."):
        node = getattr(node, p, None)
        if node is None:
            return []
    if isinstance(node, (tuple, list)):
        return [v for v in node if isinstance(v, (int, float))]
    return [node] if isinstance(node, (int, float)) and not isinstance(node, bool) else []


def range_problems(s) -> list[str]:
    """One line per field of scenario ``s`` outside :data:`PHYSICAL_RANGES` (field, value, range)."""
    out = []
    for path, (lo, hi, unit, zero) in PHYSICAL_RANGES.items():
        for v in _values(s, path):
            v = float(v)
            if path == "particles.initial_velocity":
                ok = abs(v) <= hi
            else:
                ok = (zero and v == 0) or lo <= v <= hi
            if not ok:
                out.append(
                    f"{path} = {v:g}: outside the physical range {_describe_range(lo, hi, unit, zero)} (docs/ranges.md)"
                )
    return out
