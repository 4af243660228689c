"""Write the LAMMPS decks of a fixed set of cases into a folder, to diff two trees' deck text.

    PYTHONPATH=OLD/src python benchmarks/lammps_decks.py /tmp/decks-old
    PYTHONPATH=NEW/src python benchmarks/lammps_decks.py /tmp/decks-new
    diff -r /tmp/decks-old /tmp/decks-new && echo identical

Cases: scheduled and driven fill, from a bed (as ``--from``), monodisperse and polydisperse
(lognormal PSD), clog_time set and unset, stop_when_empty on and off, an explicit settle
threshold, 1 and 4 ranks, snapshots (``output.snapshot_interval``), the quick and paper-mini presets. Every file written (in.hopper,
setup.in, discharge.in, wave_k.in, wave_k.data, bed.data) is kept.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from hopperflow.engines.lammps import deck as D
from hopperflow.io.particles import ParticleSet
from hopperflow.model.scenario import load_scenario

POLY = ["particles.psd.kind=lognormal", "particles.psd.median=0.1", "particles.psd.gsd=1.15"]
SMALL = ["particles.count=700", "protocol.fill_time=1.5", "protocol.run_time=4.0"]

NOCLOG = "protocol.clog_time=None"  # applied after loading (an override cannot unset a field)

CASES: dict[str, tuple[str, list[str]]] = {
    "quick": ("quick", []),
    "quick_noclog": ("quick", SMALL + [NOCLOG]),
    "quick_noempty_noclog": ("quick", SMALL + ["protocol.stop_when_empty=false", NOCLOG]),
    "quick_clog": ("quick", SMALL + ["protocol.clog_time=1.0"]),
    "quick_clog_odd": ("quick", SMALL + ["protocol.clog_time=0.7", "protocol.run_time=3.3"]),
    "quick_noempty": ("quick", SMALL + ["protocol.stop_when_empty=false"]),
    "quick_noempty_clog": ("quick", SMALL + ["protocol.stop_when_empty=false", "protocol.clog_time=1.0"]),
    "quick_settle": ("quick", SMALL + ["protocol.settle_kinetic_energy=0.01"]),
    "quick_poly": (
        "quick",
        SMALL + POLY + ["hopper.cylinder_height=1.0", "protocol.insertion_packing=0.15", "protocol.fill_time=4.0"],
    ),
    "quick_ranks4": ("quick", SMALL + ["engine.ranks=4", "protocol.clog_time=1.0"]),
    "quick_ranks12": ("quick", SMALL + ["engine.ranks=12"]),
    "quick_sample": ("quick", SMALL + ["output.sample_interval=0.02", "protocol.clog_time=0.01"]),
    "quick_hertz_history": ("quick", SMALL + ["contact.law=hertz_history"]),
    "quick_snapshots": ("quick", SMALL + ["output.snapshot_interval=0.25"]),  # dumps: differs from trees before them
    "paper_mini": ("paper-mini", []),
    "paper_mini_noclog": ("paper-mini", [NOCLOG]),
}


def _bed(s, n: int = 200) -> ParticleSet:
    """A deterministic bed inside the cylinder (positions only matter for the data file)."""
    rng = np.random.default_rng(7)
    h = s.hopper
    r = rng.uniform(0, 0.8 * h.cylinder_radius, n)
    a = rng.uniform(0, 2 * np.pi, n)
    z = rng.uniform(0.1, 0.8 * h.cylinder_height, n)
    pos = np.column_stack([r * np.cos(a), r * np.sin(a), z])
    d = np.full(n, s.particles.diameter) * rng.uniform(0.95, 1.05, n) if s.particles.psd else s.particles.diameter
    return ParticleSet(pos, np.broadcast_to(d, (n,)).copy(), s.particles.density)


def main(out: Path) -> None:
    for name, (preset, ov) in CASES.items():
        try:
            s = load_scenario(preset, [o for o in ov if o != NOCLOG] + ["engine.name=lammps"])
            if NOCLOG in ov:
                s = s.model_copy(update={"protocol": s.protocol.model_copy(update={"clog_time": None})})
        except Exception as err:  # noqa: BLE001 - a case a tree cannot express is reported, not fatal
            print(f"{name}: skipped ({err})")
            continue
        for mode in ("scheduled", "driven"):
            info = D.write_deck(s, out / f"{name}_{mode}", fill=mode)
            print(f"{name}_{mode}: {info.path.name} sample {info.sample_steps} run {info.run_steps}")
        D.write_deck(s, out / f"{name}_from_bed", bed=_bed(s))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
