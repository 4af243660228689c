"""summary.json's entries about the particles (the one call :func:`hopperflow.workflows.runner.summarize`
makes): coarse-graining (:func:`hopperflow.model.coarse.coarse_grain_summary`) and the inserted
size distribution against the target (:func:`hopperflow.model.psd.psd_comparison`)."""

from __future__ import annotations

from typing import Any

from .coarse import coarse_grain_summary
from .psd import psd_comparison


def particles_summary(s: Any, bed: Any) -> dict:
    """The coarse-graining entries and, with a PSD and a non-empty bed, the KS comparison of the
    bed's spheres (the bed at release) with the target distribution."""
    out = coarse_grain_summary(s, bed)
    if s.particles.psd is not None and len(bed):
        out.update(psd_comparison(s.particles, bed.diameters))
    return out
