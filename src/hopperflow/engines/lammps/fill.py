"""The LAMMPS fill: the native engine's insertion waves, handed to LAMMPS one data file per wave.

Positions and diameters come from hopperflow's own insertion code
(:func:`~hopperflow.engines.native.insertion.make_wave` in the slab
:func:`~hopperflow.engines.native.insertion.insertion_slab` gives, from the same
``numpy.random.default_rng(protocol.seed)`` stream), written as ``wave_NNN.data`` and added with
``read_data wave_NNN.data add append``. Two ways to decide *when* and *where* a wave goes:

* **Driven** (``hopperflow run --engine lammps``): Python drives LAMMPS through its standard input,
  one ``sample_interval`` at a time, and after each segment applies exactly the native rule
  (:func:`next_wave`, a mirror of ``engines/native/driver.py`` ``_Run._maybe_insert``): a wave every
  ``protocol.insertion_interval`` into the slab above the *current* top of the bed, none when the
  slab is thinner than ``insertion.min_slab_height`` ("no room" once the bed has settled), and
  the native end rule (:func:`fill_ends`: ``measure.fill_may_end`` and ``measure.settle_threshold``,
  the functions ``_Run.run`` calls): once everything requested is in (or there is no room) the fill
  ends when the kinetic energy per sphere is below the threshold — at once for an explicit
  ``protocol.settle_kinetic_energy``, after ``fill_time`` for the default 1e-3 m̄ g d̄ — and goes
  on past ``fill_time`` up to ``protocol.fill_cap`` (max_fill_time) until then. Same waves, same
  rules as native.
* **Scheduled** (``--deck-only``: a batch job without Python): the waves are planned in advance
  (:func:`plan_waves`) with the bed top *predicted* from the inserted volume at a loose packing
  :data:`PLAN_PACKING`; the deck inserts wave k at the first check, at least one insertion
  interval after wave k-1, where the real top of the bed (+ d_max) lies below the wave's slab,
  gives up ("no room") if the bed has settled without that happening, and applies the same
  end rule with LAMMPS ``if``/``jump`` (the default threshold from ``mass(all)/atoms`` and the
  mean diameter, a ``compute reduce ave``), up to ``protocol.fill_cap``. The first wave (the whole cylinder) is identical
  to the native one; the later ones start from a slightly higher, predicted, floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...io.particles import ParticleSet
from ...measure.bed import fill_may_end, settle_threshold
from ...model import materials as mat
from ...model.geometry import volume_below
from ...model.protocol import Fill
from ...model.setup import Setup, SetupOrScenario
from ..native.insertion import insertion_slab, lattice_spacing, make_wave, min_slab_height
from .resolved import deck_setup

PLAN_PACKING = 0.5  # packing fraction assumed for the predicted bed top (settled beds: 0.57–0.6)
PLAN_MARGIN = 2.0  # … plus this many d_max for the rough surface (the top is max(z + r), not the mean)
NO_ROOM_KE = 1e-3  # "settled" for the no-room rule: KE per particle < NO_ROOM_KE m g s (as native)


def _fill(s: Setup) -> Fill:
    """The scenario's Fill phase (:func:`hopperflow.model.protocol.phases`, resolved)."""
    return s.protocol.fill


def insertion_interval(s: SetupOrScenario) -> float:
    """Seconds between waves: the Fill's ``insertion_interval`` or, for ``"auto"``, half the time a
    sphere takes to fall the cylinder height, 0.5 sqrt(2 H / g) (as the native engine)."""
    s = deck_setup(s)
    iv = _fill(s).insertion_interval
    if iv == "auto":
        return 0.5 * math.sqrt(2.0 * s.hopper.cylinder_height / mat.GRAVITY)
    return float(iv)


def spacing(s: SetupOrScenario) -> float:
    """Insertion lattice spacing s (m) for the largest sphere."""
    s = deck_setup(s)
    return lattice_spacing(s.particles.max_diameter, _fill(s).insertion_packing)


def next_wave(
    s: SetupOrScenario,
    remaining: int,
    top_of_bed: float,
    ke_per_particle: float,
    mean_mass: float,
    rng: np.random.Generator,
) -> tuple[ParticleSet | None, bool]:
    """The native insertion rule once the insertion interval has elapsed (mirrors
    ``engines/native/driver.py`` ``_Run._maybe_insert``): returns (wave or None, no_room).

    ``top_of_bed``: max(z + r) over the particles in (m; −inf when none); ``ke_per_particle`` (J)
    and ``mean_mass`` (kg) for the "settled, so no room" test KE/n < 1e-3 m g s."""
    s = deck_setup(s)
    z_lo, z_hi = insertion_slab(s, top_of_bed)
    sp = spacing(s)
    if z_hi - z_lo < min_slab_height(s):
        return None, bool(ke_per_particle < NO_ROOM_KE * mean_mass * mat.GRAVITY * sp)
    wave = make_wave(s, remaining, z_lo, z_hi, rng)
    return (wave if len(wave) else None), False


def fill_ends(
    s: SetupOrScenario,
    past_nominal: bool,
    inserted: int,
    requested: int,
    no_room: bool,
    n: int,
    ke_total: float,
    mass_total: float,
    mean_diameter: float,
) -> bool:
    """The native end of the fill (``engines/native/driver.py`` ``_Run.run``: the same
    ``measure.fill_may_end`` and ``measure.settle_threshold``): everything requested in (or no
    room), an explicit threshold or ``past_nominal`` (the fill is past ``fill_time``), and the
    kinetic energy per sphere ``ke_total / n`` (J) below the threshold, from the mean mass
    ``mass_total / n`` (kg) and ``mean_diameter`` (m) of the spheres in."""
    settle = _fill(deck_setup(s)).settle_kinetic_energy
    if not fill_may_end(settle, past_nominal, inserted >= requested or no_room):
        return False
    if n <= 0:
        return False
    thr = settle_threshold(settle, np.array([mass_total / n]), np.array([mean_diameter]), mat.GRAVITY)
    return bool(ke_total / n < thr)


def _predicted_top(s: Setup, solid_volume: float) -> float:
    """Predicted top of the bed (m): the height below which ``solid_volume`` at
    :data:`PLAN_PACKING` fills the hopper, plus :data:`PLAN_MARGIN` d_max."""
    target = solid_volume / PLAN_PACKING
    h = s.hopper
    margin = PLAN_MARGIN * s.particles.max_diameter
    lo, hi = h.z_exit, h.cylinder_height
    if volume_below(h, hi) <= target:
        return hi + margin
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if volume_below(h, mid) < target:
            lo = mid
        else:
            hi = mid
    return hi + margin


@dataclass
class PlannedWave:
    """A precomputed wave: its spheres and the floor of its slab (m); it may go in once the top
    of the bed + d_max is at or below ``z_lo``."""

    particles: ParticleSet
    z_lo: float


def plan_waves(s: SetupOrScenario) -> list[PlannedWave]:
    """The waves of a scheduled (deck-only) fill. Wave 0 is the native first wave (empty hopper);
    wave k ≥ 1 goes into the slab above the top predicted for waves 0..k-1 settled at
    :data:`PLAN_PACKING`, with as many spheres as are still missing. At most one wave per
    insertion interval of the longest fill, ``protocol.fill_cap``."""
    s = deck_setup(s)
    fill = _fill(s)
    rng = np.random.default_rng(fill.seed)
    requested = s.particles.count
    max_waves = int(math.floor(fill.cap / insertion_interval(s) + 1e-9)) + 1
    waves: list[PlannedWave] = []
    inserted, vol = 0, 0.0
    top = -math.inf
    while inserted < requested and len(waves) < max_waves:
        z_lo, z_hi = insertion_slab(s, top)
        if z_hi - z_lo < min_slab_height(s):
            break
        w = make_wave(s, requested - inserted, z_lo, z_hi, rng)
        if not len(w):
            break
        waves.append(PlannedWave(w, z_lo))
        inserted += len(w)
        vol += float(np.sum(np.pi / 6.0 * w.diameters**3))
        top = _predicted_top(s, vol)
    return waves
