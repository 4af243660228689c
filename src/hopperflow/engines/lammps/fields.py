"""The LAMMPS engine's share of the fields (docs/fields.md): at the opening the deck dumps what the
computation needs, and hopperflow computes the static bed's fields from it with the same code
as for the native engine (:meth:`hopperflow.measure.fields_run.FieldRecorder.fill_end_from`).

What the deck writes at the opening (``output.fields = true``; one ``run 0``, which evaluates
the forces of the current state without advancing anything — LAMMPS does not update the
tangential histories during a setup):

- ``bed_contacts.dump`` (``dump local``): per particle pair, the atom ids (``compute
  property/local patom1 patom2``) and the force on the first from the second, ``compute
  pair/local fx fy fz p1 p2 p3``: the granular pair styles' ``single()`` gives the normal force
  as ``fx fy fz`` and the tangential one as ``p1 p2 p3`` (LAMMPS's pair_granular / pair_gran
  docs); the contact force is their sum;
- ``bed_walls.dump``: per atom, the ``contacts`` arrays of the region wall (``fix walls``) and
  of the bottom cap (``fix cap``): in contact (1/0), force on the particle (3), contact point
  (3), radius; then the atom's total force ``fx fy fz``.

What the deck writes in the fill and the discharge (every time-series row, i.e. every
``sample_steps`` steps; one multi-frame file each; the fill's from its first step until just
before the opening, the discharge's from the opening, step 0 included), :func:`_row_commands`:

- ``fill_rows.txt``, ``discharge_rows.txt`` (``fix print``, :data:`ROW_COLUMNS`): the step,
  Σ fz over all atoms (``compute reduce sum fz``, N), ``mass(all)`` (kg), the mean diameter
  (m) and the atom count;
- ``fill_atoms.dump``, ``discharge_atoms.dump`` (``dump custom``: ``id x y z vx vy vz radius
  mass``; the discharge's with the region's ``contacts`` array and ``fx fy fz``) and
  ``fill_contacts.dump``, ``discharge_contacts.dump`` (``dump local``: the per-pair columns of
  ``bed_contacts.dump``) of the atoms of one dynamic group: those within :data:`SLAB` largest
  diameters of the outlet plane z = −cone_height, and — in the discharge, at the rows where
  the recorder takes a field sample (rows 1, 1 + m, …; :func:`sample_period`) — every atom.

:func:`run_fields` replays these frames through the native engine's recorder
(:class:`hopperflow.measure.fields_run.FieldRecorder`): every row's ``wall_force_z_N`` is
−(Σ fz + g Σ m), the walls' share of LAMMPS's total forces (the pairs cancel), and its
``p_outlet_Pa`` is :func:`hopperflow.measure.fields_run.outlet_pressure` of the slab's atoms
and pairs (every pair across the plane and every sphere within d/2 of it is in the slab) with
the mean diameter of the rows file; every full discharge frame after the opening is offered to
``sample`` (which takes a field sample every ``fields_interval`` inside a window, as for the
native engine), and ``finish`` writes the windows, ``orifice_samples.npz`` and the flow
pattern; the runner then writes ``orifice.csv`` and the summary's ``orifice`` from them as for
any engine.

The region's ``contacts`` array holds one contact per atom (the surface LAMMPS computed last):
a sphere touching two of the region's surfaces (the cone and the pipe at their junction) loses
one. :func:`_second_contacts` restores it from the atom's total force (the force identity
F = Σ pairs + Σ walls − m g ẑ, exact to round-off for every other atom); its contact point is
the nearest point of the other overlapped Segment.

Limits: the forces of a frame are those of the step's force computation (pair/local
re-evaluates the pairs with the end-of-step velocities, the walls' ``contacts`` array keeps the
mid-step one); as the native engine's samples they differ from the last step's by the damping
term's change over half a step, and so does a restored second contact (the per-row wall force,
from the total forces, has no such term). The dumps cost about (20 × atoms + 8 × contacts)
numbers per field sample and the same for the slab's atoms and contacts per row, on disk, read
back after the run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

CONTACTS = "bed_contacts.dump"
WALLS = "bed_walls.dump"
DISCHARGE_CONTACTS = "discharge_contacts.dump"
DISCHARGE_ATOMS = "discharge_atoms.dump"
DISCHARGE_ROWS = "discharge_rows.txt"
FILL_CONTACTS = "fill_contacts.dump"
FILL_ATOMS = "fill_atoms.dump"
FILL_ROWS = "fill_rows.txt"
DUMPS = (
    CONTACTS,
    WALLS,
    DISCHARGE_CONTACTS,
    DISCHARGE_ATOMS,
    DISCHARGE_ROWS,
    FILL_CONTACTS,
    FILL_ATOMS,
    FILL_ROWS,
)  # removed before a run (engine.py)
SLAB = 1.5  # half-height of the outlet plane's slab, in largest diameters (a touching pair spans ≤ 1)
ROW_COLUMNS = "step fz_sum_N mass_kg mean_diameter_m atoms"  # the rows files (fix print), in order


def _pair_columns(pl: str, pp: str) -> str:
    return f"c_{pp}[1] c_{pp}[2] c_{pl}[1] c_{pl}[2] c_{pl}[3] c_{pl}[4] c_{pl}[5] c_{pl}[6]"


def contact_dump_commands() -> list[str]:
    walls = " ".join(f"f_walls[{k}]" for k in range(1, 9))
    cap = " ".join(f"f_cap[{k}]" for k in range(1, 9))
    return [
        "# ---- the bed's contacts for the fields (hopperflow.engines.lammps.fields)",
        "compute hf_pl all pair/local fx fy fz p1 p2 p3",
        "compute hf_pp all property/local patom1 patom2",
        f"dump hf_c all local 1 {CONTACTS} {_pair_columns('hf_pl', 'hf_pp')}",
        f"dump hf_w all custom 1 {WALLS} id {walls} {cap} fx fy fz",
        "dump_modify hf_w sort id format float %.12g",
        "dump_modify hf_c format float %.12g",
        "run 0 post no",
        "undump hf_c",
        "undump hf_w",
        "uncompute hf_pl",
        "uncompute hf_pp",
    ]


def sample_period(s, every: int, dt: float, run_steps: int) -> int:
    """Rows (of ``every`` steps) between two discharge field samples: the discharge rows at which
    :meth:`hopperflow.measure.fields_run.FieldRecorder.sample` takes one (a sample when
    t + sample_interval/2 ≥ the last sample's t + ``fields_interval``; the first at the first row
    after the opening's, t = k·every·dt as :func:`_replay` computes it), found by running that
    rule over the rows of ``run_steps`` steps. They are rows 1, 1 + m, 1 + 2m, …; returns m (1
    when they are not evenly spaced, or the run has one row: every row is a full frame)."""
    from ...measure.fields_run import field_settings

    interval = field_settings(s, getattr(s.particles, "number_mean_diameter", None))["interval"]
    si = s.output.sample_interval
    nxt, due = 0.0, []
    for k in range(1, run_steps // every + 1):
        t = 0.0 + (k * every) * dt
        if t + 0.5 * si < nxt:
            continue
        nxt = t + interval
        due.append(k)
    if len(due) < 2:
        return max(1, run_steps // every + 1)
    m = due[1] - due[0]
    return m if due == list(range(1, due[-1] + 1, m)) else 1


def _row_commands(s, tag: str, every: int, atoms: str, contacts: str, rows: str, columns: str, full=None) -> list[str]:
    """Every ``every`` steps: the outlet plane's slab (|z − z_o| ≤ :data:`SLAB` d_max, z_o =
    −cone_height) — its atoms (``atoms``: ``columns``) and their pair contacts (``contacts``) —
    and one row of ``rows`` (:data:`ROW_COLUMNS`: Σ fz over all atoms, N; mass(all), kg; the
    mean diameter, m). ``full`` = (P, R): at the steps with step % P = R every atom and every
    contact instead (the discharge's field samples). The atoms are a dynamic group, set at the
    step's post-integrate, when the positions are already those the dumps write."""
    z_o = -s.hopper.cone_height
    h = SLAB * s.particles.max_diameter
    sel = f"abs(z-({z_o:.12g}))<={h:.12g}"
    if full is not None:
        sel = f"((step%{full[0]})=={full[1]})||({sel})"
    g, pl, pp = f"hf_{tag}g", f"hf_{tag}l", f"hf_{tag}p"
    return [
        f'variable hf_{tag}sel atom "{sel}"',
        f"group {g} dynamic all var hf_{tag}sel every {every}",
        f"compute {pl} {g} pair/local fx fy fz p1 p2 p3",
        f"compute {pp} {g} property/local patom1 patom2",
        f"dump hf_{tag}c all local {every} {contacts} {_pair_columns(pl, pp)}",
        f"dump_modify hf_{tag}c format float %.12g",
        f"dump hf_{tag}a all custom {every} {atoms} {columns}",
        f"dump_modify hf_{tag}a sort id format float %.12g thresh v_hf_{tag}sel == 1",
        f"compute hf_{tag}fz all reduce sum fz",
        f"variable hf_{tag}fzs equal c_hf_{tag}fz",
        f'fix hf_{tag}r all print {every} "$(step) $(v_hf_{tag}fzs:%.17g) $(mass(all):%.17g) $(c_dmean:%.17g) $(atoms)" '
        f'file {rows} screen no title "# {ROW_COLUMNS}"',
    ]


def discharge_dump_commands(s, every: int, period: int) -> list[str]:
    """The discharge's dumps (module docstring), every ``every`` steps from the opening; after
    ``reset_timestep 0`` and ``unfix cap``. ``period``: :func:`sample_period` (full frames at
    rows 1, 1 + period, …)."""
    walls = " ".join(f"f_walls[{k}]" for k in range(1, 9))
    cols = f"id x y z vx vy vz radius mass {walls} fx fy fz"
    return [
        f"# ---- the discharge's state for the fields every {every} steps, all of it every {period} rows (hopperflow.engines.lammps.fields)",
        *_row_commands(
            s,
            "d",
            every,
            DISCHARGE_ATOMS,
            DISCHARGE_CONTACTS,
            DISCHARGE_ROWS,
            cols,
            (period * every, every % (period * every)),
        ),
    ]


def fill_dump_commands(s, every: int) -> list[str]:
    """The fill's rows and outlet slab (:func:`_row_commands`), every ``every`` steps from the
    fill's start; :func:`fill_undump_commands` ends them before the cap is removed."""
    return [
        f"# ---- the fill's state for the time-series columns every {every} steps (hopperflow.engines.lammps.fields)",
        *_row_commands(s, "f", every, FILL_ATOMS, FILL_CONTACTS, FILL_ROWS, "id x y z vx vy vz radius mass"),
    ]


def fill_undump_commands() -> list[str]:
    return [
        "undump hf_fc",
        "undump hf_fa",
        "unfix hf_fr",
        "uncompute hf_fl",
        "uncompute hf_fp",
        "uncompute hf_ffz",
        "group hf_fg delete",
    ]


def _table(path: Path) -> tuple[list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith(("ITEM: ENTRIES", "ITEM: ATOMS")))
    cols = lines[k].split()[2:]
    rows = [ln.split() for ln in lines[k + 1 :] if ln.strip() and not ln.startswith("ITEM")]
    return cols, np.array(rows, float).reshape(-1, len(cols))


def _element_of(model, c: np.ndarray) -> np.ndarray:
    """The row of the wall model's Segment nearest to each contact point (m)."""
    from ...model.walls import Segment

    r = np.hypot(c[:, 0], c[:, 1])
    z = c[:, 2]
    best = np.full(len(c), np.inf)
    idx = np.zeros(len(c), np.int64)
    for k, e in enumerate(model.elements):
        if not isinstance(e, Segment):
            continue
        dr, dz = e.r1 - e.r0, e.z1 - e.z0
        L2 = dr * dr + dz * dz
        u = np.clip(((r - e.r0) * dr + (z - e.z0) * dz) / L2, 0.0, 1.0)
        d = np.hypot(r - e.r0 - u * dr, z - e.z0 - u * dz)
        better = d < best
        best = np.where(better, d, best)
        idx = np.where(better, k, idx)
    return idx


def _segment_overlaps(model, r: np.ndarray, z: np.ndarray, rad: np.ndarray):
    """For the wall model's Segments (their element rows ``seg``, S of them): the distance
    (n, S) of each sphere's centre (r, z) (m) to each, the nearest point (n, S, 2) (m), and
    whether the sphere (radius ``rad``, m) overlaps it."""
    from ...model.walls import Segment

    seg = [k for k, e in enumerate(model.elements) if isinstance(e, Segment)]
    d = np.full((len(r), len(seg)), np.inf)
    near = np.zeros((len(r), len(seg), 2))
    for q, k in enumerate(seg):
        e = model.elements[k]
        dr, dz = e.r1 - e.r0, e.z1 - e.z0
        u = np.clip(((r - e.r0) * dr + (z - e.z0) * dz) / (dr * dr + dz * dz), 0.0, 1.0)
        near[:, q, 0], near[:, q, 1] = e.r0 + u * dr, e.z0 + u * dz
        d[:, q] = np.hypot(r - near[:, q, 0], z - near[:, q, 1])
    return np.array(seg, np.int64), d, near, d < rad[:, None]


def _second_contacts(model, x, radii, masses, total, i, j, f, wi, we, wf, region):
    """The contacts LAMMPS's region wall does not report. Its ``contacts`` array holds one
    contact per atom (the region surface computed last), so a sphere touching two of the
    region's surfaces (at a junction of the profile) loses one. The lost one's force is what the
    atom's total force ``total`` (N; LAMMPS's ``fx fy fz``: pairs, walls and gravity) leaves
    after the pairs, the reported wall contacts and the weight,
    F_lost = F − Σ_j f_ij − Σ F_reported + m g ẑ; it goes to the other Segment the sphere
    overlaps, at that Segment's point nearest to the centre (on the sphere's azimuth). Only
    spheres that overlap two or more Segments and have one region contact reported
    (``region``: which reported contacts are the region's; the cap's fix is separate).
    Returns (rows, elements, forces N, contact points m)."""
    from ...model.materials import GRAVITY

    r = np.hypot(x[:, 0], x[:, 1])
    seg, d, near, over = _segment_overlaps(model, r, x[:, 2], radii)
    n_reg = np.bincount(wi[region], minlength=len(x))
    cand = np.flatnonzero((over.sum(axis=1) >= 2) & (n_reg == 1))
    rows, elems, forces, points = [], [], [], []
    if len(cand):
        lost = np.asarray(total, float).copy()
        np.add.at(lost, i, -f)
        np.add.at(lost, j, f)
        np.add.at(lost, wi, -wf)
        lost[:, 2] += masses * GRAVITY
        reg_e = np.full(len(x), -1, np.int64)
        reg_e[wi[region]] = we[region]
        for a in cand:
            other = np.flatnonzero(over[a] & (seg != reg_e[a]))
            if len(other) == 0:
                continue
            q = other[np.argmin(d[a, other])]
            er = x[a, :2] / r[a] if r[a] > 0 else np.array([1.0, 0.0])
            rows.append(a)
            elems.append(seg[q])
            forces.append(lost[a])
            points.append([near[a, q, 0] * er[0], near[a, q, 0] * er[1], near[a, q, 1]])
    return (
        np.array(rows, np.int64),
        np.array(elems, np.int64),
        np.array(forces, float).reshape(-1, 3),
        np.array(points, float).reshape(-1, 3),
    )


def _rows_of(ids, query):
    """The rows of ``ids`` (atom ids, as floats from a dump; unique) that hold each id of
    ``query``, and whether it is there at all (a row of 0 where not)."""
    key = np.asarray(ids).astype(np.int64)
    q = np.asarray(query).astype(np.int64)
    order = np.argsort(key, kind="stable")
    srt = key[order]
    pos = np.minimum(np.searchsorted(srt, q), max(len(srt) - 1, 0))
    found = (srt[pos] == q) if len(srt) else np.zeros(len(q), bool)
    return (order[pos] if len(srt) else np.zeros(len(q), np.int64)), found


def _pairs(ids, pc: np.ndarray):
    """A frame's pair rows ``pc`` (id1, id2, fx fy fz, p1 p2 p3) → the rows of ``ids`` of the
    two atoms and the force on the first from the second (N), each pair once; pairs with an atom
    not in ``ids`` are left out."""
    if len(pc):
        a, ok_a = _rows_of(ids, pc[:, 0])
        b, ok_b = _rows_of(ids, pc[:, 1])
        ok = ok_a & ok_b
    else:
        a = b = np.zeros(0, np.int64)
        ok = np.zeros(0, bool)
    pc = pc[ok]
    i, j = a[ok].astype(np.int64), b[ok].astype(np.int64)
    # the granular pair styles' single(): fx fy fz is the normal force, p1 p2 p3 the tangential
    # one (both on the first atom from the second)
    f = pc[:, 2:5].reshape(-1, 3) + (pc[:, 5:8].reshape(-1, 3) if pc.shape[1] >= 8 else 0.0)
    # each pair once (several ranks with newton off can dump a pair twice)
    key = np.minimum(i, j) * (len(ids) + 1) + np.maximum(i, j)
    _, first = np.unique(key, return_index=True)
    return i[first], j[first], f[first]


def _sample_from(ids, positions, model, pc: np.ndarray, wa: np.ndarray, fixes, *, radii=None, masses=None):
    """A ContactSample from a frame's pair rows ``pc`` (id1, id2, fx, fy, fz) and per-atom rows
    ``wa`` (id first); ``fixes``: (column of the fix's contact flag in ``wa``, is the cap). Pairs
    or atoms whose id is not in ``ids`` (gone between the two dumps) are left out. With
    ``radii``, ``masses`` (m, kg; rows of ``ids``) and ``wa`` holding the total force (the
    columns after the last fix's, fx fy fz), the contacts the region's array does not hold are
    added (:func:`_second_contacts`)."""
    from ...measure.contacts import ContactSample

    i, j, f = _pairs(ids, pc)
    wrow, found = _rows_of(ids, wa[:, 0]) if len(wa) else (np.zeros(0, np.int64), np.zeros(0, bool))
    wa, wrow = (wa[found], wrow[found]) if len(wa) else (wa, wrow)
    cap = model.pack().cap_index
    wi, we, wf, wc, reg = [], [], [], [], []
    for off, is_cap in fixes:
        on = wa[:, off] > 0.5
        wi.append(wrow[on])
        wf.append(wa[on, off + 1 : off + 4])
        wc.append(wa[on, off + 4 : off + 7])
        we.append(np.full(int(on.sum()), cap, np.int64) if is_cap else _element_of(model, wa[on, off + 4 : off + 7]))
        reg.append(np.full(int(on.sum()), not is_cap))
    wi_a = np.concatenate(wi)
    we_a = np.concatenate(we)
    wf_a = np.concatenate(wf).reshape(-1, 3)
    wc_a = np.concatenate(wc).reshape(-1, 3)
    fcol = max(off for off, _ in fixes) + 8
    if radii is not None and masses is not None and wa.shape[1] >= fcol + 3 and len(positions):
        total = np.zeros((len(ids), 3))
        total[wrow] = wa[:, fcol : fcol + 3]
        si, se, sf, sc = _second_contacts(
            model, positions, radii, masses, total, i, j, f, wi_a, we_a, wf_a, np.concatenate(reg)
        )
        wi_a, we_a = np.concatenate([wi_a, si]), np.concatenate([we_a, se])
        wf_a, wc_a = np.concatenate([wf_a, sf]), np.concatenate([wc_a, sc])
    b = positions[wi_a] - wc_a
    n = b / np.maximum(np.linalg.norm(b, axis=1, keepdims=True), 1e-300)
    return ContactSample(i, j, f, positions[i] - positions[j], wi_a, we_a, wf_a, wc_a, b, n, model.names)


def read_contacts(wd: Path, ids: np.ndarray, positions: np.ndarray, model, radii=None, masses=None):
    """A :class:`~hopperflow.measure.contacts.ContactSample` from the dumps in ``wd``, its rows
    indexing the bed's rows (atom ``ids`` in bed order); wall contacts get the element row of
    ``model`` they lie on (the cap: its Disc). With ``radii`` and ``masses`` (m, kg) the
    region's lost second contacts are added (:func:`_second_contacts`)."""
    _, pc = _table(wd / CONTACTS)
    _, wa = _table(wd / WALLS)
    return _sample_from(ids, positions, model, pc, wa, ((1, False), (9, True)), radii=radii, masses=masses)


def frames(path: Path):
    """The frames of a multi-frame LAMMPS text dump (``dump custom`` or ``dump local``):
    yields (step, column names, rows (n × columns) array)."""
    with open(path) as fh:
        step, n, cols = None, 0, None
        for line in fh:
            if not line.startswith("ITEM:"):
                continue
            head = line[5:].strip()
            if head == "TIMESTEP":
                step = int(next(fh))
            elif head.startswith("NUMBER OF"):
                n = int(next(fh))
            elif head.startswith("BOX BOUNDS"):
                for _ in range(3):
                    next(fh)
            elif head.startswith(("ATOMS", "ENTRIES")):
                cols = head.split()[1:]
                body = [next(fh) for _ in range(n)]
                a = np.loadtxt(body, ndmin=2) if n else np.zeros((0, len(cols)))
                yield step, cols, a.reshape(-1, len(cols))


class _State:
    """One frame as the recorder reads a simulation (``time``, ``x``, ``v``, ``rad``, ``mass``,
    ``alive``, ``wallset.cap_index`` / ``names``, ``wall_model``): the atoms LAMMPS still has."""

    def __init__(self, time: float, x, v, rad, mass, model):
        from types import SimpleNamespace

        self.time = time
        self.x, self.v, self.rad, self.mass = x, v, rad, mass
        self.alive = np.ones(len(x), np.uint8)
        self.wall_model = model
        self.wallset = SimpleNamespace(cap_index=model.pack().cap_index, names=list(model.names))


def _paired(wd: Path, atoms_file: str, contacts_file: str):
    """(step, atom columns, atom rows, pair rows) of a pair of dumps, the two files' frames
    matched by step (a step only one of them holds is skipped)."""
    atoms = frames(wd / atoms_file)
    pairs = frames(wd / contacts_file)
    pa = next(pairs, None)
    for step, cols, a in atoms:
        while pa is not None and pa[0] < step:
            pa = next(pairs, None)
        if pa is not None and pa[0] == step:
            yield step, cols, a, pa[2]


def _row_sums(path: Path) -> dict[int, np.ndarray]:
    """A rows file (:data:`ROW_COLUMNS`) → {step: (Σ fz N, mass kg, mean diameter m, atoms)}. A step
    printed twice (``fix print`` prints again at the next run's setup, after its force
    evaluation) keeps its first row: the dumps wrote that step once, at its end."""
    out: dict[int, np.ndarray] = {}
    if path.exists():
        import warnings

        with warnings.catch_warnings():  # a file with its title only (no row yet): no rows
            warnings.simplefilter("ignore", UserWarning)
            a = np.loadtxt(path, comments="#", ndmin=2)
        for r in a.reshape(-1, 5):
            out.setdefault(int(round(r[0])), r[1:5])
    return out


def _replay(rec, wd: Path, files: tuple[str, str, str], model, dt: float, rows, t0: float, sample: bool):
    """Every frame of the dumps ``files`` (atoms, contacts, rows) through the recorder: the
    time-series columns of the rows ``rows`` (their times s; the frame of step k is at
    t0 + k dt) → {column: array, NaN for a row without a frame}; with ``sample`` the full frames
    after step 0 (all the atoms LAMMPS has, the rows file's count) are offered to ``rec.sample``,
    which takes a sample when one is due (the discharge; one due at a row with only the outlet
    slab is an error: :func:`sample_period` and the recorder disagree). Returns (columns, the
    last frame's state).

    The columns: ``wall_force_z_N`` = −(Σ_atoms F_z + g Σ m), the walls' share of LAMMPS's
    total forces (pairs cancel: F = Σ pairs + Σ walls − m g ẑ per atom), every wall contact
    included (the region's lost second ones too); ``p_outlet_Pa`` from the frame's atoms and
    pairs near the outlet plane
    (:func:`hopperflow.measure.fields_run.outlet_pressure`, the mean diameter of all atoms from
    the rows file)."""
    from types import SimpleNamespace

    from ...measure.fields_run import FIELD_COLUMNS, outlet_pressure
    from ...model.materials import GRAVITY

    t_rows = np.asarray(rows, dtype=np.float64) if rows is not None else np.zeros(0)
    row_step = np.rint((t_rows - t0) / dt).astype(np.int64)
    out = {k: np.full(len(t_rows), np.nan) for k in FIELD_COLUMNS}
    sums = _row_sums(wd / files[2])
    h = rec.s.hopper
    si = rec.s.output.sample_interval
    last = _State(t0, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0), model)
    for step, cols, a, pc in _paired(wd, files[0], files[1]):
        k = {name: i for i, name in enumerate(cols)}
        x = a[:, [k["x"], k["y"], k["z"]]]
        v = a[:, [k["vx"], k["vy"], k["vz"]]]
        st = _State(t0 + step * dt, x, v, a[:, k["radius"]].copy(), a[:, k["mass"]].copy(), model)
        hit = row_step == step
        if hit.any() and step in sums:
            fz, m_all, dbar, _ = sums[step]
            i, j, f = _pairs(a[:, k["id"]], pc)
            c = SimpleNamespace(pair_i=i, pair_j=j, pair_f=f)
            out["wall_force_z_N"][hit] = -(fz + GRAVITY * m_all)
            out["p_outlet_Pa"][hit] = outlet_pressure(st, c, -h.cone_height, h.outlet_radius, mean_diameter=dbar)
        if sample and step > 0:  # as the native driver: field samples after the opening's row
            if step in sums and len(a) == int(round(sums[step][3])):  # a full frame
                fixes = [(k[f"f_{fix}[1]"], fix == "cap") for fix in ("walls", "cap") if f"f_{fix}[1]" in k]

                def contacts(a=a, pc=pc, x=x, st=st, fixes=fixes, k=k):
                    return _sample_from(a[:, k["id"]], x, model, pc, a, fixes, radii=st.rad, masses=st.mass)

                rec.sample(st, contacts)
            elif st.time + 0.5 * si >= rec.next_t:
                raise RuntimeError(
                    f"{wd / files[0]}: the recorder takes a field sample at step {step}, where the dump "
                    "holds only the outlet slab (fields.sample_period and FieldRecorder.sample disagree)"
                )
        last = st
    return out, last


def run_fields(
    scenario,
    wd: Path,
    out_dir: Path | None,
    timeseries: dict | None = None,
    dt: float | None = None,
    fill_timeseries: dict | None = None,
    fill_time: float = 0.0,
) -> dict:
    """The fields of a finished LAMMPS run directory ``wd`` from its dumps, with the native
    engine's recorder, writing into ``out_dir``: the static bed (``fields/fill_end.*``,
    ``wall_stress_fill_end.csv``; info ``static_force_balance``, ``janssen``) when its dumps are
    there; the discharge (``fields/discharge_*``, their wall stress, ``orifice_samples.npz``;
    info ``flow_pattern``, ``fields_windows``) when the discharge dumps are there, and then the
    ``timeseries`` dict (its ``time_s``, s) gains the columns ``wall_force_z_N`` (N) and
    ``p_outlet_Pa`` (Pa), one value per row from the frame of the row's step (``time_s / dt``;
    NaN for a row without one); so does ``fill_timeseries`` from the fill's dumps (its rows'
    times: ``fill_time`` s before the LAMMPS clock, which starts with the fill). Returns the info
    ({} without dumps). ``scenario``: the resolved Setup (or a scenario, resolved here); the walls
    are its vessel's, as the deck's."""
    from ...io.particles import read_lammps_dump
    from ...measure.fields_run import FieldRecorder
    from .resolved import deck_setup

    scenario = deck_setup(scenario)
    model = scenario.walls
    rec = FieldRecorder(scenario, out_dir)
    done = False
    if (wd / CONTACTS).exists() and (wd / WALLS).exists() and (wd / "bed.dump").exists():
        bed = read_lammps_dump(wd / "bed.dump")
        p = bed.particles
        c = read_contacts(wd, np.asarray(bed.ids), p.positions, model, 0.5 * p.diameters, p.masses)
        inside = p.positions[:, 2] >= scenario.hopper.z_exit
        rec.fill_end_from(
            c,
            p.positions,
            p.velocities,
            p.diameters,
            p.masses,
            inside,
            names=model.names,
            cap_index=model.pack().cap_index,
            model=model,
        )
        done = True
    dt = float(scenario.dt if dt is None else dt)
    fill_files = (FILL_ATOMS, FILL_CONTACTS, FILL_ROWS)
    if fill_timeseries is not None and all((wd / f).exists() for f in fill_files):
        t_fill = fill_timeseries.get("time_s")
        cols, _ = _replay(rec, wd, fill_files, model, dt, t_fill, -fill_time, False)
        if t_fill is not None and len(t_fill):
            fill_timeseries.update(cols)
    files = (DISCHARGE_ATOMS, DISCHARGE_CONTACTS, DISCHARGE_ROWS)
    if all((wd / f).exists() for f in files):
        rows = timeseries.get("time_s") if timeseries is not None else None
        cols, last = _replay(rec, wd, files, model, dt, rows, 0.0, True)
        rec.finish(last)
        if timeseries is not None:
            timeseries.update(cols)
        done = True
    return rec.info if done else {}
