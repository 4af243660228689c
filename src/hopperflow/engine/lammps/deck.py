"""Scenario → LAMMPS input deck (``in.hopper``) and the files it reads.

The hopper walls are LAMMPS regions — ``cylinder`` (upper cylinder, top face closed when
``hopper.top_cover``), ``cone`` and the outlet-pipe ``cylinder``, all with their other faces
``open`` — joined by ``region union`` and given to one ``fix wall/gran/region`` with our law. The
bottom cap is a separate ``fix wall/gran … zplane z_exit NULL``; ``unfix`` at the opening removes
it without touching the other walls' contact histories (LAMMPS's own funnel example redefines
the union instead, which resets them).

Protocol, as the native engine: with a ``bed`` (a settled bed, e.g. a native ``bed.npz``) the
outlet opens at once; without one, ``fix pour`` fills the upper cylinder in waves and the bed
settles for ``protocol.fill_time`` with the cap closed. The clock restarts at 0 at the opening.
Every ``output.sample_interval`` a ``fix print`` writes one row of ``timeseries.txt``:
``time discharged_mass particles_in_hopper ke_total max_overlap_ratio atoms``; the discharged mass
is the mass present at the opening minus ``mass(all, above)``, ``above`` being the region
z ≥ z_exit (particles that leave the box are deleted: ``thermo_modify lost ignore``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...geometry import box_bounds
from ...io.particles import ParticleSet, write_lammps_data
from ...psd import diameter_bounds, histogram_edges, sample_diameters
from ...scenario import Scenario
from ...timestep import choose_timestep
from ...walls import hopper_walls
from .laws import law_commands
from .walls import wall_regions

DECK = "in.hopper"
DATA = "bed.data"
from ..base import SKIN_FRACTION  # noqa: E402,F401  (neighbour skin / largest diameter, as the native engine)


def _g(x: float) -> str:
    return f"{x:.12g}"


@dataclass
class DeckInfo:
    path: Path
    dt: float
    sample_steps: int
    fill_steps: int
    run_steps: int
    has_bed: bool
    requested: int


def _processors(ranks: int) -> list[str]:
    """Domain decomposition for the tall, bottom-heavy hopper: slabs along z that ``balance``
    shifts to equal particle counts (and ``fix balance`` keeps equal as the bed drains); above 8
    ranks, recursive coordinate bisection (``comm_style tiled``)."""
    if ranks <= 1:
        return []
    if ranks <= 8:
        return [f"processors 1 1 {ranks}"]
    return ["comm_style tiled"]


def _balance(ranks: int, every: int) -> list[str]:
    if ranks <= 1:
        return []
    if ranks <= 8:
        return ["balance 1.05 shift z 20 1.02",
                f"fix bal all balance {every} 1.05 shift z 10 1.02"]
    return ["balance 1.05 rcb", f"fix bal all balance {every} 1.05 rcb"]


def _pour_commands(s: Scenario, rng: np.random.Generator) -> list[str]:
    """fix pour into the upper cylinder (waves of ``protocol.insertion_packing`` solid fraction)."""
    h = s.hopper
    dmin, dmax = diameter_bounds(s.particles)
    rins = h.cylinder_radius - 0.6 * dmax
    zlo = 0.0 if h.cone_height > 0 else 0.5 * dmax
    zhi = h.cylinder_height - 0.6 * dmax
    if s.particles.psd is None:
        diam = f"diam one {_g(s.particles.diameter)}"
    else:
        edges = histogram_edges(s.particles)
        d = sample_diameters(s.particles, 20000, rng)
        if edges is None or len(edges) > 40:
            edges = np.quantile(d, np.linspace(0, 1, 21))
        counts, edges = np.histogram(d, bins=edges)
        keep = counts > 0
        mids = np.sqrt(edges[:-1] * edges[1:])[keep]
        frac = counts[keep] / counts[keep].sum()
        frac[-1] = 1.0 - frac[:-1].sum()
        diam = "diam poly {} {}".format(len(mids), " ".join(f"{_g(a)} {_g(b)}" for a, b in zip(mids, frac)))
    seed = 1 + (s.protocol.seed % 900_000_000)
    return [
        f"region insreg cylinder z 0 0 {_g(rins)} {_g(zlo)} {_g(zhi)} side in units box",
        f"fix ins all pour {s.particles.count} 1 {seed} region insreg {diam} "
        f"dens {_g(s.particles.density)} {_g(s.particles.density)} vol {_g(s.protocol.insertion_packing)} 200",
    ]


def _wall_regions(s: Scenario) -> list[str]:
    """The hopper's walls as LAMMPS regions: the wall model's translation
    (:func:`hopperflow.engine.lammps.walls.wall_regions`)."""
    return wall_regions(hopper_walls(s.hopper))


def bed_for_lammps(bed: ParticleSet, s: Scenario) -> ParticleSet:
    """The bed's particles that lie inside the box (LAMMPS refuses atoms outside it)."""
    box = box_bounds(s.hopper)
    inside = np.all((bed.positions > box[:, 0]) & (bed.positions < box[:, 1]), axis=1)
    return bed.select(inside)


def write_deck(s: Scenario, out_dir: str | Path, *, bed: ParticleSet | None = None,
               ranks: int | None = None) -> DeckInfo:
    """Write ``in.hopper`` (and ``bed.data`` when ``bed`` is given) into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ranks = s.engine.ranks if ranks is None else ranks
    h, p = s.hopper, s.protocol
    dt = choose_timestep(s).dt
    dmin, dmax = diameter_bounds(s.particles)
    law = law_commands(s)
    box = box_bounds(h)
    sample = max(1, int(round(s.output.sample_interval / dt)))
    fill_steps = 0 if bed is not None else max(0, int(round(p.fill_time / dt)))
    run_steps = max(1, int(round(p.run_time / dt)))
    monodisperse = s.particles.psd is None
    L = []
    add = L.append
    add(f"# hopperflow LAMMPS deck for scenario '{s.name}' (law {s.contact.law}); SI units")
    add("units si")
    add("atom_style sphere")
    add("atom_modify map array")
    add("boundary f f f")
    add("newton off")
    add("comm_modify vel yes")
    L += _processors(ranks)
    if bed is not None:
        b = bed_for_lammps(bed, s)
        write_lammps_data(out / DATA, b, box, title=f"hopperflow bed for {s.name}")
        add(f"read_data {DATA}")
        requested = len(b)
    else:
        add(f"region box block {_g(box[0,0])} {_g(box[0,1])} {_g(box[1,0])} {_g(box[1,1])} "
            f"{_g(box[2,0])} {_g(box[2,1])} units box")
        add("create_box 1 box")
        requested = s.particles.count
    add(f"neighbor {_g(SKIN_FRACTION * dmax)} bin")
    add("neigh_modify delay 0 every 1 check yes")
    add(law.pair_style)
    add(law.pair_coeff)
    add(f"timestep {dt:.12g}")
    add("fix grav all gravity 9.81 vector 0 0 -1")
    add("fix integ all nve/sphere")
    L += _wall_regions(s)
    add(f"fix walls all wall/gran/region {law.wall_args} region hopper")
    add(f"fix cap all wall/gran {law.wall_args} zplane {_g(h.z_exit)} NULL")
    # measurements
    add(f"region above block INF INF INF INF {_g(h.z_exit)} INF units box")
    add("compute ket all ke")
    add("compute ker all erotate/sphere")
    add("variable ke equal c_ket+c_ker")
    if monodisperse:
        add("compute pdist all pair/local dist")
        add("compute dmin all reduce min c_pdist inputs local")
        add(f"variable ovl equal (1.0-c_dmin/{_g(s.particles.diameter)})*(c_dmin<{_g(s.particles.diameter)})")
    else:
        add("variable ovl equal 0.0")  # not measured for polydisperse beds (see docs/lammps.md)
    add("variable nin equal count(all,above)")
    add("variable nall equal atoms")
    add(f"thermo {sample}")
    add("thermo_style custom step time atoms v_nin c_ket c_ker")
    add("thermo_modify lost ignore norm no flush yes")
    every_bal = max(100, 10 * sample)
    L += _balance(ranks, every_bal) if bed is not None else []
    if bed is None:
        add("# ---- fill: pour, settle with the cap closed")
        L += _pour_commands(s, np.random.default_rng(p.seed))
        add(f"variable tf equal time-{_g(fill_steps * dt)}")
        add("variable mdf equal mass(all)-mass(all,above)")
        add(f'fix fts all print {sample} "${{tf}} ${{mdf}} ${{nin}} ${{ke}} ${{ovl}} ${{nall}}" '
            'file fill_timeseries.txt screen no title "# time discharged_mass in_hopper ke ovl atoms"')
        if ranks > 1:
            L += _balance(ranks, every_bal)
        if p.settle_kinetic_energy is not None:
            add(f"variable settled equal (atoms>0)*(time>{_g(0.1 * fill_steps * dt)})*"
                f"(v_ke/(atoms+1e-300)<{_g(p.settle_kinetic_energy)})")
            add(f"fix settle all halt {sample} v_settled > 0.5 error continue")
        add(f"run {fill_steps}")
        add("unfix ins")
        add("unfix fts")
        if p.settle_kinetic_energy is not None:
            add("unfix settle")
    add("# ---- the settled bed at the opening")
    add("write_dump all custom bed.dump id type x y z vx vy vz omegax omegay omegaz diameter mass "
        "modify sort id format float %.12g")
    add('print "particles_inserted $(atoms)" file inserted.txt screen no')
    add("# ---- release: remove the cap, restart the clock")
    add("unfix cap")
    add("reset_timestep 0 time 0.0")
    add("variable m0 equal $(mass(all):%.17g)")
    add("variable md equal v_m0-mass(all,above)")
    add(f'fix ts all print {sample} "${{t}} ${{md}} ${{nin}} ${{ke}} ${{ovl}} ${{nall}}" '
        'file timeseries.txt screen no title "# time discharged_mass in_hopper ke ovl atoms"')
    add("variable t equal time")
    add(f"fix overlap all halt {sample} v_ovl > {_g(p.max_overlap_ratio)} error hard message yes")
    add('print "run_time" file stop_reason.txt screen no')
    # stopping rules: run in segments; empty → stop; no flow for clog_time → stop
    seg = run_steps
    if p.clog_time is not None:
        seg = max(sample, int(round(p.clog_time / dt)))
    nseg = int(math.ceil(run_steps / seg))
    if p.stop_when_empty:
        add(f"fix empty all halt {sample} v_nin < 0.5 error continue")
    add("variable mlast equal 0.0")
    add(f"variable seg loop {nseg}")
    add("label segment")
    add(f"run {seg} upto" if nseg > 1 else f"run {run_steps}")
    if p.stop_when_empty:
        add('if "${nin} < 0.5" then "print empty file stop_reason.txt screen no" "jump SELF finish"')
    if p.clog_time is not None:
        add('if "${md} <= ${mlast}" then "print no_flow file stop_reason.txt screen no" "jump SELF finish"')
        add("variable mlast delete")
        add("variable mlast equal $(v_md:%.17g)")
    if nseg > 1:
        add(f'if "$(step) >= {run_steps}" then "jump SELF finish"')
        add("next seg")
        add("jump SELF segment")
    add("label finish")
    add("write_dump all custom final.dump id type x y z vx vy vz omegax omegay omegaz diameter mass "
        "modify sort id format float %.12g")
    add('print "simulated_time $(time:%.12g) steps $(step)" file final.txt screen no')
    text = "\n".join(L) + "\n"
    # `run N upto` with N = segment end: rewrite the segment runs as absolute targets
    if nseg > 1:
        nxt = f"(step+{seg})"
        text = text.replace(f"run {seg} upto",
                            f"run $({nxt}*({nxt}<{run_steps})+{run_steps}*({nxt}>={run_steps}):%.0f) upto")
    path = out / DECK
    path.write_text(text)
    return DeckInfo(path, dt, sample, fill_steps, run_steps, bed is not None, requested)


def batch_script(s: Scenario, deck: Path, ranks: int) -> str:
    """A Slurm batch script example for a cluster's own LAMMPS (``srun lmp -in in.hopper``)."""
    nodes = max(1, math.ceil(ranks / 64))
    return f"""#!/bin/bash
# hopperflow: run scenario '{s.name}' with a site LAMMPS build (needs the GRANULAR package).
# Submit from this directory: sbatch run_lammps.slurm ; then read the results back in Python:
#   from hopperflow.engine.lammps import read_run_dir; out = read_run_dir(scenario, ".")
#SBATCH --job-name=hopperflow-{s.name}
#SBATCH --nodes={nodes}
#SBATCH --ntasks={ranks}
#SBATCH --time=24:00:00
module load lammps   # or: spack load lammps+granular, or the path to your lmp
srun lmp -in {deck.name} -log log.lammps
"""
