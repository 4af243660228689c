"""The coarse-grained fields' settings of a scenario (``[output] fields*``) and their check:
the width, kernel and windows a run will use, refused before anything runs when out of range
(the fields themselves: :mod:`hopperflow.measure.fields`)."""

from __future__ import annotations

import math

_GAUSS_CUT = 3.0
MAX_CELLS = 10_000_000  # a grid of more cells is refused (docs/fields.md, bad input)


def cutoff(kernel: str, width: float) -> float:
    """Support radius (m) of the kernel of width ``width`` (m)."""
    return _GAUSS_CUT * width if kernel == "gauss" else width


def default_spacing(kernel: str, width: float) -> float:
    """Default grid spacing (m): w/2 for the Gaussian (σ = w), w/4 for Lucy (cut-off w)."""
    return 0.5 * width if kernel == "gauss" else 0.25 * width


def field_settings(s, mean_diameter: float | None = None) -> dict:
    """The resolved field settings of scenario ``s`` (module docstring); ``mean_diameter``: the
    number-mean diameter (m) when already resolved (:class:`hopperflow.model.setup.ParticleSpec`),
    else computed from ``s.particles``."""
    from .psd import number_mean_diameter

    o = s.output
    if o.fields_width is not None:
        width = o.fields_width
    else:
        width = mean_diameter if mean_diameter is not None else number_mean_diameter(s.particles)
    return dict(
        on=bool(o.fields),
        interval=o.fields_interval if o.fields_interval is not None else 10.0 * o.sample_interval,
        width=width,
        kernel=o.fields_kernel or "gauss",
        window=o.fields_window if o.fields_window is not None else 1.0,
        windows=[tuple(map(float, w)) for w in (o.fields_windows or [])],
    )


def _grid_extent(s, width: float, kernel: str):
    h = s.hopper
    c = cutoff(kernel, width)
    return h.cylinder_radius + c, h.z_exit - c, h.cylinder_height + c


def check_fields(s) -> None:
    """Refuse bad field settings before anything runs (ValueError naming the field, the value
    and the allowed range): a width below a tenth of the smallest diameter or above the vessel
    (its diameter 2 R_max), a grid of more than 10⁷ cells, a window outside the run."""
    o = s.output
    if not o.fields and o.fields_width is None and not o.fields_windows:
        return
    from .psd import diameter_bounds

    st = field_settings(s)
    dmin = diameter_bounds(s.particles)[0]
    vessel = 2.0 * s.hopper.cylinder_radius
    w = st["width"]
    if not (0.1 * dmin <= w <= vessel):
        raise ValueError(
            f"output.fields_width = {w:g} m: must be in [{0.1 * dmin:g}, {vessel:g}] m (a tenth of the "
            f"smallest diameter {dmin:g} m up to the vessel's diameter 2*hopper.cylinder_radius)"
        )
    r_max, z_lo, z_hi = _grid_extent(s, w, st["kernel"])
    sp = default_spacing(st["kernel"], w)
    cells = (math.ceil(r_max / sp) + 1) * (math.ceil((z_hi - z_lo) / sp) + 1)
    if cells > MAX_CELLS:
        raise ValueError(
            f"output.fields_width = {w:g} m gives a grid of {cells} cells (spacing {sp:g} m over the "
            f"hopper): at most {MAX_CELLS} are allowed; use a width of at least "
            f"{w * math.sqrt(cells / MAX_CELLS):.3g} m"
        )
    run = s.protocol.run_time
    for k, (t0, t1) in enumerate(st["windows"]):
        if not (0.0 <= t0 < t1 <= run):
            raise ValueError(
                f"output.fields_windows[{k}] = [{t0:g}, {t1:g}] s: a window must lie in the discharge, "
                f"0 <= t0 < t1 <= protocol.run_time = {run:g} s"
            )
