"""The inserted particle size distribution against the target (docs/powders.md, issue 20 item 3).

One figure, two panels: the cumulative fraction finer than d by number and by volume, of the
spheres in the bed at release (in the distribution's own sizes, as measured: simulated d /
(``particles.psd.scale`` × ``particles.coarse_grain``)) and of the
target distribution (:func:`hopperflow.model.psd.target_cdf`), with the Kolmogorov–Smirnov
distances of :func:`hopperflow.model.psd.psd_comparison` (the numbers summary.json reports).
Drawn without pyplot, like :mod:`hopperflow.present.plots`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure


def plot_psd_comparison(particles: Any, diameters: np.ndarray, path: str | Path, *, title: str = "") -> Path:
    """Write the figure to ``path``: ``particles`` the scenario's section, ``diameters`` the bed's
    simulated diameters (m). Returns the path."""
    from ..model.psd import diameter_bounds, psd_comparison, scale_factor, target_cdf

    cmp = psd_comparison(particles, diameters)
    alpha = particles.coarse_grain or 1.0
    # in the distribution's own sizes (as measured: before psd.scale and coarse-graining)
    own = scale_factor(particles)
    d = np.sort(np.asarray(diameters, float) / alpha / own)
    lo, hi = diameter_bounds(particles, real=True)
    grid = np.geomspace(min(lo / own, d[0]) * 0.98, max(hi / own, d[-1]) * 1.02, 400)
    fig = Figure(figsize=(10, 4.2), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, basis, w, key in (
        (axes[0], "number", np.ones_like(d), "psd_ks_distance"),
        (axes[1], "volume", d**3, "psd_ks_distance_volume"),
    ):
        ax.plot(grid * 1e6, target_cdf(particles, grid * own, basis), color="tab:red", lw=2, label="target")
        ecdf = np.cumsum(w) / w.sum()
        ax.step(d * 1e6, ecdf, where="post", color="k", lw=1, label=f"inserted ({len(d)} spheres)")
        ax.set_xscale("log")
        ax.set_xlabel("particle diameter d of the given distribution (µm)")
        ax.set_ylabel(f"cumulative {basis} fraction finer than d (–)")
        ax.set_ylim(0, 1.02)
        ax.set_title(f"by {basis}: KS distance {cmp[key]:.3g}", fontsize=10)
        ax.legend(fontsize=8, loc="lower right")
    kind = particles.psd.kind
    fig.suptitle(
        title
        or f"inserted against target PSD (kind = {kind}; simulated d = {own * alpha:.4g} × d, psd.scale × coarse_grain)",
        fontsize=11,
    )
    path = Path(path)
    fig.savefig(path, dpi=120)
    return path


def psd_caption(particles: Any, cmp: dict) -> str:
    """The caption: what is compared, the KS distances and the 95 % critical value."""
    psd = particles.psd
    if psd.kind == "quantiles":
        src = (
            f"d10/d50/d90 = {psd.d10 * 1e6:.4g}/{psd.d50 * 1e6:.4g}/{psd.d90 * 1e6:.4g} µm by {psd.basis or 'volume'}, "
            f"{psd.fit or 'lognormal'} fit"
        )
    elif psd.kind == "lognormal":
        src = f"number median {psd.median * 1e6:.4g} µm, gsd {psd.gsd:.4g}"
    else:
        src = str(psd.file)
    crit = cmp.get("psd_ks_critical_95")
    return (
        f"Particle size distribution: the {cmp['psd_ks_n']} spheres in the bed at release (in the given "
        f"distribution's sizes: simulated d / (psd.scale × coarse_grain)) against the target ({particles.psd.kind}: {src}), cumulative by number "
        f"(left) and by volume (right). Kolmogorov–Smirnov distance {cmp['psd_ks_distance']:.3g} by number, "
        f"{cmp['psd_ks_distance_volume']:.3g} by volume"
        + (f" (95 % critical value for independent draws by number: {crit:.3g})." if crit else ".")
    )


def psd_section(doc: Any, run_dir: str | Path, fig_dir: str | Path) -> None:
    """Add the figure with its caption to a run's report (``doc``: the report's document, with
    ``figure(path, caption)``); nothing when the run has no PSD or no bed."""
    from ..model.psd import psd_comparison
    from ..model.scenario import load_scenario

    run_dir = Path(run_dir)
    bed_file = run_dir / "bed.npz"
    if not (run_dir / "scenario.toml").is_file() or not bed_file.is_file():
        return
    s = load_scenario(run_dir / "scenario.toml")
    if s.particles.psd is None:
        return
    with np.load(bed_file) as z:
        diameters = np.asarray(z["diameters"], float)
    if len(diameters) == 0:
        return
    f = plot_psd_comparison(s.particles, diameters, Path(fig_dir) / "psd_inserted.png")
    doc.figure(f, psd_caption(s.particles, psd_comparison(s.particles, diameters)))
