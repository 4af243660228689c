"""Figures of a run recorded with ``[output] fields = true`` (docs/fields.md, part 6). Every axis
carries its unit; drawn without pyplot (see :mod:`hopperflow.present.plots`) and with fixed
margins (matplotlib's constrained layout took ~40 % of the figures' time, docs/benchmarks.md).

:func:`plot_run_fields` reads the run directory (``fields/*.npz``, ``wall_stress_*.csv``,
``timeseries.csv``, ``orifice.csv``, the summary) and writes into ``fields/``:

- ``map_<window>.png``: φ, |v| (m/s) and p = −tr σ/3 (Pa) on the (r, z) grid with the wall
  profile, for the static bed (``fill_end``) and up to three discharge windows (first, middle,
  last);
- ``wall_stress.png``: σ_n and τ (Pa) along the wall profile (arc length s from the top, m);
- ``outlet_pressure.png``: p_outlet (Pa) against time over Q(t) (kg/s);
- ``janssen.png``: the static bed's mean vertical stress P(z) (Pa) in the cylinder with the
  Janssen and the hydrostatic curves;
- ``orifice.png``: v_z(r) (m/s) and φ(r) across the outlet with the fit v₀ (1 − r²/R²)^{1/2}.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from .plots import plt


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return {}
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def _windows(fdir: Path) -> list[str]:
    names = sorted(p.stem for p in fdir.glob("discharge_*.npz"))
    names.sort(key=lambda n: float(n.split("_")[1]))
    pick = names if len(names) <= 3 else [names[0], names[len(names) // 2], names[-1]]
    return (["fill_end"] if (fdir / "fill_end.npz").exists() else []) + pick


def _outline(scenario) -> np.ndarray | None:
    if scenario is None:
        return None
    from ..model.vessels import vessel_walls

    return np.asarray(vessel_walls(scenario.hopper).outline, float)


def plot_field_map(npz: Path, path: Path, outline=None, title: str = "") -> Path:
    z = np.load(npz)
    r, zz = z["r"], z["z"]
    speed = np.sqrt(z["vr"] ** 2 + z["vz"] ** 2 + (z["vt"] ** 2 if "vt" in z.files else 0.0))
    speed = np.where(z["phi"] > 0.05, speed, np.nan)  # V = p/ρ is noise where there are no grains
    pres = -(z["sigma_rr"] + z["sigma_tt"] + z["sigma_zz"]) / 3.0
    fig, axes = plt.subplots(1, 3, figsize=(11, 5.5), sharey=True)
    fig.subplots_adjust(left=0.06, right=0.93, bottom=0.09, top=0.9, wspace=0.4)
    for ax, data, label, cmap in (
        (axes[0], z["phi"], "solid fraction φ (1)", "viridis"),
        (axes[1], speed, "speed |v| (m/s)", "magma"),
        (axes[2], pres, "pressure p = −tr σ/3 (Pa)", "cividis"),
    ):
        m = ax.pcolormesh(r, zz, data.T, shading="auto", cmap=cmap)
        fig.colorbar(m, ax=ax, label=label)
        if outline is not None:
            ax.plot(outline[:, 0], outline[:, 1], color="w", lw=1)
        ax.set_xlabel("r (m)")
        ax.set_aspect("equal")
    axes[0].set_ylabel("z (m)")
    fig.suptitle(title or npz.stem)
    fig.savefig(path, dpi=110)
    return path


def plot_wall_stress(run_dir: Path, names: list[str], path: Path) -> Path | None:
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    fig.subplots_adjust(left=0.13, right=0.97, bottom=0.09, top=0.97, hspace=0.08)
    drawn = False
    for name in names:
        f = run_dir / f"wall_stress_{name}.csv"
        if not f.exists():
            continue
        d = _read_csv(f)
        if not d:
            continue
        a1.plot(d["s_m"], d["sigma_n_Pa"], label=name)
        a2.plot(d["s_m"], d["tau_Pa"], label=name)
        drawn = True
    if not drawn:
        return None
    a1.set_ylabel("wall normal stress σ_n (Pa)")
    a2.set_ylabel("wall shear stress τ (Pa)")
    a2.set_xlabel("arc length along the wall from the top s (m)")
    a1.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    return path


def plot_outlet_pressure(run_dir: Path, path: Path) -> Path | None:
    """Q(t) (kg/s) and the outlet pressure p_outlet(t) (Pa) of a run with fields. A partial last
    bin (the run ended between two samples) is not drawn in Q(t) (analysis/counting.py)."""
    from ..analysis.counting import complete_bins
    from ..io.files import read_timeseries

    ts = read_timeseries(run_dir / "timeseries.csv")
    if "p_outlet_Pa" not in ts:
        return None
    t, q = np.asarray(ts["time_s"]), np.asarray(ts["flow_rate_kg_s"])
    full = np.concatenate([[True], complete_bins(t)]) if len(t) > 1 else np.ones(len(t), bool)
    fig, ax = plt.subplots(figsize=(7, 4.2))
    fig.subplots_adjust(left=0.12, right=0.86, bottom=0.12, top=0.96)
    ax.plot(t[full], q[full], color="k", lw=1, label="Q(t)")
    ax.set_xlabel("time since opening t (s)")
    ax.set_ylabel("mass flow rate Q (kg/s)")
    ax2 = ax.twinx()
    ax2.plot(ts["time_s"], ts["p_outlet_Pa"], color="tab:red", lw=1, label="p_outlet(t)")
    ax2.set_ylabel("outlet pressure p_outlet (Pa)", color="tab:red")
    fig.savefig(path, dpi=110)
    return path


def plot_janssen(run_dir: Path, summary: dict, radius: float, path: Path) -> Path | None:
    f = run_dir / "fields" / "fill_end.npz"
    if not f.exists():
        return None
    z = np.load(f)
    r = z["r"]
    dr = r[1] - r[0]
    ring = 2 * math.pi * r * dr
    ring[0] = math.pi * (dr / 2) ** 2
    area = math.pi * radius**2
    p = -(ring @ z["sigma_zz"]) / area
    fig, ax = plt.subplots(figsize=(6, 4.5))
    fig.subplots_adjust(left=0.13, right=0.97, bottom=0.12, top=0.96)
    ax.plot(p, z["z"], color="k", label="−⟨σ_zz⟩ (CG, static bed)")
    j = summary.get("janssen") or {}
    if "lambda_m" in j:
        lam, h, rb = j["lambda_m"], j["H_m"], j["rho_b_kg_m3"]
        zz = np.linspace(j["z_range_m"][0], h, 100)
        ax.plot(rb * 9.81 * lam * (1 - np.exp(-(h - zz) / lam)), zz, "r--", label=f"Janssen λ = {lam:.3g} m")
        ax.plot(rb * 9.81 * (h - zz), zz, ":", color="gray", label="hydrostatic ρ_b g (H − z)")
    ax.set_xlabel("mean vertical stress P (Pa)")
    ax.set_ylabel("z (m)")
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    return path


def plot_orifice(run_dir: Path, summary: dict, radius: float, path: Path) -> Path | None:
    f = run_dir / "orifice.csv"
    if not f.exists():
        return None
    d = _read_csv(f)
    if not d:
        return None
    fig, ax = plt.subplots(figsize=(6, 4.2))
    fig.subplots_adjust(left=0.14, right=0.86, bottom=0.12, top=0.96)
    ax.plot(d["r_m"], d["vz_m_s"], "ko-", ms=3, label="v_z(r) (CG)")
    o = summary.get("orifice") or {}
    if "v0_m_s" in o:
        rr = np.linspace(0, radius, 100)
        ax.plot(rr, -o["v0_m_s"] * np.sqrt(1 - (rr / radius) ** 2), "r--", label=f"v₀ = {o['v0_m_s']:.3g} m/s")
    ax.set_xlabel("r (m)")
    ax.set_ylabel("vertical velocity v_z (m/s)")
    ax2 = ax.twinx()
    ax2.plot(d["r_m"], d["phi"], color="tab:blue", lw=1)
    ax2.set_ylabel("solid fraction φ (1)", color="tab:blue")
    ax.legend(fontsize=8, loc="lower right")
    fig.savefig(path, dpi=110)
    return path


CAPTIONS = {
    "map": "Coarse-grained fields of window {w}: solid fraction φ, speed |v| (m/s), pressure p = −tr σ/3 (Pa); white: the wall profile.",
    "wall_stress": "Wall normal stress σ_n and shear stress τ (Pa) along the wall profile (arc length s from the top, m).",
    "outlet_pressure": "Outlet pressure p_outlet (Pa, red) over the flow rate Q(t) (kg/s, black).",
    "janssen": "Static bed: mean vertical stress P(z) (Pa) in the cylinder, Janssen fit and hydrostatic line.",
    "orifice": "Across the outlet (steady plateau): v_z(r) (m/s) with the fit v₀ (1 − r²/R²)^½, and φ(r).",
}


def caption(path: Path) -> str:
    """The caption of a figure :func:`plot_run_fields` drew."""
    stem = Path(path).stem
    if stem.startswith("map_"):
        return CAPTIONS["map"].format(w=stem[len("map_") :])
    return CAPTIONS.get(stem, stem)


def plot_run_fields(run_dir, summary: dict | None = None, scenario=None, out: Path | None = None) -> list[Path]:
    """Every figure of the module docstring that the run's files allow, into ``out`` (default
    the run's ``fields/``); returns their paths."""
    run_dir = Path(run_dir)
    fdir = run_dir / "fields"
    if not fdir.is_dir():
        return []
    dest = Path(out) if out is not None else fdir
    dest.mkdir(parents=True, exist_ok=True)
    if summary is None:
        import json

        summary = json.loads((run_dir / "summary.json").read_text())
    if scenario is None and (run_dir / "scenario.toml").exists():
        from ..model.scenario import load_scenario

        scenario = load_scenario(run_dir / "scenario.toml")
    outline = _outline(scenario)
    figs: list[Path | None] = []
    names = _windows(fdir)
    for name in names:
        figs.append(plot_field_map(fdir / f"{name}.npz", dest / f"map_{name}.png", outline, name))
    figs.append(plot_wall_stress(run_dir, names, dest / "wall_stress.png"))
    figs.append(plot_outlet_pressure(run_dir, dest / "outlet_pressure.png"))
    if scenario is not None:
        figs.append(plot_janssen(run_dir, summary, scenario.hopper.cylinder_radius, dest / "janssen.png"))
        figs.append(plot_orifice(run_dir, summary, scenario.hopper.outlet_radius, dest / "orifice.png"))
    return [p for p in figs if p is not None]
