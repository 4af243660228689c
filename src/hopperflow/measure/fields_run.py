"""Fields in a run (docs/fields.md, part 3): the ``[output] fields`` settings, their validation, and
the recorder the native driver calls at sample times (the step loop is not touched).

Settings (scenario section ``output``; all None by default, so scenarios without them keep
their fingerprints):

  fields           true: record fields (default off)
  fields_interval  s between field samples in the discharge (default 10 × sample_interval)
  fields_width     kernel width w, m (default: the number-mean particle diameter)
  fields_kernel    "gauss" (default) or "lucy" (:mod:`hopperflow.measure.fields`)
  fields_window    length of the consecutive discharge windows, s (default 1.0)
  fields_windows   explicit discharge windows [[t0, t1], …] (s after the opening) instead

Windows: ``fill_end`` (one sample of the settled bed just before the cap opens) and the
discharge windows ``discharge_<t0>_<t1>``. Each writes ``fields/<window>.npz`` (arrays of
:meth:`hopperflow.measure.fields.Fields.arrays`), ``fields/<window>.vtu`` (ParaView: the (r, z) grid as
a quad mesh in the plane y = 0, point data SI) and ``wall_stress_<window>.csv``
(s_m, r_m, z_m, sigma_n_Pa, tau_Pa: the normal pressure on the wall and the shear along it,
positive downwards along the profile, from the wall contacts binned by arc length s from the
top of the wall profile, bin width w; a discharge window's from its last sample). At the end of the fill the run's info gains
``static_force_balance`` (:func:`hopperflow.measure.janssen.static_force_balance`; the bottom cap is
separate: ``bottom_z_N``) and ``janssen`` (:func:`hopperflow.measure.janssen.janssen_fit` over the bed in
the upper cylinder, or {"error": why} when the bed there is too short to fit).

Flow pattern (summary ``flow_pattern``): per discharge window the stagnant share of the bed near
the walls (:func:`flow_pattern`), its median over the windows and "mass_flow" / "funnel_flow".
The orifice (summary ``orifice``, ``orifice.csv``): :func:`orifice_report`.

A checkpoint keeps what the recorder has measured (the static bed's results, the windows
written); after a resume the window in progress starts again and the orifice samples taken
before the interruption are not in ``orifice.csv``.

Time-series columns (with ``fields = true``): ``wall_force_z_N``, the z component of the total
force of the particles on all walls, the bottom cap included while it is closed (N; a bed
resting on the walls pushes them down: negative), and ``p_outlet_Pa``, the
mean vertical compressive stress across the outlet plane z = −cone_height (the cone's lower
end): the contact forces whose branch crosses the plane (method of planes) plus the kinetic
part Σ m v_z² of the spheres within one diameter of it, over π R_min² (Pa).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ..model.fieldspec import MAX_CELLS, _grid_extent, check_fields, cutoff, default_spacing, field_settings  # noqa: F401  (re-exported)
from .contacts import sample_contacts
from .fields import FieldAccumulator, Fields, make_grid
from .janssen import janssen_fit, static_force_balance

FIELD_COLUMNS = ("wall_force_z_N", "p_outlet_Pa")  # the time-series columns with output.fields


# --------------------------------------------------------------------------- measurements


def wall_force_z(contacts) -> float:
    """z component of the total force of the particles on all walls (N): −Σ F_wall→particle,z."""
    return float(-contacts.wall_force_total()[2])


def outlet_pressure(sim, contacts, z_plane: float, radius: float, mean_diameter: float | None = None) -> float:
    """Mean vertical compressive stress across the plane z = ``z_plane`` inside r < ``radius``
    (Pa): the contacts whose branch crosses the plane (force on the upper sphere from the lower,
    method of planes) plus Σ m v_z² / (A · d̄) of the spheres within d̄/2 of it. d̄: the mean
    diameter of ``sim``'s alive spheres, or ``mean_diameter`` (m) when given (``sim`` then
    may hold only the spheres near the plane: the LAMMPS engine's outlet slab)."""
    area = math.pi * radius * radius
    x = sim.x
    pi, pj = contacts.pair_i, contacts.pair_j
    zi, zj = x[pi, 2], x[pj, 2]
    cross = (np.minimum(zi, zj) < z_plane) & (np.maximum(zi, zj) >= z_plane)
    # the crossing point inside the outlet radius
    t = np.where(cross, (z_plane - zj) / np.where(zi != zj, zi - zj, 1.0), 0.0)
    pc = x[pj] + t[:, None] * (x[pi] - x[pj])
    cross &= np.hypot(pc[:, 0], pc[:, 1]) < radius
    fz_up = np.where(zi > zj, contacts.pair_f[:, 2], -contacts.pair_f[:, 2])  # on the upper one
    contact = float(np.sum(fz_up[cross]))
    a = sim.alive == 1
    d = 2.0 * sim.rad[a]
    near = (np.abs(x[a, 2] - z_plane) < 0.5 * d) & (np.hypot(x[a, 0], x[a, 1]) < radius)
    if mean_diameter is not None and mean_diameter > 0:
        dbar = float(mean_diameter)
    else:  # an empty hopper (LAMMPS prints a mean diameter of 0 with no atoms): no kinetic part
        dbar = float(np.mean(d)) if len(d) else 1.0
    kinetic = float(np.sum(sim.mass[a][near] * sim.v[a][near, 2] ** 2)) / dbar
    return (contact + kinetic) / area


# --------------------------------------------------------------------------- files


def write_vtu(path: Path, f: Fields) -> None:
    """The (r, z) grid as quads in the plane y = 0 (x = r), the fields as point data (SI)."""
    import meshio

    g = f.grid
    rr, zz = np.meshgrid(g.r, g.z, indexing="ij")
    pts = np.column_stack([rr.ravel(), np.zeros(rr.size), zz.ravel()])
    idx = np.arange(g.nr * g.nz).reshape(g.nr, g.nz)
    quads = np.column_stack([idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()])
    data = {k: np.asarray(v, float).ravel() for k, v in f.arrays().items() if np.ndim(v) == 2}
    data["speed"] = f.speed.ravel()
    meshio.write(str(path), meshio.Mesh(pts, [("quad", quads)], point_data=data), binary=True)


def wall_profile_stress(contacts, outline, width: float, cap_index: int = -1) -> list[tuple]:
    """Rows (s_m, r_m, z_m, sigma_n_Pa, tau_Pa) along the wall profile from its top (module
    docstring); the bottom cap's contacts are left out (it is not part of the profile)."""
    prof = np.asarray(outline, float)[::-1]  # from the top down
    if len(prof) < 2:
        return []
    seg = np.diff(prof, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    s0 = np.concatenate([[0.0], np.cumsum(seg_len)])
    keep = contacts.wall_e != cap_index
    c = contacts.wall_c[keep]
    fw = contacts.wall_f[keep]
    nw = contacts.wall_n[keep]
    rc = np.hypot(c[:, 0], c[:, 1])
    zc = c[:, 2]
    # nearest point of the profile: arc length s and the unit tangent (downwards)
    best = np.full(len(c), np.inf)
    s_c = np.zeros(len(c))
    tan = np.zeros((len(c), 2))
    for k in range(len(seg)):
        if seg_len[k] <= 0:
            continue
        tr, tz = seg[k] / seg_len[k]
        u = np.clip((rc - prof[k, 0]) * tr + (zc - prof[k, 1]) * tz, 0.0, seg_len[k])
        dist = np.hypot(rc - prof[k, 0] - u * tr, zc - prof[k, 1] - u * tz)
        better = dist < best
        best = np.where(better, dist, best)
        s_c = np.where(better, s0[k] + u, s_c)
        tan[better] = (tr, tz)
    fn = -np.sum(fw * nw, axis=1)  # the particles push the wall: > 0
    er = np.where(rc[:, None] > 0, c[:, :2] / np.where(rc > 0, rc, 1.0)[:, None], 0.0)
    f_r = -np.sum(fw[:, :2] * er, axis=1)  # force on the wall
    f_z = -fw[:, 2]
    ft = f_r * tan[:, 0] + f_z * tan[:, 1]  # along the profile, downwards
    total = s0[-1]
    nb = max(1, int(math.ceil(total / width)))
    edges = np.linspace(0.0, total, nb + 1)
    b = np.clip(np.searchsorted(edges, s_c, side="right") - 1, 0, nb - 1)
    rows = []
    for k in range(nb):
        sm = 0.5 * (edges[k] + edges[k + 1])
        seg_k = min(np.searchsorted(s0, sm, side="right") - 1, len(seg) - 1)
        u = (sm - s0[seg_k]) / max(seg_len[seg_k], 1e-300)
        r_m, z_m = prof[seg_k] + u * seg[seg_k]
        area = 2.0 * math.pi * max(r_m, 1e-12) * (edges[k + 1] - edges[k])
        sel = b == k
        rows.append((sm, float(r_m), float(z_m), float(fn[sel].sum() / area), float(ft[sel].sum() / area)))
    return rows


def write_wall_stress(path: Path, rows) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["s_m", "r_m", "z_m", "sigma_n_Pa", "tau_Pa"])
        for r in rows:
            w.writerow([f"{v:.10g}" for v in r])


# --------------------------------------------------------------------------- recorder


class FieldRecorder:
    """Called by the native driver at sample times: ``fill_end(sim)`` before the cap opens,
    ``sample(sim)`` after each discharge row, ``row_values(sim)`` for the time-series columns,
    ``finish(sim)`` at the end. Writes under ``out_dir`` (None: keeps the results in memory)."""

    def __init__(self, s, out_dir: Path | None):
        """``s``: the resolved :class:`~hopperflow.model.setup.Setup` (its number-mean diameter is the
        default kernel width), or a scenario."""
        self.s = s
        self.st = field_settings(s, getattr(s.particles, "number_mean_diameter", None))
        self.out_dir = out_dir
        w, kern = self.st["width"], self.st["kernel"]
        r_max, z_lo, z_hi = _grid_extent(s, w, kern)
        self.grid = make_grid(r_max, z_lo, z_hi, default_spacing(kern, w))
        self.info: dict = {}
        self.written: list[str] = []
        self.acc: FieldAccumulator | None = None
        self.window: tuple[float, float] | None = None
        self.next_t = 0.0
        self.done: set = set()
        self.orifice: list[tuple[float, np.ndarray, np.ndarray, np.ndarray, float]] = []
        self.pipe_mass: list[float] = []  # kg between the outlet plane and the pipe exit, per orifice sample

    # -- helpers
    def _write(self, name: str, f: Fields, contacts, sim=None, *, model=None, cap_index: int = -1) -> None:
        self.written.append(name)
        if self.out_dir is None:
            return
        d = self.out_dir / "fields"
        d.mkdir(exist_ok=True)
        f.save_npz(d / f"{name}.npz")
        write_vtu(d / f"{name}.vtu", f)
        if sim is not None:
            model, cap_index = getattr(sim, "wall_model", None), sim.wallset.cap_index
        if model is not None and contacts is not None:
            rows = wall_profile_stress(contacts, model.outline, self.st["width"], cap_index)
            write_wall_stress(self.out_dir / f"wall_stress_{name}.csv", rows)

    def _acc(self) -> FieldAccumulator:
        return FieldAccumulator(self.grid, self.st["width"], self.st["kernel"])

    # -- the time series
    def row_values(self, sim, contacts=None) -> dict[str, float]:
        """The time-series columns :data:`FIELD_COLUMNS` of the state ``sim``; ``contacts``: its
        ContactSample when the engine has it already (the LAMMPS engine's dumps), else sampled
        from ``sim`` (:func:`hopperflow.measure.contacts.sample_contacts`)."""
        c = sample_contacts(sim) if contacts is None else contacts
        h = self.s.hopper
        return {
            "wall_force_z_N": wall_force_z(c),
            "p_outlet_Pa": outlet_pressure(sim, c, -h.cone_height, h.outlet_radius),
        }

    # -- the static bed
    def fill_end(self, sim) -> None:
        """The static bed of a native or GPU simulation just before the cap opens."""
        a = sim.alive == 1
        self.fill_end_from(
            sample_contacts(sim),
            sim.x,
            sim.v,
            2 * sim.rad,
            np.where(a, sim.mass, 0.0),  # the contact rows index all rows: gone spheres weigh 0
            sim.in_hopper(),
            names=list(sim.wallset.names),
            cap_index=sim.wallset.cap_index,
            model=getattr(sim, "wall_model", None),
            gravity=sim.g,
            time=sim.time,
        )

    def fill_end_from(self, c, x, v, d, m, inside, *, names, cap_index, model, gravity=9.81, time=0.0) -> None:
        """The static bed from its state and contacts (any engine: the LAMMPS engine passes what
        its dumps hold): ``static_force_balance``, ``fields/fill_end.*``, the wall stress and
        ``janssen`` (module docstring). ``c``: a ContactSample whose rows index ``x``."""
        self.info["static_force_balance"] = static_force_balance(m[inside], c, cap_index, gravity)
        acc = self._acc()
        acc.add(x, v, d, m, c, time)
        f = acc.result()
        self._write("fill_end", f, c, model=model, cap_index=cap_index)
        h = self.s.hopper
        top = float(np.max(x[inside, 2])) if inside.any() else 0.0
        cw = cutoff(self.st["kernel"], self.st["width"])
        cyl = [k for k, n in enumerate(names) if n == "cylinder"]
        try:
            if not cyl:
                raise ValueError("the walls have no element named 'cylinder'")
            _, mu_w = self.s.material.wall_values()[2:]
            self.info["janssen"] = janssen_fit(
                f,
                c,
                radius=h.cylinder_radius,
                z_lo=cw,
                z_hi=top - cw,
                cylinder_elements=cyl,
                gravity=gravity,
                wall_friction=mu_w,
            )
        except ValueError as err:
            self.info["janssen"] = {"error": f"no Janssen fit: {err} (bed top at z = {top:.3g} m, cut-off {cw:.3g} m)"}

    # -- the discharge
    def _windows(self, t_end: float):
        if self.st["windows"]:
            return list(self.st["windows"])
        n = max(1, int(math.floor(t_end / self.st["window"] + 1e-9)))
        return [(k * self.st["window"], (k + 1) * self.st["window"]) for k in range(n)]

    def sample(self, sim, contacts=None) -> None:
        """A discharge row's state: a field sample when one is due (every ``fields_interval``
        inside a window). ``contacts``: the state's ContactSample, or a callable returning it
        (asked only when a sample is taken), when the engine has it (the LAMMPS engine); None:
        sampled from ``sim``. ``sim`` needs ``time``, ``x``, ``v``, ``rad``, ``mass``, ``alive``,
        ``wallset.cap_index`` and ``wall_model``."""
        t = sim.time
        if t + 0.5 * self.s.output.sample_interval < self.next_t:  # rows come at about sample_interval
            return
        self.next_t = t + self.st["interval"]
        for w in self._windows(self.s.protocol.run_time):
            if w in self.done:
                continue
            if self.window != w and w[0] - 1e-9 <= t <= w[1] + 1e-9:
                self._close(sim)
                self.window, self.acc = w, self._acc()
            if self.window == w and t <= w[1] + 1e-9:
                assert self.acc is not None
                c = sample_contacts(sim) if contacts is None else (contacts() if callable(contacts) else contacts)
                self.acc.add(sim.x, sim.v, 2 * sim.rad, np.where(sim.alive == 1, sim.mass, 0.0), c, t)
                self._last_contacts = c
                self._orifice_sample(sim, t)
                if t >= w[1] - 0.5 * self.st["interval"]:
                    self._close(sim)
                break

    def _close(self, sim) -> None:
        if self.acc is None or self.window is None:
            return
        if self.acc.samples:
            t0, t1 = self.window
            name = f"discharge_{t0:g}_{t1:g}"
            f = self.acc.result()
            self._write(name, f, getattr(self, "_last_contacts", None), sim)
            model = getattr(sim, "wall_model", None)
            if model is not None:
                fp = flow_pattern(f, model.outline, 2.0 * self.st["width"], -self.s.hopper.cone_height)
                self.info.setdefault("flow_pattern", {"windows": []})["windows"].append(dict(window=name, **fp))
        self.done.add(self.window)
        self.acc, self.window = None, None

    # -- checkpoints: the results so far (a window in progress restarts after a resume)
    def checkpoint(self) -> dict:
        return {"info": self.info, "written": self.written, "done": [list(w) for w in self.done]}

    def restore(self, d: dict) -> None:
        self.info = dict(d.get("info", {}))
        self.written = list(d.get("written", []))
        self.done = {tuple(w) for w in d.get("done", [])}

    def _orifice_sample(self, sim, t: float) -> None:
        """The profiles across the outlet plane z_o = −cone_height of this one sample (no
        contacts needed): ρ(r), φ(r), v_z(r) and the CG mass flux ∫ ρ V_z dA (kg/s)."""
        z_o = -self.s.hopper.cone_height
        g = self.grid
        c = cutoff(self.st["kernel"], self.st["width"])
        a = sim.alive == 1
        near = a & (np.abs(sim.x[:, 2] - z_o) < c)
        one = make_grid(g.r[-1], z_o, z_o + g.dz, g.dr)  # two rows: z_o and one spacing above
        acc = FieldAccumulator(one, self.st["width"], self.st["kernel"])
        acc.add(sim.x[near], sim.v[near], 2 * sim.rad[near], sim.mass[near], None, t)
        f = acc.result()
        flux = float(np.sum(f.rho[:, 0] * f.vz[:, 0] * one.ring_area()))
        self.orifice.append((t, f.rho[:, 0].copy(), f.phi[:, 0].copy(), f.vz[:, 0].copy(), flux))
        # the mass held in the pipe below the plane: the exit counts what the plane passed plus
        # what the pipe gave up (mass conservation between the two planes)
        z = sim.x[:, 2]
        in_pipe = a & (z < z_o) & (z > self.s.hopper.z_exit)
        self.pipe_mass.append(float(np.sum(sim.mass[in_pipe])))

    def finish(self, sim) -> None:
        self._close(sim)
        self.info["fields_windows"] = list(self.written)
        fp = self.info.get("flow_pattern")
        if fp:
            vals = [w["stagnant_fraction"] for w in fp["windows"] if w["stagnant_fraction"] is not None]
            fp["stagnant_fraction"] = float(np.median(vals)) if vals else None
            fp["pattern"] = (
                None if not vals else ("funnel_flow" if fp["stagnant_fraction"] > FUNNEL_ABOVE else "mass_flow")
            )
        if self.out_dir is not None and self.orifice:
            d = self.out_dir / "fields"
            d.mkdir(exist_ok=True)
            np.savez_compressed(
                d / ORIFICE_SAMPLES,
                r=self.grid.r,
                time=np.array([o[0] for o in self.orifice]),
                rho=np.array([o[1] for o in self.orifice]),
                phi=np.array([o[2] for o in self.orifice]),
                vz=np.array([o[3] for o in self.orifice]),
                flux=np.array([o[4] for o in self.orifice]),
                pipe_mass=np.array(self.pipe_mass),
            )


# --------------------------------------------------------------------------- the flow pattern

STAGNANT_FRACTION = 0.1  # a node is stagnant below this fraction of its height's mean speed
FUNNEL_ABOVE = 0.25  # funnel flow when more than this share of the near-wall bed is stagnant


def wall_distance(outline, r, z) -> np.ndarray:
    """Distance (m) from points (r, z) of the meridian plane to the wall profile polyline."""
    prof = np.asarray(outline, float)
    r = np.asarray(r, float)
    z = np.asarray(z, float)
    best = np.full(np.broadcast(r, z).shape, np.inf)
    for k in range(len(prof) - 1):
        (r0, z0), (r1, z1) = prof[k], prof[k + 1]
        L2 = (r1 - r0) ** 2 + (z1 - z0) ** 2
        if L2 <= 0:
            continue
        u = np.clip(((r - r0) * (r1 - r0) + (z - z0) * (z1 - z0)) / L2, 0.0, 1.0)
        best = np.minimum(best, np.hypot(r - r0 - u * (r1 - r0), z - z0 - u * (z1 - z0)))
    return best


def flow_pattern(f: Fields, outline, band: float, z_min: float, phi_min: float = 0.3) -> dict:
    """Mass flow vs funnel flow in one window: among the grid nodes inside the vessel, above
    ``z_min`` (the orifice plane), in the bed (φ > ``phi_min``) and within ``band`` (m) of the
    wall, the mass-weighted share that is stagnant — speed |V| below :data:`STAGNANT_FRACTION`
    of the mass-weighted mean downward speed of its own height,
    v̄(z) = |∫ ρ V_z dA| / ∫ ρ dA. {stagnant_fraction, pattern ("mass_flow" below
    :data:`FUNNEL_ABOVE`, else "funnel_flow"), band_m, threshold_fraction}."""
    g = f.grid
    prof = np.asarray(outline, float)
    rr, zz = np.meshgrid(g.r, g.z, indexing="ij")
    inside = (rr < np.interp(zz, prof[:, 1], prof[:, 0])) & (zz >= z_min) & (zz <= prof[:, 1].max())
    near = inside & (wall_distance(outline, rr, zz) < band) & (f.phi > phi_min)
    area = g.ring_area()[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        vbar = np.abs(np.sum(area * f.rho * f.vz, axis=0)) / np.sum(area * f.rho, axis=0)
    vbar = np.nan_to_num(vbar)
    stagnant = f.speed < STAGNANT_FRACTION * vbar[None, :]
    w = area * f.rho * near
    total = float(w.sum())
    if total <= 0:
        return {"stagnant_fraction": None, "pattern": None, "band_m": band, "threshold_fraction": STAGNANT_FRACTION}
    frac = float((w * stagnant).sum() / total)
    return {
        "stagnant_fraction": frac,
        "pattern": "funnel_flow" if frac > FUNNEL_ABOVE else "mass_flow",
        "band_m": band,
        "threshold_fraction": STAGNANT_FRACTION,
    }


# --------------------------------------------------------------------------- the orifice

ORIFICE_SAMPLES = "orifice_samples.npz"


def fit_orifice_profile(r, vz, radius: float, fraction: float = 0.8) -> tuple[float, float]:
    """v₀ (m/s, downward positive) and the rms (m/s) of the fit −v_z(r) = v₀ (1 − r²/R²)^{1/2}
    (Janda, Zuriguel & Maza 2012) over r ≤ ``fraction`` R (the kernel smears the profile's
    edge over its width): linear least squares in v₀."""
    r = np.asarray(r, float)
    sel = r <= fraction * radius
    shape = np.sqrt(np.clip(1.0 - (r[sel] / radius) ** 2, 0.0, None))
    y = -np.asarray(vz, float)[sel]
    v0 = float(np.dot(shape, y) / np.dot(shape, shape))
    return v0, float(np.sqrt(np.mean((v0 * shape - y) ** 2)))


def orifice_report(out_dir: Path, s, timeseries: dict, t0: float | None, t1: float | None) -> dict | None:
    """From ``fields/orifice_samples.npz``: the mean profiles over the samples with
    t0 <= t <= t1 (the steady plateau; None: every sample), written to ``orifice.csv``
    (r_m, vz_m_s, phi), the fit v₀ and v₀/√(gD), and the identity check of the CG mass flux
    ⟨∫ ρ V_z dA⟩ across the outlet plane against the measured Q = ΔM/Δt over the same times
    (kg/s). None without samples."""
    path = Path(out_dir) / "fields" / ORIFICE_SAMPLES
    if not path.exists():
        return None
    z = np.load(path)
    t = z["time"]
    lo = -np.inf if t0 is None else t0
    hi = np.inf if t1 is None else t1
    sel = (t >= lo - 1e-9) & (t <= hi + 1e-9)
    if sel.sum() < 2:
        return {"error": f"fewer than 2 field samples in [{lo:g}, {hi:g}] s"}
    r = z["r"]
    rho = z["rho"][sel].mean(axis=0)
    phi = z["phi"][sel].mean(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        vz = np.where(rho > 0, (z["rho"][sel] * z["vz"][sel]).mean(axis=0) / np.where(rho > 0, rho, 1.0), 0.0)
    h = s.hopper
    radius = h.outlet_radius
    keep = r <= radius + 1e-12
    with open(Path(out_dir) / "orifice.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["r_m", "vz_m_s", "phi"])
        for a, b, c in zip(r[keep], vz[keep], phi[keep], strict=True):
            w.writerow([f"{a:.10g}", f"{b:.10g}", f"{c:.10g}"])
    v0, rms = fit_orifice_profile(r, vz, radius)
    ts_t = np.asarray(timeseries["time_s"], float)
    ts_m = np.asarray(timeseries["discharged_mass_kg"], float)
    ta, tb = float(t[sel].min()), float(t[sel].max())
    q = float((np.interp(tb, ts_t, ts_m) - np.interp(ta, ts_t, ts_m)) / (tb - ta)) if tb > ta else float("nan")
    flux = float(np.mean(z["flux"][sel]))
    # what the pipe between the plane and the exit gave up over the window (kg/s): the exit's Q
    # equals the plane's flux plus it (at the opening the full pipe drains first)
    storage = 0.0
    if "pipe_mass" in z.files and len(z["pipe_mass"]) == len(t) and tb > ta:
        pm = z["pipe_mass"][sel]
        storage = float((pm[0] - pm[-1]) / (tb - ta))
    g = 9.81
    return {
        "samples": int(sel.sum()),
        "t_range_s": [ta, tb],
        "v0_m_s": v0,
        "v0_over_sqrt_gD": v0 / np.sqrt(g * h.outlet_diameter),
        "fit_rms_m_s": rms,
        "cg_mass_flux_kg_s": -flux,  # downward positive, like Q
        "measured_flow_rate_kg_s": q,
        "pipe_storage_kg_s": storage,
        "flux_over_Q": (-flux + storage) / q if q > 0 else None,
    }
