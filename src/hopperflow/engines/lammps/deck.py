"""Scenario → LAMMPS input deck (``in.hopper``) and the files it reads.

The hopper walls are LAMMPS regions — ``cylinder`` (upper cylinder, top face closed when
``hopper.top_cover``), ``cone`` and the outlet-pipe ``cylinder``, all with their other faces
``open`` — joined by ``region union`` and given to one ``fix wall/gran/region`` with our law. The
bottom cap is a separate ``fix wall/gran … zplane z_exit NULL``; ``unfix`` at the opening removes
it without touching the other walls' contact histories (LAMMPS's own funnel example redefines
the union instead, which resets them).

Protocol, as the native engine, from the phases of :func:`hopperflow.model.protocol.phases`
(Fill, Release, Discharge): with a ``bed`` (a settled bed, e.g. a native ``bed.npz``) the
outlet opens at once; without one, hopperflow's own insertion waves (engines/native/insertion.py,
one ``wave_k.data`` each, added with ``read_data … add append``; see fill.py) fill the upper
cylinder and the bed settles with the cap closed for the Fill's ``duration``, or longer (up to
its ``cap``) until every sphere is in and the bed has settled, or shorter with an explicit
``settle_kinetic_energy`` (the native rule, fill.fill_ends). ``fill_state.txt`` records the
fill's end (LAMMPS time, atoms, no room). Release: ``unfix cap`` and the clock restarts at 0.
Discharge: ``run_time`` in ``run … upto`` segments, each of its stop rules written by its
translation in :data:`STOP_RULES` (``empty``: ``fix halt`` on ``count(all,above)`` and a check;
``no_flow``: segments of the window, stop when a segment discharged nothing).
Every ``reporter(s, "timeseries").every_steps(dt)`` steps a ``fix print`` writes one row of
``timeseries.txt``: ``time discharged_mass in_hopper ke ovl atoms`` (title line the same), then one
column per registered LAMMPS measurement (:func:`hopperflow.measure.registry.lammps_measurements`,
named in the title); the discharged mass is the mass present at the opening minus
``mass(all, above)``, ``above`` being the region z ≥ z_exit (particles that leave the box are
deleted: ``thermo_modify lost ignore``).
The snapshot reporter (``output.snapshot_interval``, ``reporter(s, "snapshots").every_steps(dt)``
steps): ``dump … custom`` files in ``snapshots/`` with the native snapshot's columns,
``fill.<step>.dump`` during the fill and ``particles.<step>.dump`` after the opening (the step
counter restarts there, hence two names); the engine renumbers them into the native series
(:mod:`hopperflow.engines.lammps.snapshots`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...io.particles import ParticleSet, write_lammps_data
from ...measure.bed import DEFAULT_SETTLE_FRACTION
from ...measure.registry import Measurement, lammps_measurements
from ...model.materials import GRAVITY
from ...model.protocol import Discharge, Fill, Release, StopRule, phases
from ...model.setup import Setup, SetupOrScenario
from .laws import law_commands
from .resolved import deck_setup
from .walls import wall_regions

DECK = "in.hopper"
DATA = "bed.data"
SETUP = "setup.in"  # driven fill: everything before the fill
DISCHARGE = "discharge.in"  # driven fill: release and discharge
RESUME_DECK = "in.resume"  # the deck that goes on from a checkpoint (write_deck(resume=…))
WAVE_DATA = "wave_{}.data"
WAVE_IN = "wave_{}.in"
SNAPSHOT_DIR = "snapshots"  # the snapshot dumps, beside the deck
FILL_SNAPSHOTS = "fill.*.dump"  # during the fill: * = steps since the fill began (9 digits)
DISCHARGE_SNAPSHOTS = "particles.*.dump"  # from the opening: * = steps since the opening
# the columns of hopperflow.io.particles.write_lammps_dump (the native snapshots), same names
SNAPSHOT_COLUMNS = "id type x y z vx vy vz omegax omegay omegaz radius diameter mass"
# stop and checkpoint (issue 21 item 4): every ``run`` goes in chunks of chunk_steps on a fixed grid
# (chunk_<phase>.in); the engine creates STOP_FILE on SIGINT/SIGTERM, and after the chunk that is
# running LAMMPS writes CHECKPOINT_RESTART and CHECKPOINT_STATE (the deck's own variables) and quits
# with status CHECKPOINT_STATUS. Why chunks and not ``fix halt`` at any step: LAMMPS evaluates the
# velocity-dependent granular forces again at the start of every ``run`` (with the full-step
# velocities), so a run split at a step of its own is not bit-identical to the unsplit one (the
# restart file itself is exact); on the grid, the uninterrupted run is split at the same steps.
STOP_FILE = "hf_stop"
CHECKPOINT_RESTART = "checkpoint.restart"
CHECKPOINT_STATE = "checkpoint_state.txt"
CHECKPOINT_STATUS = 3
PROGRESS_FILE = "hf_progress.txt"  # "step time atoms in_hopper" after every chunk
PROGRESS_DISCHARGE = "hf_progress_discharge.txt"  # … from the opening
CHUNK_PARTICLE_STEPS = 500_000  # particle-steps per chunk (~0.5 s of wall time at 1e6 particle-steps/s)
SNAPSHOT_MODIFY = "pad 9 sort id time yes format float %.9g colname omegax wx colname omegay wy colname omegaz wz"
from ..base import SKIN_FRACTION  # noqa: E402,F401  (neighbour skin / largest diameter, as the native engine)


def _g(x: float) -> str:
    return f"{x:.12g}"


def chunk_steps(s: Setup) -> int:
    """Steps per chunk, between two looks at the stop file: :data:`CHUNK_PARTICLE_STEPS` / the
    particles requested (at least 1), ~0.5 s of wall time at 1e6 particle-steps/s: SIGINT/SIGTERM
    stop a run within 2 s down to 2.5e5 particle-steps/s, whenever the next sample is. Fixed by
    the scenario, so that an uninterrupted run and a resumed one split their runs at the same steps."""
    return max(1, math.ceil(CHUNK_PARTICLE_STEPS / max(int(s.particles.count), 1)))


def _chunk_file(out: Path, phase: str, chunk: int, post: str, go_on: str = "") -> None:
    """``chunk_<phase>.in``: ``run … upto`` the target ``hftgt`` in chunks ending on the grid of
    ``chunk`` steps; before each, a set stop file writes the checkpoint (``checkpoint_<phase>.in``)
    and quits. Never at the segment's end before what follows it (the wave, the stop rules): that
    needs a run's setup after a restart (a run of 0 steps: one setup more than the uninterrupted
    run had, and no longer bit-identical); at the next segment's start instead. ``go_on``: a
    further condition for the next chunk (the ``empty`` stop rule's ``fix halt`` ends the segment)."""
    cond = "$(step) < ${hftgt}" + (f" && {go_on}" if go_on else "")
    g = f"((floor(step/{chunk})+1)*{chunk})"  # the next step on the grid
    (out / f"chunk_{phase}.in").write_text(
        "\n".join(
            [
                f"# the {phase}'s run to step hftgt in chunks of {chunk} steps (a stop file is looked for before each)",
                "label hfchunk",
                'if "$(step) >= ${hftgt}" then "jump SELF hfchunk_end"',
                f'if "${{hfstop}} > 0.5" then "include checkpoint_{phase}.in"',
                f"variable hfnext equal $(v_hftgt*(v_hftgt<{g})+{g}*(v_hftgt>={g}):%.0f)",
                f"run ${{hfnext}} upto{post}",
                f'if "{cond}" then "jump SELF hfchunk"',
                "label hfchunk_end",
            ]
        )
        + "\n"
    )


def _checkpoint_file(out: Path, phase: str, variables: list[str], name: str | None = None) -> None:
    """``checkpoint_<phase>.in``: the restart file, the deck's own state (``variables`` printed
    at full precision, with the step and the phase) and ``quit`` with :data:`CHECKPOINT_STATUS`."""
    vals = " ".join(f"{v} $(v_{v}:%.17g)" for v in variables)
    (out / f"checkpoint_{name or phase}.in").write_text(
        "\n".join(
            [
                f"# stopped (SIGINT/SIGTERM: {STOP_FILE} exists): checkpoint of the {phase} and quit",
                f"write_restart {CHECKPOINT_RESTART}",
                f'print "phase {phase} step $(step) {vals}" file {CHECKPOINT_STATE} screen no',
                f"quit {CHECKPOINT_STATUS}",
            ]
        )
        + "\n"
    )


def read_checkpoint_state(path: Path) -> dict:
    """``checkpoint_state.txt`` → {"phase": str, "step": int, variable: float …}."""
    f = path.read_text().split()
    out: dict = {f[i]: f[i + 1] for i in range(0, len(f) - 1, 2)}
    for k, v in out.items():
        if k != "phase":
            out[k] = int(v) if k == "step" else float(v)
    return out


def _resumed(lines: list[str]) -> list[str]:
    """A resumed deck's lines: ``fix … print … file X`` appends to X, every ``dump`` appends."""
    R: list[str] = []
    for line in lines:
        if line.startswith("fix ") and " print " in line:
            line = re.sub(r'" file (\S+)', r'" append \1', line, count=1)
        R.append(line)
        if line.startswith("dump ") and "*" not in line.split()[4]:  # a per-step file is written anew
            R.append(f"dump_modify {line.split()[1]} append yes")
    return R


@dataclass
class DeckInfo:
    path: Path
    dt: float
    sample_steps: int
    fill_steps: int
    run_steps: int
    has_bed: bool
    requested: int
    fill: str = "scheduled"  # "scheduled" (complete in.hopper) or "driven" (setup.in + discharge.in)
    planned: int | None = None  # spheres in the scheduled waves
    cap_steps: int = 0  # the longest fill (protocol.fill_cap), steps
    snapshot_steps: int | None = None  # snapshot dumps every this many steps (None: no snapshots)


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
        return ["balance 1.05 shift z 20 1.02", f"fix bal all balance {every} 1.05 shift z 10 1.02"]
    return ["balance 1.05 rcb", f"fix bal all balance {every} 1.05 rcb"]


def _wall_regions(s: Setup) -> list[str]:
    """The hopper's walls as LAMMPS regions: the wall model's translation
    (:func:`hopperflow.engines.lammps.walls.wall_regions`)."""
    return wall_regions(s.walls)


def bed_for_lammps(bed: ParticleSet, s: Setup) -> ParticleSet:
    """The bed's particles that lie inside the box (LAMMPS refuses atoms outside it)."""
    box = s.box
    inside = np.all((bed.positions > box[:, 0]) & (bed.positions < box[:, 1]), axis=1)
    return bed.select(inside)


TS_RAW = "time discharged_mass in_hopper ke ovl atoms"  # the raw columns of fix print, in order


def _extra_measurements() -> tuple[Measurement, ...]:
    """The registered measurements LAMMPS computes (:func:`hopperflow.measure.registry.lammps_measurements`)."""
    return lammps_measurements()


def _measurement_lines(extra: tuple[Measurement, ...]) -> list[str]:
    """Each registered measurement's setup commands and its ``variable m_NAME equal FORMULA``."""
    L: list[str] = []
    for m in extra:
        L += [f"# measurement {m.name} ({m.unit}): {m.description}", *m.lammps_setup]
        L.append(f"variable m_{m.name} equal {m.lammps}")
    return L


def _print_row(first: str, variables: str, extra: tuple[Measurement, ...]) -> tuple[str, str]:
    """A ``fix print`` row (``${first} …``, the built-in variables then ``${m_NAME}`` per extra
    measurement) and its title (:data:`TS_RAW` then the extra columns' names)."""
    row = f"${{{first}}} {variables}" + "".join(f" ${{m_{m.name}}}" for m in extra)
    title = "# " + TS_RAW + "".join(f" {m.name}" for m in extra)
    return row, title


_BUILTIN_VARS = "${md} ${nin} ${ke} ${ovl} ${nall}"


def _fill_prelude(
    s: Setup, dt: float, fill_steps: int, sample: int, ranks: int, every_bal: int, extra: tuple = ()
) -> list[str]:
    """The fill's time series (``fill_timeseries.txt``, time counted from −fill_time) and, on
    several ranks, the load balance (both fill modes)."""
    row, title = _print_row("tf", _BUILTIN_VARS.replace("${md}", "${mdf}"), extra)
    L = [
        f"variable tf equal time-{_g(fill_steps * dt)}",
        "variable mdf equal mass(all)-mass(all,above)",
        f'fix fts all print {sample} "{row}" file fill_timeseries.txt screen no title "{title}"',
    ]
    if ranks > 1:
        L += _balance(ranks, every_bal)
    if s.output.fields:  # the outlet slab and the force sums at every row for the time-series columns (fields.py)
        from .fields import fill_dump_commands

        L += fill_dump_commands(s, sample)
    return L


def wave_file(k: int) -> str:
    return WAVE_DATA.format(k)


def write_wave(out: Path, k: int, wave: ParticleSet, s: Setup) -> str:
    """``wave_k.data`` (atom style sphere, with velocities) for ``read_data … add append``."""
    name = wave_file(k)
    write_lammps_data(out / name, wave, s.box, title=f"hopperflow insertion wave {k} for {s.name}")
    return name


def _scheduled_fill(
    s: Setup, out: Path, dt: float, fill_steps: int, sample: int, cap_steps: int, fill: Fill, resume: dict | None = None
) -> tuple[list[str], int]:
    """Deck lines of a scheduled fill (fill.plan_waves) and the wave files beside the deck:
    ``wave_k.data`` (the spheres) and ``wave_k.in`` (when wave k goes in). The end rule is the
    native one (fill.fill_ends): with every planned wave in (or no room) the fill ends once
    KE/n is below the threshold — an explicit ``protocol.settle_kinetic_energy`` at once, the
    default 1e-3 (mass(all)/atoms) g (mean diameter) after ``fill_steps`` — else at
    ``cap_steps``. Returns (lines, spheres planned)."""
    from ..native.insertion import insertion_slab, min_slab_height
    from .fill import NO_ROOM_KE, insertion_interval, plan_waves, spacing

    waves = plan_waves(s)
    nw = len(waves)
    dmax = s.particles.max_diameter
    iv = insertion_interval(s) - 1e-12
    ke_room = NO_ROOM_KE * 9.81 * spacing(s)
    for k, w in enumerate(waves):
        write_wave(out, k, w.particles, s)
        if k == 0:
            continue
        (out / WAVE_IN.format(k)).write_text(
            "\n".join(
                [
                    f"# insertion wave {k} of {nw - 1}: {len(w.particles)} spheres in z >= {_g(w.z_lo)} m. In once an",
                    "# insertion interval has passed since the last wave and the top of the bed + d_max is below",
                    "# that; no room (no more waves) if the bed has settled first (KE/n < 1e-3 m g s).",
                    f'if "$(time-v_tlast) >= {_g(iv)} && $(c_ztop+{_g(dmax)}) <= {_g(w.z_lo)}" then &',
                    f'  "read_data {wave_file(k)} add append" "variable tlast equal $(time)" "variable wk equal {k + 1}" &',
                    f'elif "$(time-v_tlast) >= {_g(iv)} && $(v_ke/atoms-{_g(ke_room)}*mass(all)/atoms) < 0" then &',
                    f'  "variable wk equal {nw}" "variable noroom equal 1"',
                ]
            )
            + "\n"
        )
    thr = fill.settle_kinetic_energy
    nxt = f"(step+{sample})"
    # segment end: the nominal end fill_steps first, then the cap (as native: end = 0, then t_cap)
    tgt = f"((step<{fill_steps})*{fill_steps}+(step>={fill_steps})*{cap_steps})"
    L = [f"# {nw} insertion wave(s) planned, {sum(len(w.particles) for w in waves)} spheres (see fill.py)"]
    if resume is None:
        L += [
            "variable noroom equal 0",
            "variable tlast equal 0.0",  # LAMMPS time of the last wave (wave 0 at 0)
            f"variable wk equal {1}",
        ]
        if nw:
            L.append(f"read_data {wave_file(0)} add append")
    else:  # resumed from a checkpoint inside the fill: the deck's state at that step
        L += [
            f"variable noroom equal {int(resume['noroom'])}",
            f"variable tlast equal {resume['tlast']:.17g}",
            f"variable wk equal {int(resume['wk'])}",
            f"variable hftgt equal {int(resume['hftgt'])}",  # inside the segment that was stopped
            "jump SELF fill_run",
        ]
    L += [
        "label fill",
        f"variable hftgt equal $({nxt}*({nxt}<{tgt})+{tgt}*({nxt}>={tgt}):%.0f)",
        "label fill_run",
        "include chunk_fill.in",
    ]
    if nw > 1:
        L.append(f'if "${{wk}} < {nw}" then "include wave_${{wk}}.in"')
    if thr is not None:  # explicit: ends the fill at once
        L.append(f'if "${{wk}} >= {nw} && $(atoms) > 0 && $(v_ke/atoms) < {_g(thr)}" then "jump SELF fill_done"')
    else:  # default (measure.settle_threshold): ends only an extended fill
        L.append(
            f'if "${{wk}} >= {nw} && $(step) >= {fill_steps} && $(atoms) > 0 && '
            f'$(v_ke/atoms-{_g(DEFAULT_SETTLE_FRACTION * GRAVITY)}*mass(all)/atoms*c_dmean) < 0" '
            'then "jump SELF fill_done"'
        )
    L += [f'if "$(step) >= {cap_steps}" then "jump SELF fill_done"', "jump SELF fill", "label fill_done"]
    planned = sum(len(w.particles) for w in waves)
    if planned < s.particles.count:
        # the plan found no room for the rest above the predicted bed: the native no-room test
        # on the real one (slab above it thinner than min_slab_height, bed settled)
        z_hi = insertion_slab(s, -math.inf)[1]
        L.append(
            f'if "${{wk}} >= {nw} && $(c_ztop+{_g(dmax)}) > {_g(z_hi - min_slab_height(s))} && '
            f'$(v_ke/atoms-{_g(ke_room)}*mass(all)/atoms) < 0" then "variable noroom equal 1"'
        )
    L.append('print "no_room ${noroom}" file fill_noroom.txt screen no')
    return L, planned


def _snapshot_dump(name: str, pattern: str, every: int) -> list[str]:
    """``dump NAME all custom EVERY snapshots/PATTERN`` with the native snapshot's columns, header
    (``ITEM: TIME`` first) and number format, zero-padded step numbers, sorted by id."""
    return [
        f"dump {name} all custom {every} {SNAPSHOT_DIR}/{pattern} {SNAPSHOT_COLUMNS}",
        f"dump_modify {name} {SNAPSHOT_MODIFY}",
    ]


def _fill_snapshots(every: int) -> list[str]:
    """The snapshot reporter during the fill: a dump every ``every`` steps from the fill's start
    (step 0, the first wave in), as the native grid k · snapshot_interval from the fill's start."""
    return [
        f"# ---- snapshots every {every} steps (output.snapshot_interval), from the fill's start",
        f"shell mkdir {SNAPSHOT_DIR}",
        *_snapshot_dump("snapf", FILL_SNAPSHOTS, every),
    ]


def _discharge_snapshots(every: int, after_fill: bool) -> list[str]:
    """The snapshot reporter from the opening (after ``reset_timestep 0``). After a fill, the
    dump stays on the fill's grid: ``dump_modify every v_snapnext``, the next step past the
    current one that lies a multiple of ``every`` steps after the fill's start (``snapoff``: the
    fill's steps; the opening itself is the fill's last dump when it lies on the grid). From a
    bed, every ``every`` steps from the opening (step 0 included), as native."""
    L = [f"# ---- snapshots every {every} steps from the opening (output.snapshot_interval)"]
    if not after_fill:
        return L + [f"shell mkdir {SNAPSHOT_DIR}", *_snapshot_dump("snapd", DISCHARGE_SNAPSHOTS, every)]
    L.append(f"variable snapnext equal (floor((step+v_snapoff)/{every})+1)*{every}-v_snapoff")
    L += _snapshot_dump("snapd", DISCHARGE_SNAPSHOTS, every)
    L.append("dump_modify snapd every v_snapnext")
    return L


@dataclass
class StopCommands:
    """A stop rule's LAMMPS commands: ``setup`` before the discharge's segment loop, ``check``
    after each segment's ``run`` (``jump SELF finish`` ends the discharge; print the rule's
    reason to ``stop_reason.txt`` first), and ``segment_steps``, the segment length the rule
    needs (None: any; the loop then runs ``run_time`` in one segment)."""

    setup: list[str]
    check: list[str]
    segment_steps: int | None = None


def _stop_empty(rule: StopRule, dt: float, sample: int) -> StopCommands:
    """``empty``: nothing left above the pipe exit. ``fix halt`` stops the run at the first row
    with no atom in region ``above``; the check after the run records it and ends the loop."""
    return StopCommands(
        [f"fix empty all halt {sample} v_nin < 0.5 error continue"],
        [f'if "${{nin}} < 0.5" then "print {rule.reason} file stop_reason.txt screen no" "jump SELF finish"'],
    )


def _stop_no_flow(rule: StopRule, dt: float, sample: int) -> StopCommands:
    """``no_flow``: nothing discharged for ``window`` s. The discharge runs in segments of the
    window (at least one sample); a segment that ends with no more discharged mass than the
    previous one (``mlast``, the discharged mass at the last check) stops it."""
    if rule.window is None or not rule.window > 0:
        raise ValueError(f"stop rule 'no_flow': window = {rule.window!r} s, expected > 0")
    return StopCommands(
        [],
        [
            f'if "${{md}} <= ${{mlast}}" then "print {rule.reason} file stop_reason.txt screen no" "jump SELF finish"',
            "variable mlast delete",
            "variable mlast equal $(v_md:%.17g)",
        ],
        max(sample, int(round(rule.window / dt))),
    )


STOP_RULES: dict[str, Callable[[StopRule, float, int], StopCommands]] = {"empty": _stop_empty, "no_flow": _stop_no_flow}
"""StopRule.reason → ``f(rule, dt s, sample_steps) -> StopCommands``, its LAMMPS translation. A new
rule (a new :class:`hopperflow.model.protocol.StopRule` reason) is one function and one entry here."""


def stop_rule_commands(rule: StopRule, dt: float, sample: int) -> StopCommands:
    """The LAMMPS translation of one stop rule (:data:`STOP_RULES`); ValueError for a rule the
    deck cannot write."""
    f = STOP_RULES.get(rule.reason)
    if f is None:
        raise ValueError(
            f"stop rule {rule.reason!r}: the LAMMPS deck has no translation for it (known: {', '.join(STOP_RULES)})"
        )
    return f(rule, dt, sample)


def _discharge_loop(discharge: Discharge, dt: float, sample: int, resume: dict | None = None) -> list[str]:
    """The discharge: ``run_time`` in segments, each stop rule's setup before the loop and its
    check after every segment (:func:`stop_rule_commands`); the segment runs are ``run N upto``
    with absolute targets ``hftgt`` (a run stopped inside a segment and resumed ends that segment
    where the uninterrupted one does), run in chunks (:func:`_chunk_file`: after each, a stop
    file writes the checkpoint), before the rules' checks. ``resume``: the checkpoint's state (the segment counter ``seg``, ``mlast``,
    the segment's target ``hftgt``)."""
    run_steps = max(1, int(round(discharge.run_time / dt)))
    rules = [stop_rule_commands(r, dt, sample) for r in discharge.stop_rules]
    segs = {c.segment_steps for c in rules if c.segment_steps is not None}
    if len(segs) > 1:
        raise ValueError(f"stop rules {[r.reason for r in discharge.stop_rules]} ask for different segment lengths")
    seg = segs.pop() if segs else run_steps
    nseg = int(math.ceil(run_steps / seg))
    D: list[str] = []
    for c in rules:
        D += c.setup
    if resume is None:
        D.append("variable mlast equal 0.0")  # the discharged mass at the last check
        D.append(f"variable seg loop {nseg}")
    else:
        D.append(f"variable mlast equal {resume['mlast']:.17g}")
        D.append(f"variable seg loop {int(resume['seg'])} {nseg}")
    if resume is not None:  # inside the segment that was stopped: on to its target
        D.append(f"variable hftgt equal {int(resume['hftgt'])}")
        D.append("jump SELF segment_run")
    D.append("label segment")
    if nseg > 1:
        nxt = f"(step+{seg})"
        D.append(f"variable hftgt equal $({nxt}*({nxt}<{run_steps})+{run_steps}*({nxt}>={run_steps}):%.0f)")
    else:
        D.append(f"variable hftgt equal {run_steps}")
    D.append("label segment_run")
    D.append("include chunk_discharge.in")
    for c in rules:
        D += c.check
    if nseg > 1:
        D.append(f'if "$(step) >= {run_steps}" then "jump SELF finish"')
        D.append("next seg")
        D.append("jump SELF segment")
    D.append("label finish")
    return D


def write_deck(
    s: SetupOrScenario,
    out_dir: str | Path,
    *,
    bed: ParticleSet | None = None,
    ranks: int | None = None,
    fill: str = "scheduled",
    protocol: tuple[Fill, Release, Discharge] | None = None,
    resume: dict | None = None,
) -> DeckInfo:
    """Write the LAMMPS input into ``out_dir``: ``bed.data`` when ``bed`` is given; without one,
    the fill per ``fill``:

    * ``"scheduled"``: ``in.hopper``, complete (wave files ``wave_k.data``/``wave_k.in`` beside
      it; fill.plan_waves) — what ``--deck-only`` writes, runs without Python;
    * ``"driven"``: ``setup.in`` (up to the fill) and ``discharge.in`` (release onwards); the
      fill between them is driven from Python (engine.py, fill.next_wave).

    The protocol is ``protocol`` (Fill, Release, Discharge), by default the scenario's
    (:func:`hopperflow.model.protocol.phases`, the Fill of zero duration with a bed): the fill's
    duration, cap and settle threshold, the discharge's ``run_time`` and its stop rules (each
    written by :data:`STOP_RULES`). The time series' rows come every
    ``reporter(s, "timeseries").every_steps(dt)`` steps, with the registered measurements'
    columns (:func:`hopperflow.measure.registry.lammps_measurements`) after the built-in ones.
    With ``output.snapshot_interval``, the snapshot reporter
    (``reporter(s, "snapshots").every_steps(dt)`` steps) is two dumps in ``snapshots/``:
    ``fill.<step>.dump`` during the fill (steps since its start) and ``particles.<step>.dump``
    from the opening (steps since the opening, on the fill's grid); the engine turns them into
    the native run directory's series (snapshots.py). Without it the deck has no dump.

    Every ``run`` goes in chunks of :func:`chunk_steps` on a fixed grid (``chunk_<phase>.in``):
    after the chunk in which the engine created the stop file (SIGINT/SIGTERM, issue 21),
    LAMMPS writes the checkpoint (restart file and the deck's state) and quits. ``resume`` (:func:`read_checkpoint_state` of
    that checkpoint) writes the deck that goes on from it instead, ``in.resume`` (or, for the
    driven fill's phase "fill", ``setup.in`` with the rest as for a fresh run): ``read_restart``
    in place of the box and the bed, the fill or the discharge entered at the segment that was
    stopped with the deck's variables restored, the time series and dumps appended to.
    """
    if fill not in ("scheduled", "driven"):
        raise ValueError(f"fill = {fill!r}: expected 'scheduled' or 'driven'")
    phase = None if resume is None else str(resume["phase"])
    in_fill = phase in (None, "fill")  # the deck holds the fill (a fresh run, or resumed inside it)
    s = deck_setup(s)  # ``s``: a resolved Setup or a scenario; time step, constants and Fill from particles.*
    if protocol is None:  # the resolved protocol (a run from a bed: a Fill of zero duration)
        p_ = s.protocol
        protocol = (p_.fill, p_.release, p_.discharge) if bed is None else phases(s, from_bed=True)
    fill_ph, _, discharge = protocol
    extra = _extra_measurements()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for old in list(out.glob("wave_*.data")) + list(out.glob("wave_*.in")):
        old.unlink()
    ranks = s.engine.ranks if ranks is None else ranks
    h, p = s.hopper, s.protocol
    dt = s.dt
    dmax = s.particles.max_diameter
    law = law_commands(s)
    box = s.box
    sample = s.protocol.reporter("timeseries").every_steps(dt)
    fill_steps = 0 if bed is not None else max(0, int(round(fill_ph.duration / dt)))  # a bed: no fill
    cap_steps = 0 if bed is not None else max(fill_steps, int(round(fill_ph.cap / dt)))
    run_steps = max(1, int(round(discharge.run_time / dt)))
    snap = s.protocol.reporter("snapshots")
    snap_steps = snap.every_steps(dt) if snap.interval is not None else None
    monodisperse = not s.particles.polydisperse
    L: list[str] = []
    add = L.append
    add(f"# hopperflow LAMMPS deck for scenario '{s.name}' (law {s.contact.law}); SI units")
    add("units si")
    add("atom_style sphere")
    add("atom_modify map array")
    if resume is None:
        add("boundary f f f")  # in the restart file otherwise
    add("newton off")
    add("comm_modify vel yes")
    L += _processors(ranks)
    if bed is not None:
        b = bed_for_lammps(bed, s)
        write_lammps_data(out / DATA, b, box, title=f"hopperflow bed for {s.name}")
        add(f"read_data {DATA}" if resume is None else f"read_restart {CHECKPOINT_RESTART}")
        requested = len(b)
    elif resume is not None:
        add(f"read_restart {CHECKPOINT_RESTART}")
        requested = s.particles.count
    else:
        add(
            f"region box block {_g(box[0, 0])} {_g(box[0, 1])} {_g(box[1, 0])} {_g(box[1, 1])} "
            f"{_g(box[2, 0])} {_g(box[2, 1])} units box"
        )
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
    # with output.fields the walls keep their per-atom contacts (force, contact point) for the dump
    # of the bed at the opening (engines/lammps/fields.py)
    wall_contacts = " contacts" if s.output.fields else ""
    add(f"fix walls all wall/gran/region {law.wall_args} region hopper{wall_contacts}")
    if in_fill:  # removed at the opening
        add(f"fix cap all wall/gran {law.wall_args} zplane {_g(h.z_exit)} NULL{wall_contacts}")
    # measurements
    add(f"region above block INF INF INF INF {_g(h.z_exit)} INF units box")
    add("compute ket all ke")
    add("compute ker all erotate/sphere")
    add("variable ke equal c_ket+c_ker")
    add("variable ztr atom z+radius")
    add("compute ztop all reduce max v_ztr")  # top of the bed (insertion); current via thermo
    add("variable dsp atom 2.0*radius")
    add("compute dmean all reduce ave v_dsp")  # mean diameter (settle threshold); current via thermo
    if monodisperse:
        add("compute pdist all pair/local dist")
        add("compute dmin all reduce min c_pdist inputs local")
        add(f"variable ovl equal (1.0-c_dmin/{_g(s.particles.diameter)})*(c_dmin<{_g(s.particles.diameter)})")
    else:
        add("variable ovl equal 0.0")  # not measured for polydisperse beds (see docs/lammps.md)
    add("variable nin equal count(all,above)")
    add("variable nall equal atoms")
    L += _measurement_lines(extra)
    add(f"thermo {sample}")
    add("thermo_style custom step time atoms v_nin c_ket c_ker c_ztop c_dmean")
    add("thermo_modify lost ignore norm no flush yes")
    # SIGINT/SIGTERM: the engine creates the stop file, looked for after every chunk (chunk_*.in);
    # a progress row after every chunk, between two samples (hopperflow status)
    chunk = chunk_steps(s)
    add(f"variable hfstop equal is_file({STOP_FILE})")
    add("variable hfs equal step")
    add("variable hft equal time")
    prog = f'fix hfprog all print {chunk} "${{hfs}} ${{hft}} ${{nall}} ${{nin}}" file FILE screen no'
    add(prog.replace("FILE", PROGRESS_FILE if in_fill else PROGRESS_DISCHARGE))
    every_bal = max(100, 10 * sample)
    L += _balance(ranks, every_bal) if bed is not None else []
    planned = 0
    if bed is None and in_fill:
        add("# ---- fill: hopperflow's insertion waves (read_data wave_k.data add append), settle with the cap closed")
        L += _fill_prelude(s, dt, fill_steps, sample, ranks, every_bal, extra)
        if snap_steps is not None:
            L += _fill_snapshots(snap_steps)
        if fill == "scheduled":
            lines, planned = _scheduled_fill(s, out, dt, fill_steps, sample, cap_steps, fill_ph, resume)
            L += lines
            _checkpoint_file(out, "fill", ["wk", "tlast", "noroom", "hftgt"])
            _chunk_file(out, "fill", chunk, " post no")
        else:  # the driven fill (engine.py): its state is Python's
            _checkpoint_file(out, "fill", ["hftgt"], name="drivenfill")
            _chunk_file(out, "drivenfill", chunk, " post no")
    D: list[str] = []
    dadd = D.append
    if phase == "discharge":  # resumed inside the discharge: the opening is behind it
        if snap_steps is not None and bed is None:
            dadd(f"variable snapoff equal {int(resume['snapoff'])}")  # type: ignore[index]
        _opening = False
    else:
        _opening = True
    if _opening:
        if bed is None:
            dadd("unfix fts")
            if s.output.fields:
                from .fields import fill_undump_commands

                D += fill_undump_commands()
        dadd("# ---- the settled bed at the opening")
        dadd(
            "write_dump all custom bed.dump id type x y z vx vy vz omegax omegay omegaz diameter mass "
            "modify sort id format float %.12g"
        )
        dadd('print "particles_inserted $(atoms) fill_end_time $(time:%.12g)" file inserted.txt screen no')
        if s.output.fields:  # the bed's contacts for the fields (engines/lammps/fields.py)
            from .fields import contact_dump_commands

            D += contact_dump_commands()
        dadd("# ---- release: remove the cap, restart the clock")
        dadd("unfix cap")
        if snap_steps is not None and bed is None:  # the fill's dump ends; the discharge's keeps its grid
            dadd("undump snapf")
            dadd("variable snapoff equal $(step)")
        dadd("reset_timestep 0 time 0.0")
        dadd("unfix hfprog")
        dadd(prog.replace("FILE", PROGRESS_DISCHARGE))
    if snap_steps is not None:
        D += _discharge_snapshots(snap_steps, after_fill=bed is None)
    if s.output.fields:  # the discharge's rows and field samples (engines/lammps/fields.py)
        from .fields import discharge_dump_commands, sample_period

        D += discharge_dump_commands(s, sample, sample_period(s, sample, dt, run_steps))
    dadd(f"variable m0 equal {resume['m0']:.17g}" if phase == "discharge" else "variable m0 equal $(mass(all):%.17g)")  # type: ignore[index]
    dadd("variable md equal v_m0-mass(all,above)")
    row, title = _print_row("t", _BUILTIN_VARS, extra)
    dadd(f'fix ts all print {sample} "{row}" file timeseries.txt screen no title "{title}"')
    dadd("variable t equal time")
    # the health check (not a stop rule: a hard error)
    dadd(f"fix overlap all halt {sample} v_ovl > {_g(p.max_overlap_ratio)} error hard message yes")
    dadd('print "run_time" file stop_reason.txt screen no')
    # the discharge: run_time in segments, with the Discharge phase's stop rules
    D += _discharge_loop(discharge, dt, sample, resume if phase == "discharge" else None)
    dadd(
        "write_dump all custom final.dump id type x y z vx vy vz omegax omegay omegaz diameter mass "
        "modify sort id format float %.12g"
    )
    dadd('print "simulated_time $(time:%.12g) steps $(step)" file final.txt screen no')
    dvars = ["seg", "mlast", "m0", "hftgt"] + (["snapoff"] if snap_steps is not None and bed is None else [])
    _checkpoint_file(out, "discharge", dvars)
    empty = any(r.reason == "empty" for r in discharge.stop_rules)  # its fix halt ends the segment
    _chunk_file(out, "discharge", chunk, "", "${nin} >= 0.5" if empty else "")
    if resume is not None:
        L, D = _resumed(L), _resumed(D)
    dtext = "\n".join(D) + "\n"
    if resume is not None and (phase == "discharge" or fill == "scheduled" or bed is not None):
        path = out / RESUME_DECK
        path.write_text("\n".join(L) + "\n" + dtext)
    elif bed is None and fill == "driven":
        (out / SETUP).write_text("\n".join(L) + "\n")
        (out / DISCHARGE).write_text(dtext)
        path = out / SETUP
    else:
        path = out / DECK
        path.write_text("\n".join(L) + "\n" + dtext)
    return DeckInfo(
        path,
        dt,
        sample,
        fill_steps,
        run_steps,
        bed is not None,
        requested,
        fill,
        planned if fill == "scheduled" else None,
        cap_steps,
        snap_steps,
    )


def batch_script(s: SetupOrScenario, deck: Path, ranks: int) -> str:
    """A Slurm batch script example for a cluster's own LAMMPS (``srun lmp -in in.hopper``)."""
    nodes = max(1, math.ceil(ranks / 64))
    return f"""#!/bin/bash
# hopperflow: run scenario '{s.name}' with a site LAMMPS build (needs the GRANULAR package).
# Submit from this directory (in.hopper reads the wave_*.data / wave_*.in / bed.data files beside
# it): sbatch run_lammps.slurm ; then read the results back in Python:
#   from hopperflow.engines.lammps import read_run_dir; out = read_run_dir(scenario, ".")
#SBATCH --job-name=hopperflow-{s.name}
#SBATCH --nodes={nodes}
#SBATCH --ntasks={ranks}
#SBATCH --time=24:00:00
module load lammps   # or: spack load lammps+granular, or the path to your lmp
srun lmp -in {deck.name} -log log.lammps
"""
