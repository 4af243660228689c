"""The user journeys of issue 21, reproduced at small size as a new user meets them: real runs of
the native engine through the ``hopperflow`` command (``run``, ``study``, ``analyze``), then what
the user reads (the terminal, summary.json, timeseries.csv, analysis.json, the Q(t) figure).

- the narrowed production hopper (D = 30 mm, 2000 glass spheres of 5–7.5 mm, 0.01 s samples
  holding ~7 spheres each): steady, its Q the slope of M(t) within its error, and the bins said
  to be too small for the particle mass (it was called "decaying");
- the partial last bin of that run (the run ends 1 ms after the last full sample): not drawn in
  Q(t) and not a sample (it was drawn as a drop to Q = 0);
- a study of two D/d cases and one powder: the C fit has 1 degree of freedom and its 95 %
  interval, the C, k fit "not enough cases", the powder named as left out (a two-point C, k fit
  was reported with no warning, the powder dropped unnamed);
- ``analyze --measured`` with one PSD label for a Hall and a Carney funnel: a duplicate refused
  naming both lines, a ``device`` column keeping both (the second row replaced the first);
- a funnel (a 60° cone, its bed below the cone–cylinder junction): Π_h "not applicable", never
  negative (it was −1.2); the shipped ``hall`` funnel the same.

The measured flow times below are test inputs written by this file, not measurements. Every
check goes through interfaces that existed before the fixes (the command, the files' keys), so
that on the code before them each test fails for its journey's reason (docs/analysis.md).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

pytestmark = pytest.mark.slow

T_975_1DOF = math.tan(math.pi * (0.975 - 0.5))  # Student t(0.975, 1 dof) = tan(0.475 π) = 12.706 (Cauchy)


def hopperflow(*args) -> tuple[int, str]:
    """``hopperflow ARGS`` in this process (one numba compile for the whole file)."""
    from hopperflow.cli import app

    r = CliRunner().invoke(app, [str(a) for a in args], catch_exceptions=False)
    return r.exit_code, r.output


def read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


# A user's scenario file: every field written out (no preset), so that the same file means the
# same run before and after the fixes.
SCENARIO = """\
name = "{name}"
[hopper]
cylinder_radius = {R}
cylinder_height = {H}
cone_height = {Hc}
outlet_diameter = {D}
outlet_length = {L}
box_margin = {margin}
[particles]
count = {n}
{diameter}density = {rho}
{psd}
[material]
youngs_modulus = {E}
poisson_ratio = 0.33
restitution = 0.5
friction = 0.5
[contact]
law = "hertz_mindlin"
[protocol]
timestep = "auto"
fill_time = {fill}
run_time = {run}
stop_when_empty = true
clog_time = {clog}
seed = 12345
[output]
sample_interval = {dt}
checkpoint_interval = 30.0
"""


class FigureSpy:
    """Records the Q(t) curves (lines labelled "Q(t)…" or "…binned Q(t)") of every figure saved."""

    def __init__(self):
        self.curves: dict[str, list[np.ndarray]] = {}

    def __call__(self, original):
        spy = self

        def savefig(fig, fname, *a, **kw):
            spy.curves[Path(str(fname)).name] = [
                line.get_xydata().copy()
                for ax in fig.axes
                for line in ax.get_lines()
                if str(line.get_label()).startswith("Q(t)") or str(line.get_label()).endswith("binned Q(t)")
            ]
            return original(fig, fname, *a, **kw)

        return savefig


# ---------------------------------------------------------------- the narrowed production hopper

# D = 30 mm, R = 50 mm, the paper's 36.9° cone; 2000 glass spheres of 5–7.5 mm (one sieve class),
# a reduced Young's modulus (1 MPa) for the time step; 0.01 s samples: ~7 spheres per bin (the
# user's 0.02 s bins held 3–8 spheres of 0.66 g). run_time = 0.5 s is not a whole number of sample
# intervals of 178 steps of Δt = 5.6e-5 s: the record ends with a partial bin, as the user's did.
NARROWED = dict(
    name="narrowed",
    R=0.05,
    H=0.12,
    Hc=0.04667,
    D=0.03,
    L=0.01,
    margin=0.01,
    n=2000,
    diameter="diameter = 0.00625\n",
    rho=2500.0,
    E=1.0e6,
    fill=0.3,
    run=0.5,
    clog=0.2,
    dt=0.01,
)


@pytest.fixture(scope="module")
def narrowed(tmp_path_factory):
    """``hopperflow run narrowed.toml``: its directory, terminal output and the figures' Q(t)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    base = tmp_path_factory.mktemp("narrowed")
    (base / "glass_5-7.5mm.csv").write_text("lower,upper,mass_fraction\n5,7.5,1.0\n")
    psd = f'[particles.psd]\nkind = "sieve"\nfile = "{base / "glass_5-7.5mm.csv"}"\nunit = "mm"\nscale = 1.0'
    (base / "narrowed.toml").write_text(SCENARIO.format(psd=psd, **NARROWED))
    spy = FigureSpy()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Figure, "savefig", spy(Figure.savefig))
        code, out = hopperflow("run", base / "narrowed.toml", "--out", base / "run")
    assert code == 0, out
    return base / "run", out, spy.curves


def test_narrowed_hopper_steady_discharge_is_steady_with_the_slope_of_M(narrowed):
    """M(t) is a straight line; binned Q jumps ±40 % from counting alone (7 spheres per bin).
    Before: "decaying, τ = …" and no steady Q."""
    run, out, _ = narrowed
    sm = json.loads((run / "summary.json").read_text())
    ts = read_csv(run / "timeseries.csv")
    t, m = ts["time_s"], ts["discharged_mass_kg"]
    dt_s = NARROWED["dt"]
    full = np.concatenate([[True], np.diff(t) >= 0.999 * np.median(np.diff(t))])  # complete rows
    flow = full & (t >= t[np.argmax(m > 0)])  # from the first discharged sphere
    slope, _ = np.polyfit(t[flow], m[flow], 1)  # the linear fit of M(t), kg/s
    n_out = sm["particles_inserted"] - ts["particles_in_hopper"][-1]
    per_bin = slope * dt_s / (m[-1] / n_out)  # spheres per sample
    assert per_bin < 10, f"not the journey: {per_bin:.1f} spheres per bin"
    assert sm["regime"] == "steady", (
        f"a steady discharge (M(t) linear, slope {slope:.4g} kg/s, {per_bin:.1f} spheres per "
        f"{dt_s} s bin) was called {sm['regime']!r}: {sm.get('reason')}; τ = {sm.get('decay_time_s')}"
    )
    q, err = sm["steady_flow_rate_kg_s"], sm["steady_flow_rate_err_kg_s"]
    assert abs(q - slope) < 2 * err and err < 0.1 * q, (q, err, slope)
    # counting error of a Poisson stream: σ_Q ≥ √N m̄ / T over the window
    assert err >= 0.9 * math.sqrt(n_out) * (m[-1] / n_out) / t[full][-1]
    # the bin too small for the particle mass is said, with the number of spheres in it
    assert "spheres on average (fewer than 10)" in sm["reason"] and "merged 2 at a time" in sm["reason"]
    assert sm["counting"]["spheres_per_sample"] == pytest.approx(per_bin, rel=0.05)
    # and the terminal says it, not only summary.json
    assert "regime steady" in out and "note: the 0.01 s bins held" in out and "fewer than 10" in out, out
    # analyze makes the same call
    code, text = hopperflow("analyze", run)
    assert code == 0, text
    case = json.loads((run / "analysis.json").read_text())["cases"][0]
    assert case["regime"] == "steady" and case["steady_flow_rate_kg_s"] == pytest.approx(q)


def test_partial_last_bin_is_not_drawn_nor_a_sample(narrowed, tmp_path):
    """The run ends 1 ms after its last full sample: that bin held no sphere or one, and Q(t)
    ended with a false drop (or spike). Before: drawn in flow_rate.png and in the report.
    timeseries.csv keeps the row (M and the spheres left at the end of the run, a record)."""
    run, _, curves = narrowed
    ts = read_csv(run / "timeseries.csv")
    t = ts["time_s"]
    w = np.diff(t)
    assert w[-1] < 0.5 * np.median(w), f"not the journey: the last bin is {w[-1]:.3g} s of {np.median(w):.3g} s"
    (q_curve,) = curves["flow_rate.png"]
    drawn_t = q_curve[:, 0]
    assert drawn_t.max() < t[-1] - 0.5 * w[-1], (
        f"flow_rate.png draws the partial last bin ({w[-1] * 1e3:.2f} ms at t = {t[-1]:.5f} s, "
        f"Q = {ts['flow_rate_kg_s'][-1]:.3g} kg/s)"
    )
    assert len(drawn_t) == len(t) - 1  # every complete row, nothing else
    # the report's Q(t) of the run (bin mid-times): nothing past the last full sample either
    from matplotlib.figure import Figure

    spy = FigureSpy()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Figure, "savefig", spy(Figure.savefig))
        code, out = hopperflow("report", run, "--out", tmp_path / "report")
    assert code == 0, out
    (q_report,) = spy.curves["flow_rate_cases.png"]
    assert q_report[:, 0].max() < t[-2], (
        f"the report's Q(t) draws the partial last bin ({w[-1] * 1e3:.2f} ms ending at t = {t[-1]:.5f} s, "
        f"Q = {q_report[-1, 1]:.3g} kg/s)"
    )
    sm = json.loads((run / "summary.json").read_text())
    assert "is partial: not a sample" in sm["reason"]
    assert sm["counting"]["samples"] * sm["counting"]["bins_merged"] <= len(t) - 1


def test_outlet_pressure_figure_leaves_out_the_partial_bin_too(narrowed, tmp_path):
    """The fields' Q(t)–p_outlet(t) figure (a run with ``output.fields``) draws the same record: the
    run's timeseries.csv with a p_outlet_Pa column. Not a journey of the issue (the figure came
    later); it drew the partial last bin on main until this file."""
    from matplotlib.figure import Figure

    from hopperflow.present.plot_fields import plot_outlet_pressure

    run, _, _ = narrowed
    lines = (run / "timeseries.csv").read_text().splitlines()
    (tmp_path / "timeseries.csv").write_text(
        "\n".join([lines[0] + ",p_outlet_Pa"] + [ln + ",0.0" for ln in lines[1:]]) + "\n"
    )
    t = read_csv(tmp_path / "timeseries.csv")["time_s"]
    spy = FigureSpy()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Figure, "savefig", spy(Figure.savefig))
        plot_outlet_pressure(tmp_path, tmp_path / "outlet_pressure.png")
    (q_curve,) = spy.curves["outlet_pressure.png"]
    assert len(q_curve) == len(t) - 1 and q_curve[:, 0].max() == pytest.approx(t[-2])


# ---------------------------------------------------------------- a small study: two D/d cases and a powder

# quick-like hopper (D = 0.7 m, the paper's cone), 800 spheres, D/d = 5 and 7 and a 32–75 µm sieve
# cut scaled to D/d_mean = 7
BASE = dict(
    name="small",
    R=1.0,
    H=2.0,
    Hc=0.8666666666666667,
    D=0.7,
    L=0.2,
    margin=0.1,
    n=800,
    diameter="",  # the study's D/d series sets d = D/(D/d): a base that sets it is refused
    rho=3000.0,
    psd="",
    E=7.1e7,
    fill=1.0,
    run=0.6,
    clog=1.0,
    dt=0.05,
)
STUDY = """\
name = "two-point"
base = "{base}"
diameter_ratios = [5, 7]

[[psd]]
label = "32-75um"
file = "psd_32-75um.csv"
unit = "um"
diameter_ratio = 7
seeds = [1]
"""
MEASURED_HEAD = "# test inputs, not measurements\nlabel,mean,std,unit,orifice_diameter_m,bulk_density_kg_m3"
HALL = "32-75um,18.2,0.5,s/50g,0.00254,1690"  # Hall funnel, 2.54 mm
CARNEY = "32-75um,7.9,0.3,s/50g,0.00508,1690"  # Carney funnel, 5.08 mm


@pytest.fixture(scope="module")
def small_study(tmp_path_factory):
    """``hopperflow study`` then ``hopperflow analyze``: the directory, analysis.json as analyze
    wrote it, and analyze's text."""
    base = tmp_path_factory.mktemp("study")
    (base / "small.toml").write_text(SCENARIO.format(**BASE))
    (base / "two-point.toml").write_text(STUDY.format(base=base / "small.toml"))
    code, out = hopperflow("study", base / "two-point.toml", "--out", base / "s", "--no-progress")
    assert code == 0, out
    code, text = hopperflow("analyze", base / "s", "--wide")
    assert code == 0, text
    return base / "s", json.loads((base / "s" / "analysis.json").read_text()), text


def test_two_point_fit_says_what_it_is(small_study):
    """Two steady D/d cases: a C fit has 1 degree of freedom and a 95 % interval 12.7 σ wide on
    each side; a C, k fit has none. Before: the C, k "fit" was reported with no warning, and the
    powder was left out unnamed."""
    _, an, text = small_study
    cases = {c["label"]: c for c in an["cases"]}
    bev = an["beverloo"]
    ck = bev["Ck_particle"]
    assert "not enough cases" in (ck.get("error") or ""), (
        f"a C, k fit through {len(ck.get('residuals', []))} cases reported as a fit, no warning: "
        f"{ck.get('description') or ck}"
    )
    assert "got 2 (Dd5, Dd7" in ck["error"]
    assert {cases["Dd5"]["regime"], cases["Dd7"]["regime"]} == {"steady"}
    fit = bev["C_particle"]
    assert fit["dof"] == 1 and fit["n_cases"] == 2
    C = fit["params"]["C"]
    assert C["ci_high"] - C["value"] == pytest.approx(T_975_1DOF * C["stderr"], rel=1e-6)
    assert C["value"] - C["ci_low"] == pytest.approx(T_975_1DOF * C["stderr"], rel=1e-6)
    # the C of the two cases: weighted least squares of Q_i = C f_i, f = ρ √g (D − 1.5 d)^2.5
    f = [3000.0 * math.sqrt(9.81) * (0.7 - 1.5 * 0.7 / x) ** 2.5 for x in (5, 7)]
    q = [cases[k]["steady_flow_rate_kg_s"] for k in ("Dd5", "Dd7")]
    s = [cases[k]["steady_flow_rate_err_kg_s"] for k in ("Dd5", "Dd7")]
    c_wls = sum(fi * qi / si**2 for fi, qi, si in zip(f, q, s)) / sum(fi**2 / si**2 for fi, si in zip(f, s))
    assert C["value"] == pytest.approx(c_wls, rel=1e-6)
    flat = " ".join(text.split())
    assert f"[95 % CI {C['ci_low']:.4g}, {C['ci_high']:.4g}]" in flat
    assert "1 dof" in flat and "not enough cases" in flat
    # the powder is named with its reason, in the fit and in the criterion
    excluded = {e["label"]: e["reason"] for e in fit["excluded"]}
    assert "polydisperse" in excluded.get("psd-32-75um-s1", ""), f"the powder left out unnamed: {fit['excluded']}"
    cr = an["criterion"]
    assert "psd-32-75um-s1" in cr["summary"] and "judged" in cr["summary"]
    assert cr["n_tested"] == sum(r["pi_h"] is not None for r in cr["rows"])


def test_duplicate_measured_label_refused_and_devices_kept_apart(small_study, tmp_path):
    """A Carney funnel row below the Hall one for the same PSD label. Before: accepted, and the
    second row silently replaced the first."""
    study, _, _ = small_study
    dup = tmp_path / "my_flow.csv"
    dup.write_text(f"{MEASURED_HEAD}\n{HALL}\n{CARNEY}\n")
    code, out = hopperflow("analyze", study, "--measured", dup)
    rows = json.loads((study / "analysis.json").read_text())["powders"]["rows"] if code == 0 else []
    assert code == 2, (
        f"a second row for label 32-75um was accepted (exit {code}); compared: "
        f"{[(r['label'], r.get('measured_kg_s')) for r in rows]} (Hall: {0.05 / 18.2:.4g} kg/s, "
        f"Carney: {0.05 / 7.9:.4g} kg/s)"
    )
    flat = " ".join(out.split())
    assert "line 4" in flat and "line 3" in flat and "32-75um" in flat and "device" in flat, out
    # one label, two devices
    dev = tmp_path / "my_devices.csv"
    dev.write_text(f"{MEASURED_HEAD},device\n{HALL},Hall\n{CARNEY},Carney\n")
    code, out = hopperflow("analyze", study, "--measured", dev)
    assert code == 0, out
    rows = [r for r in json.loads((study / "analysis.json").read_text())["powders"]["rows"] if r["label"] == "32-75um"]
    got = {r.get("device"): r["measured_kg_s"] for r in rows}
    assert got == {"Hall": pytest.approx(0.05 / 18.2), "Carney": pytest.approx(0.05 / 7.9)}, rows
    assert rows[0]["flow_rate_kg_s"] == rows[1]["flow_rate_kg_s"]  # the same simulated powder
    hall, carney = sorted(rows, key=lambda r: r["device"] != "Hall")
    assert carney["predicted_device_kg_s"] > hall["predicted_device_kg_s"]  # the wider orifice


# ---------------------------------------------------------------- a funnel

# a 60° funnel (cone half-angle 30°: cone height (R − D/2)/tan 30°) with a short collar to pour
# into; 400 spheres of 0.1 m settle in the cone, well below the cone–cylinder junction
FUNNEL = dict(
    BASE,
    name="funnel",
    H=0.4,
    Hc=round((1.0 - 0.25) / math.tan(math.radians(30.0)), 4),
    D=0.5,
    L=0.1,
    n=400,
    diameter="diameter = 0.1\n",
    run=0.1,
)


def test_funnel_pi_h_not_applicable_never_negative(tmp_path):
    """The paper's h is measured above the cone–cylinder junction: a funnel's bed ends in the cone,
    h < 0. Before: Π_h = h/D < 0, judged like any other."""
    (tmp_path / "funnel.toml").write_text(SCENARIO.format(**FUNNEL))
    code, out = hopperflow("run", tmp_path / "funnel.toml", "--out", tmp_path / "run")
    assert code == 0, out
    sm = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert sm["bed_height_m"] < 0 and sm["particles_inserted"] == FUNNEL["n"], "not the journey"
    assert sm["pi_h"] is None, f"the funnel's Π_h = {sm['pi_h']:.3g} (h = {sm['bed_height_m']:.3g} m), nothing said"
    assert sm["n_layers"] is None and sm["pi_p"] is None
    h_out = sm["bed_height_above_outlet_m"]
    assert 0 < h_out < FUNNEL["Hc"] + FUNNEL["L"]
    assert "Pi_h not applicable" in out
    code, text = hopperflow("analyze", tmp_path / "run")
    assert code == 0, text
    case = json.loads((tmp_path / "run" / "analysis.json").read_text())["cases"][0]
    assert case["pi_h"] is None and case["n_layers"] is None
    from hopperflow.analysis import bed_height_criterion

    row = bed_height_criterion([case]).rows[0]
    assert row.pi_h is None and row.predicted is None and row.note.startswith("not applicable")
    # the shipped Hall funnel (hopper.shape = "hall", a vessel that came after the fixes) the same
    code, out = hopperflow(
        "run",
        "hall",
        "--out",
        tmp_path / "hall",
        "--set",
        "particles.count=300",
        "--set",
        "protocol.run_time=0.02",
        "--set",
        "protocol.max_fill_time=0.1",
    )
    assert code == 0, out
    sm = json.loads((tmp_path / "hall" / "summary.json").read_text())
    assert sm["bed_height_m"] < 0 < sm["bed_height_above_outlet_m"]
    assert sm["pi_h"] is None and sm["n_layers"] is None and "Pi_h not applicable" in out
