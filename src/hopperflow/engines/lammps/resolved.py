"""The resolved setup the LAMMPS deck is written from (:class:`hopperflow.model.setup.Setup`).

The deck takes its time step, contact constants and Fill phase from ``particles.*``, never from a
starting bed (as it did before the setup was resolved once; the native engine sizes them from the
bed's spheres instead). So a setup resolved *with* a bed is resolved once more without it here,
which keeps every deck (and every LAMMPS run) as it was; a scenario given directly (the
``--deck-only`` path, the tests) is resolved here.
"""

from __future__ import annotations

from typing import Any

from ...model.setup import Setup, resolve


def deck_setup(s: Any) -> Setup:
    """The setup of ``s`` (a Setup or a scenario) without a starting bed."""
    if isinstance(s, Setup):
        return resolve(s.scenario) if s.from_bed else s
    return resolve(s)
