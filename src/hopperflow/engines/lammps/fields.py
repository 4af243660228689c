"""The LAMMPS engine's share of the fields (docs/fields.md): at the opening the deck dumps what the
computation needs, and hopperflow computes the static bed's fields from it with the same code
as for the native engine (:meth:`hopperflow.measure.fields_run.FieldRecorder.fill_end_from`).

What the deck writes at the opening (``output.fields = true``; one ``run 0``, which evaluates
the forces of the current state without advancing anything — LAMMPS does not update the
tangential histories during a setup):

- ``bed_contacts.dump`` (``dump local``): per particle pair, the atom ids (``compute
  property/local patom1 patom2``) and the force on the first from the second (``compute
  pair/local fx fy fz``);
- ``bed_walls.dump``: per atom, the ``contacts`` arrays of the region wall (``fix walls``) and
  of the bottom cap (``fix cap``): in contact (1/0), force on the particle (3), contact point
  (3), radius.

Limits: a sphere touching two of the region's surfaces at once (a corner) appears once, with
the contact LAMMPS computed last; only the static bed (``fields/fill_end.*``, the summary's
``static_force_balance`` and ``janssen``), not the discharge windows nor the time-series columns.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

CONTACTS = "bed_contacts.dump"
WALLS = "bed_walls.dump"


def contact_dump_commands() -> list[str]:
    walls = " ".join(f"f_walls[{k}]" for k in range(1, 9))
    cap = " ".join(f"f_cap[{k}]" for k in range(1, 9))
    return [
        "# ---- the bed's contacts for the fields (hopperflow.engines.lammps.fields)",
        "compute hf_pl all pair/local fx fy fz",
        "compute hf_pp all property/local patom1 patom2",
        f"dump hf_c all local 1 {CONTACTS} c_hf_pp[1] c_hf_pp[2] c_hf_pl[1] c_hf_pl[2] c_hf_pl[3]",
        f"dump hf_w all custom 1 {WALLS} id {walls} {cap}",
        "dump_modify hf_w sort id format float %.12g",
        "dump_modify hf_c format float %.12g",
        "run 0 post no",
        "undump hf_c",
        "undump hf_w",
        "uncompute hf_pl",
        "uncompute hf_pp",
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


def read_contacts(wd: Path, ids: np.ndarray, positions: np.ndarray, model):
    """A :class:`~hopperflow.measure.contacts.ContactSample` from the dumps in ``wd``, its rows
    indexing the bed's rows (atom ``ids`` in bed order); wall contacts get the element row of
    ``model`` they lie on (the cap: its Disc)."""
    from ...measure.contacts import ContactSample

    row = {int(a): k for k, a in enumerate(ids)}
    _, pc = _table(wd / CONTACTS)
    i = np.array([row[int(a)] for a in pc[:, 0]], np.int64)
    j = np.array([row[int(b)] for b in pc[:, 1]], np.int64)
    f = pc[:, 2:5]
    # each pair once (several ranks with newton off can dump a pair twice)
    key = np.minimum(i, j) * (len(ids) + 1) + np.maximum(i, j)
    _, first = np.unique(key, return_index=True)
    i, j, f = i[first], j[first], f[first]
    cols, wa = _table(wd / WALLS)
    wrow = np.array([row[int(a)] for a in wa[:, 0]], np.int64)
    cap = model.pack().cap_index
    wi, we, wf, wc = [], [], [], []
    for off, is_cap in ((1, False), (9, True)):
        on = wa[:, off] > 0.5
        wi.append(wrow[on])
        wf.append(wa[on, off + 1 : off + 4])
        wc.append(wa[on, off + 4 : off + 7])
        we.append(np.full(int(on.sum()), cap, np.int64) if is_cap else _element_of(model, wa[on, off + 4 : off + 7]))
    wi_a = np.concatenate(wi)
    wc_a = np.concatenate(wc)
    b = positions[wi_a] - wc_a
    n = b / np.maximum(np.linalg.norm(b, axis=1, keepdims=True), 1e-300)
    return ContactSample(
        i, j, f, positions[i] - positions[j], wi_a, np.concatenate(we), np.concatenate(wf), wc_a, b, n, model.names
    )


def static_bed_fields(scenario, wd: Path, out_dir: Path | None) -> dict:
    """The static bed's field results (``static_force_balance``, ``janssen``) from the dumps
    of a finished LAMMPS run directory ``wd``, writing ``fields/fill_end.*`` and
    ``wall_stress_fill_end.csv`` into ``out_dir``; {} when the dumps are not there. ``scenario``:
    the resolved Setup (or a scenario, resolved here); the walls are its vessel's, as the deck's."""
    from ...io.particles import read_lammps_dump
    from ...measure.fields_run import FieldRecorder
    from .resolved import deck_setup

    scenario = deck_setup(scenario)

    if not ((wd / CONTACTS).exists() and (wd / WALLS).exists() and (wd / "bed.dump").exists()):
        return {}
    bed = read_lammps_dump(wd / "bed.dump")
    p = bed.particles
    ids = np.asarray(bed.ids)
    model = scenario.walls
    c = read_contacts(wd, ids, p.positions, model)
    rec = FieldRecorder(scenario, out_dir)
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
    return rec.info
