"""Figures only. Every axis carries its unit.

Figures are :class:`matplotlib.figure.Figure` objects drawn without pyplot, so importing this
module selects no backend (it works in Jupyter, where a returned figure displays itself, and on
a headless machine, where ``savefig`` renders with Agg).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..analysis.counting import complete_bins, complete_rate_rows


class _NoPyplot:
    """``plt.subplots`` / ``plt.close`` without pyplot's global state or backend."""

    @staticmethod
    def subplots(nrows=1, ncols=1, *, figsize=None, constrained_layout=False, **kw):
        fig = Figure(figsize=figsize, layout="constrained" if constrained_layout else None)
        return fig, fig.subplots(nrows, ncols, **kw)

    @staticmethod
    def close(fig) -> None:
        pass


plt = _NoPyplot()


def plot_flow_rate(timeseries: dict, path: str | Path, *, summary: dict | None = None, title: str = "") -> Path:
    """Q(t) (kg/s) and the discharged mass M(t) (kg) of one run; the steady Q as a line. A partial
    last bin (the run ended between two samples) is not drawn in Q(t) (analysis/counting.py)."""
    t = np.asarray(timeseries["time_s"])
    q = np.asarray(timeseries["flow_rate_kg_s"])
    m = np.asarray(timeseries["discharged_mass_kg"])
    fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
    full = np.concatenate([[True], complete_bins(t)]) if len(t) > 1 else np.ones(len(t), bool)
    ax.plot(t[full], q[full], color="k", lw=1.2, label="Q(t), binned")
    if summary and summary.get("steady_flow_rate_kg_s"):
        qs = summary["steady_flow_rate_kg_s"]
        err = summary.get("steady_flow_rate_err_kg_s") or 0.0
        ax.axhline(qs, color="tab:red", ls="--", lw=1, label=f"steady Q = {qs:.4g} ± {err:.2g} kg/s")
    ax.set_xlabel("time since opening t (s)")
    ax.set_ylabel("mass flow rate Q (kg/s)")
    ax2 = ax.twinx()
    ax2.plot(t, m, color="tab:blue", lw=1, alpha=0.7, label="discharged mass M(t)")
    ax2.set_ylabel("discharged mass M (kg)", color="tab:blue")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper right", fontsize=8)
    regime = summary.get("regime") if summary else None
    ax.set_title(f"{title}  regime: {regime}" if regime else title)
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# =========================================================================== study figures
# (the study report's figures; owned by the study side, see docs/INTERFACES.md)

REGIME_STYLE = {"steady": ("o", "k"), "decaying": ("s", "tab:orange"), "clogged": ("x", "tab:purple")}


def _save(fig, path) -> Path:
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_hopper_snapshot(positions, diameters, hopper, path, *, title: str = "", slab: float | None = None) -> Path:
    """Cross-section of the bed (particles with |y| < slab, default one mean diameter) in the
    x–z plane (m), drawn to scale, with the wall profile and R_max, R_min, D annotated."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    from ..model.geometry import profile_points

    pos = np.asarray(positions, float)
    dia = np.asarray(diameters, float)
    slab = float(np.mean(dia)) if slab is None and len(dia) else (slab or 0.0)
    sel = np.abs(pos[:, 1]) < slab if len(pos) else np.zeros(0, bool)
    fig, ax = plt.subplots(figsize=(5.5, 8), constrained_layout=True)
    pts = np.array(profile_points(hopper))
    for sgn in (-1, 1):
        ax.plot(sgn * pts[:, 0], pts[:, 1], color="k", lw=2)
    ax.plot([-hopper.cylinder_radius, hopper.cylinder_radius], [hopper.cylinder_height] * 2, color="k", lw=1, ls=":")
    if sel.any():
        # the radius of a sphere's section by the plane y = 0
        r = np.sqrt(np.clip((dia[sel] / 2) ** 2 - pos[sel, 1] ** 2, 0, None))
        circles = [Circle((x, z), rr) for x, z, rr in zip(pos[sel, 0], pos[sel, 2], r)]
        pc = PatchCollection(circles, facecolor="tab:blue", edgecolor="none", alpha=0.8)
        ax.add_collection(pc)
    R, rmin, H = hopper.cylinder_radius, hopper.outlet_radius, hopper.cylinder_height
    zc, ze = -hopper.cone_height, hopper.z_exit
    kw = dict(arrowprops=dict(arrowstyle="<->", color="tab:red"), color="tab:red", fontsize=10)
    ax.annotate("", xy=(0, 0.6 * H), xytext=(R, 0.6 * H), **kw)
    ax.text(R / 2, 0.6 * H + 0.02 * (H - ze), f"R_max = {R:g} m", ha="center", color="tab:red")
    ax.annotate("", xy=(0, zc), xytext=(rmin, zc), **kw)
    ax.text(rmin * 1.3, zc, f"R_min = {rmin:g} m", va="center", color="tab:red")
    ax.annotate("", xy=(-rmin, ze - 0.02 * (H - ze)), xytext=(rmin, ze - 0.02 * (H - ze)), **kw)
    ax.text(0, ze - 0.06 * (H - ze), f"D = {2 * rmin:g} m", ha="center", color="tab:red")
    ax.set_aspect("equal")
    ax.set_xlim(-R * 1.15, R * 1.6)
    ax.set_ylim(ze - 0.1 * (H - ze), H * 1.03)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title(title or f"settled bed, section |y| < {slab:.3g} m ({int(sel.sum())} spheres)", fontsize=10)
    return _save(fig, path)


def plot_psd_histograms(psds: list[dict], path) -> Path:
    """Mass-fraction density (1/µm) per sieve class for each PSD (``label``, ``edges_um``,
    ``mass``), and the mass histogram of sampled diameters (``sample_um``) where given."""
    fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
    colors = ["tab:red", "tab:blue", "tab:green", "tab:purple"]
    for i, p in enumerate(psds):
        e = np.asarray(p["edges_um"], float)
        w = np.asarray(p["mass"], float)
        c = colors[i % len(colors)]
        ax.stairs(w / np.diff(e), e, color=c, lw=2, label=f"{p['label']} (sieve analysis)")
        if p.get("sample_um") is not None:
            s = np.asarray(p["sample_um"], float)
            h, _ = np.histogram(s, bins=e, weights=s**3)
            ax.stairs(h / h.sum() / np.diff(e), e, color=c, lw=1, ls="--", label=f"{p['label']} (sampled, by mass)")
    ax.set_xlabel("particle diameter d (µm)")
    ax.set_ylabel("mass fraction per µm (1/µm)")
    ax.set_title("particle size distributions")
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_flow_rate_cases(panels: list[dict], path) -> Path:
    """Q(t) (kg/s) panels: each dict has ``label``, ``time_s``, ``discharged_mass_kg`` and the
    case record ``rec`` (regime, steady Q, decay fit)."""
    n = max(1, len(panels))
    fig, axes = plt.subplots(1, n, figsize=(5.5 * n, 4.2), constrained_layout=True, squeeze=False)
    for ax, p in zip(axes[0], panels):
        # complete bins only: a partial last bin is no sample (analysis/counting.py)
        tm, q = complete_rate_rows(p["time_s"], p["discharged_mass_kg"], p.get("sample_interval_s"))
        rec = p["rec"]
        ax.plot(tm, q, color="k", lw=0.8, label="DEM, binned Q(t)")
        if rec.get("steady_flow_rate_kg_s"):
            qs, e = rec["steady_flow_rate_kg_s"], rec.get("steady_flow_rate_err_kg_s") or 0
            ax.hlines(
                qs,
                rec["plateau_start_s"],
                rec["plateau_end_s"],
                color="tab:red",
                lw=2,
                label=f"steady Q = {qs:.4g} ± {e:.2g} kg/s",
            )
        if rec.get("decay_time_s") and rec.get("decay_initial_rate_kg_s"):
            tt = np.linspace(rec["peak_time_s"], tm[-1], 200)
            ax.plot(
                tt,
                rec["decay_initial_rate_kg_s"] * np.exp(-(tt - rec["peak_time_s"]) / rec["decay_time_s"]),
                color="tab:orange",
                lw=2,
                ls="--",
                label=f"Q₀ e^(−t/τ), τ = {rec['decay_time_s']:.3g} s",
            )
        if rec.get("peak_time_s") is not None:
            ax.plot(
                [rec["peak_time_s"]],
                [rec["peak_flow_rate_kg_s"]],
                "v",
                color="tab:blue",
                label=f"peak {rec['peak_flow_rate_kg_s']:.4g} kg/s",
            )
        ax.set_xlabel("time since opening t (s)")
        ax.set_ylabel("mass flow rate Q (kg/s)")
        ax.set_title(f"{p['label']}: {rec.get('regime')}")
        ax.set_xlim(left=0)
        ax.set_ylim(bottom=0)
        ax.legend(fontsize=8)
    return _save(fig, path)


def plot_beverloo(cases: list[dict], fit: dict | None, path, *, fit_label: str = "") -> Path:
    """Steady Q (kg/s) vs particle diameter d (m): steady cases (filled, with error bars), the
    others (open, not fitted), and the fitted Beverloo curve with its parameters."""
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    for reg, (mk, col) in REGIME_STYLE.items():
        cs = [c for c in cases if c["regime"] == reg and c.get("flow_rate_kg_s") is not None]
        if not cs:
            continue
        d = [c["particle_diameter_m"] for c in cs]
        q = [c["flow_rate_kg_s"] for c in cs]
        e = [c.get("steady_flow_rate_err_kg_s") or 0 for c in cs] if reg == "steady" else None
        ax.errorbar(
            d,
            q,
            yerr=e,
            fmt=mk,
            color=col,
            mfc=col if reg == "steady" else "none",
            capsize=3,
            label="DEM, steady Q" if reg == "steady" else f"DEM, {reg} (mean rate, not fitted)",
        )
    if fit and "params" in fit:
        pr = fit["params"]
        D = cases[0]["outlet_diameter_m"]
        rho = np.mean([r["density_kg_m3"] for r in fit["residuals"]])
        dmin = min(c["particle_diameter_m"] for c in cases)
        dmax = max(c["particle_diameter_m"] for c in cases)
        dd = np.linspace(0.8 * dmin, 1.1 * dmax, 200)
        from ..analysis.beverloo import beverloo_flow_rate

        qq = beverloo_flow_rate(D, dd, rho, pr["C"]["value"], pr["k"]["value"], pr["a"]["value"], fit["g"])
        conf = 100 * fit.get("confidence", 0.95)

        def par(n, p):  # the confidence interval, as in the tables (analysis/beverloo.py)
            if p["fixed"]:
                return f"{n} = {p['value']:.3g} (fixed)"
            if p.get("ci_low") is None:
                return f"{n} = {p['value']:.3g} (no interval)"
            return f"{n} = {p['value']:.3g}, {conf:.0f} % CI [{p['ci_low']:.3g}, {p['ci_high']:.3g}]"

        txt = "\n".join(par(n, p) for n, p in pr.items())
        chi = fit.get("chi2_reduced")
        txt += f"\nχ²_red = {chi:.3g}, {fit.get('dof', 0)} dof" if chi is not None else ""
        txt += "\n" + ("holds within errors" if (fit.get("verdict") or "").startswith("Beverloo holds") else "")
        txt = txt.rstrip("\n") + (
            "\ndoes not hold within errors" if "does not hold" in (fit.get("verdict") or "") else ""
        )
        ax.plot(dd, qq, color="tab:red", lw=1.5, label=f"Beverloo Q = C ρ √g (D − k d)^a {fit_label}")
        ax.text(
            0.97,
            0.95,
            f"{txt}\nρ = {rho:.4g} kg/m³ ({fit['density']})\ng = {fit['g']:g} m/s²",
            transform=ax.transAxes,
            ha="right",
            va="top",
            fontsize=9,
            bbox=dict(boxstyle="round", fc="white", ec="0.7"),
        )
    ax.set_xlabel("particle diameter d (m)")
    ax.set_ylabel("mass flow rate Q (kg/s)")
    ax.set_title("flow rate vs particle diameter")
    ax.legend(fontsize=8, loc="best")
    return _save(fig, path)


def plot_bed_height(rows: list[dict], outlet_diameter: float, threshold: float, path) -> Path:
    """Initial bed height h (m, above the cone–cylinder junction) vs D/d, markers by observed
    regime, with the threshold h = Π_h,c · D."""
    fig, ax = plt.subplots(figsize=(7, 4.2), constrained_layout=True)
    for reg, (mk, col) in REGIME_STYLE.items():
        rs = [r for r in rows if r["observed"] == reg and r["bed_height_m"] is not None]
        if rs:
            ax.plot(
                [r["diameter_ratio"] for r in rs],
                [r["bed_height_m"] for r in rs],
                mk,
                color=col,
                ms=8,
                label=f"observed {reg}",
            )
    ax.axhline(
        threshold * outlet_diameter,
        color="tab:red",
        ls="--",
        label=f"Π_h = h/D = {threshold:g}  (h = {threshold * outlet_diameter:.3g} m)",
    )
    ax.axhline(0, color="0.6", lw=0.8)
    ax.set_xlabel("diameter ratio D/d (–)")
    ax.set_ylabel("initial bed height h above z = 0 (m)")
    ax.set_title("bed height and the Beverloo-validity threshold")
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_powders(rows: list[dict], path, *, device: bool, shipped_example: bool = False) -> Path:
    """Simulated (black squares, mean ± std over seeds) vs measured (red circles, ± std) flow
    rates per PSD (and measuring device), in g/s: device predictions via Q* when ``device``, else
    simulated kg/s. ``shipped_example``: the measurements are the shipped illustrative file, said
    on the figure itself."""
    fig, ax = plt.subplots(figsize=(6, 4.2), constrained_layout=True)
    labels = [r["label"] + (f"\n{r['device']}" if r.get("device") else "") for r in rows]
    x = np.arange(len(rows))
    scale = 1e3
    sim = [r["predicted_device_kg_s"] if device else r["flow_rate_kg_s"] for r in rows]
    sim_e = [r["predicted_device_std_kg_s"] if device else r["flow_rate_std_kg_s"] for r in rows]
    ok = [i for i, v in enumerate(sim) if v is not None]
    if ok:
        ax.errorbar(
            x[ok] - 0.08,
            [scale * sim[i] for i in ok],
            yerr=[scale * (sim_e[i] or 0) for i in ok],
            fmt="s",
            color="k",
            capsize=4,
            label="DEM (mean ± std over seeds)" + (", scaled by Q*" if device else ""),
        )
    mo = [i for i, r in enumerate(rows) if r["measured_kg_s"] is not None]
    if mo:
        ax.errorbar(
            x[mo] + 0.08,
            [scale * rows[i]["measured_kg_s"] for i in mo],
            yerr=[scale * (rows[i]["measured_std_kg_s"] or 0) for i in mo],
            fmt="o",
            color="tab:red",
            capsize=4,
            label="measured (± std)",
        )
    ax.set_xticks(x, labels)
    ax.set_xlim(-0.6, len(rows) - 0.4)
    ax.set_xlabel("particle size distribution")
    ax.set_ylabel("mass flow rate Q (g/s)")
    ax.set_title("simulated vs measured flow rate" + (" (device)" if device else ""))
    if shipped_example and mo:
        ax.text(
            0.5,
            0.5,
            "SHIPPED EXAMPLE DATA\n(illustrative, not measurements)",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=14,
            color="tab:red",
            alpha=0.35,
            rotation=20,
        )
    ax.legend(fontsize=8)
    return _save(fig, path)
