"""Analysis of finished run directories and studies (``hopperflow analyze``).

:func:`analyze_run` turns one run directory (``summary.json`` + ``timeseries.csv``, see
docs/INTERFACES.md) into a :class:`~hopperflow.analysis.records.CaseRecord`;
:class:`StudyAnalysis` does it for every finished case of a study and adds the across-case
analyses: Beverloo fits (C, Ck, Cka × particle/bulk density), the bed-height criterion, the
polydisperse comparison and Q* for every case. As in MDAnalysis, ``StudyAnalysis(...).run()``
fills one ``results`` attribute (:class:`StudyResults`). Everything stays typed
(:class:`~hopperflow.analysis.beverloo.BeverlooFit`, ``FitFailure``,
:class:`~hopperflow.analysis.criterion.CriterionResult`,
:class:`~hopperflow.analysis.experiment.PowderComparison`) until :func:`analyze` writes
``analysis.json`` from :meth:`Analysis.to_dict`.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..io.files import read_timeseries as _read_timeseries
from ..io.files import write_json  # re-exported for report.py
from .beverloo import FITS, G_PAPER, BeverlooFit, FitError, FitFailure, fit_beverloo
from .criterion import CriterionResult, bed_height_criterion, bed_numbers
from .experiment import (
    PowderComparison,
    compare_powders,
    dimensionless_flow_rate,
    read_measured_flow,
)
from .records import CaseRecord, MissingCase
from .regime import classify_discharge
from .stats import finite_or_none


class AnalysisError(ValueError):
    """A directory that cannot be analysed: the message names the file and what is missing."""


class NoDataError(AnalysisError):
    """A run whose time series has no rows: "no data" (never a regime such as clogged)."""


REDO = "rerun the same run or study command to redo it"


def read_timeseries(path: str | Path) -> dict[str, np.ndarray]:
    """timeseries.csv → {column: array}; raises AnalysisError naming the file and column."""
    return _read_timeseries(path, error=AnalysisError, advice=REDO)


def is_run_dir(path: Path) -> bool:
    from ..io.rundir import RunDirError, dir_kind

    if not ((path / "summary.json").is_file() and (path / "timeseries.csv").is_file()):
        return False
    try:
        return dir_kind(path) != "study"
    except RunDirError:  # a damaged record: the run's own files decide
        return True


def is_study_dir(path: Path) -> bool:
    """A study directory: recorded so when made (``.hopperflow.json``), or for a directory of an
    older version, one with a manifest.json (:func:`hopperflow.io.rundir.dir_kind`)."""
    from ..io.rundir import dir_kind

    return dir_kind(Path(path)) == "study" and (Path(path) / "manifest.json").is_file()


def read_scenario_toml(run_dir: Path) -> dict:
    """A run's scenario.toml as a dict ({} when it has none); AnalysisError naming the file when it
    does not parse."""
    path = Path(run_dir) / "scenario.toml"
    if not path.is_file():
        return {}
    try:
        return tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise AnalysisError(
            f"{path} is unreadable ({err}); rerun the same run command to rewrite it (a finished run's "
            "scenario.toml is restored from its fingerprint)"
        ) from None


def check_options(g: float = 9.81, k: float = 1.5, a: float = 2.5, threshold: float | None = None) -> None:
    """The analysis options within their ranges (AnalysisError naming the option): g finite in
    (0, 1000] m/s^2, k finite in [0, 100], a finite in (0, 10), threshold finite > 0."""
    import math

    def bad(name, v, allowed):
        raise AnalysisError(f"--{name} = {v!r}: allowed {allowed}")

    if not (isinstance(g, (int, float)) and math.isfinite(g) and 0 < g <= 1000):
        bad("g", g, "a finite number in (0, 1000] m/s^2 (9.81 on Earth)")
    if not (isinstance(k, (int, float)) and math.isfinite(k) and 0 <= k <= 100):
        bad("k", k, "a finite number in [0, 100]")
    if not (isinstance(a, (int, float)) and math.isfinite(a) and 0 < a < 10):
        bad("a", a, "a finite number in (0, 10) (2.5: Beverloo)")
    if threshold is not None and not (math.isfinite(threshold) and threshold > 0):
        bad("threshold", threshold, "a finite number > 0")


def fill_problem(summary: dict) -> str:
    """Why a run's bed is not the requested, settled bed ("" when it is), from summary.json:
    its ``fill_problem`` (runner.summarize), else — a summary written before it existed — the
    requested and inserted counts."""
    if summary.get("fill_problem") is not None:
        return str(summary["fill_problem"])
    req, ins = summary.get("particles_requested"), summary.get("particles_inserted")
    if req is not None and ins is not None and ins < req and not summary.get("hopper_full"):
        return f"{ins} of {req} spheres in the bed"
    return ""


def analyze_run(run_dir: str | Path, meta: dict | None = None, **regime_kwargs) -> CaseRecord:
    """One finished run → its :class:`CaseRecord` (SI units): the regime analysis recomputed from
    ``timeseries.csv`` (held typed, as ``discharge``), the bed numbers from ``summary.json``, Q*
    and the study metadata ``meta`` (label, diameter_ratio, psd_label, seed,
    psd_mean_diameter_raw_m). ``CaseRecord.to_dict()`` is its entry of analysis.json."""
    run_dir = Path(run_dir)
    if not is_run_dir(run_dir):
        raise AnalysisError(f"{run_dir}: not a finished run (needs summary.json and timeseries.csv)")
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
        if not isinstance(summary, dict):
            raise ValueError("not a JSON object")
    except (ValueError, UnicodeDecodeError) as err:
        raise AnalysisError(f"{run_dir / 'summary.json'} is unreadable ({err}); {REDO}") from None
    ts = read_timeseries(run_dir / "timeseries.csv")
    if not len(ts["time_s"]):
        raise NoDataError(f"{run_dir / 'timeseries.csv'}: no data (a header and no rows); {REDO}")
    scen = read_scenario_toml(run_dir)
    dt = scen.get("output", {}).get("sample_interval")
    if dt is None:
        t = ts["time_s"]
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    # the same call, with the same parameters, as the runner's summary.json (runner.summarize)
    reg = classify_discharge(
        ts, sample_interval=dt, clog_time=scen.get("protocol", {}).get("clog_time"), **regime_kwargs
    )
    meta = dict(meta or {})
    D = summary.get("outlet_diameter_m") or scen.get("hopper", {}).get("outlet_diameter")
    d = summary.get("particle_diameter_m") or scen.get("particles", {}).get("diameter")
    rho = summary.get("density_kg_m3") or scen.get("particles", {}).get("density")
    phi = summary.get("packing_fraction")
    h = summary.get("bed_height_m")
    n_layers, pi_h, pi_p = bed_numbers(h, D, d, phi)
    psd = scen.get("particles", {}).get("psd")
    rho_b = rho * phi if rho and phi else None
    q = reg.flow_rate_kg_s
    rec = CaseRecord(
        label=meta.get("label", run_dir.name),
        run_dir=str(run_dir),
        diameter_ratio=meta.get("diameter_ratio", D / d if D and d else None),
        psd_label=meta.get("psd_label") or ((psd.get("label") or Path(psd.get("file", "psd")).stem) if psd else None),
        polydisperse=psd is not None,
        seed=summary.get("seed", meta.get("seed")),
        engine=summary.get("engine"),
        outlet_diameter_m=D,
        particle_diameter_m=d,
        density_kg_m3=rho,
        packing_fraction=phi,
        bulk_density_kg_m3=rho_b,
        particles_requested=summary.get("particles_requested"),
        particles_inserted=summary.get("particles_inserted"),
        bed_settled=summary.get("bed_settled"),
        hopper_full=summary.get("hopper_full"),
        fill_problem=fill_problem(summary),
        bed_height_m=h,
        bed_height_above_outlet_m=summary.get("bed_height_above_outlet_m"),
        n_layers=n_layers,
        pi_h=pi_h,
        pi_p=pi_p,
        wall_time_s=summary.get("wall_time_s"),
        simulated_time_s=summary.get("simulated_time_s"),
        stop_reason=summary.get("stop_reason"),
        psd_mean_diameter_raw_m=meta.get("psd_mean_diameter_raw_m"),
        discharge=reg,
        q_star=float(dimensionless_flow_rate(q, rho_b, D)) if q is not None and rho_b else None,
        bond_number_smallest=summary.get("bond_number_smallest"),
        bond_number_median=summary.get("bond_number_median"),
    )
    from .saturation import outlet_saturation

    sat = outlet_saturation(ts, summary, scen, reg)
    if sat is not None:
        rec.outlet_saturation = sat
        rec.outlet_pressure_fraction = sat["fraction"]
    from .funnel import funnel_fields  # hall / carney: s per 50 g from the recomputed steady rate

    rec.funnel = (
        funnel_fields(
            scen.get("hopper", {}).get("shape"), reg.regime, reg.steady_flow_rate_kg_s, reg.steady_flow_rate_err_kg_s
        )
        or None
    )
    if summary.get("regime") is not None and summary["regime"] != reg.regime:
        # a summary written by another version or with other parameters: say so, never hide it
        rec.summary_regime = summary["regime"]
        rec.summary_regime_parameters = summary.get("regime_parameters")
    return rec


@dataclass
class StudyResults:
    """The results of :meth:`StudyAnalysis.run`, typed: the analysed cases, the cases without a
    usable run, the Beverloo fits by name (``"C_particle"``, ``"Ck_bulk"``, …,
    ``"C_particle_g9.8"``; a :class:`FitFailure` where a fit could not be made), the bed-height
    criterion and the powder comparison (None without polydisperse cases or measurements).
    :meth:`to_dict` is what analysis.json holds."""

    cases: list[CaseRecord] = field(default_factory=list)
    missing: list[MissingCase] = field(default_factory=list)
    beverloo: dict[str, BeverlooFit | FitFailure] = field(default_factory=dict)
    criterion: CriterionResult | None = None
    powders: PowderComparison | None = None

    def to_dict(self) -> dict:
        return {
            "cases": [c.to_dict() for c in self.cases],
            "missing": [m.to_dict() for m in self.missing],
            "beverloo": {key: fit.to_dict() for key, fit in self.beverloo.items()},
            "criterion": {} if self.criterion is None else self.criterion.to_dict(),
            "powders": None if self.powders is None else self.powders.to_dict(),
        }


@dataclass
class Analysis:
    """What :func:`analyze` returns: ``kind`` 'run' (one run directory: ``results.cases`` holds
    its one case) or 'study' (``options`` as :attr:`StudyAnalysis.options`, all of
    ``results``). :meth:`to_dict` is the content of analysis.json."""

    kind: str
    results: StudyResults
    options: dict | None = None

    @property
    def cases(self) -> list[CaseRecord]:
        return self.results.cases

    def to_dict(self) -> dict:
        if self.kind == "run":
            return {"kind": "run", "cases": [c.to_dict() for c in self.results.cases]}
        return {"kind": self.kind, "options": self.options, **self.results.to_dict()}


class StudyAnalysis:
    """All analyses of a study directory (``manifest.json`` + ``cases/<name>/``).

    measured: a measured-flow CSV (default: the study's ``measured`` entry, if any);
    g: gravity used in the fits (default 9.81; ``g=9.8`` reproduces the paper's convention);
    k, a: the fixed shape factor and exponent; criterion: 'pi_h' | 'n_layers' | 'pi_p'.
    """

    def __init__(
        self,
        study_dir: str | Path,
        *,
        measured: str | Path | None = None,
        g: float = 9.81,
        k: float = 1.5,
        a: float = 2.5,
        criterion: str = "pi_h",
        threshold: float | None = None,
        confidence: float = 0.95,
    ):
        self.study_dir = Path(study_dir)
        check_options(g, k, a, threshold)
        if not is_study_dir(self.study_dir):
            raise AnalysisError(f"{self.study_dir}: not a study directory (no manifest.json)")
        mpath = self.study_dir / "manifest.json"
        try:
            self.manifest = json.loads(mpath.read_text())
            if not isinstance(self.manifest, dict) or not isinstance(self.manifest.get("cases"), list):
                raise ValueError("no list of cases")
        except (ValueError, UnicodeDecodeError) as err:
            raise AnalysisError(
                f"{mpath} is unreadable ({err}); remove it and rerun the study command to "
                "rewrite it (finished cases are kept)"
            ) from None
        if measured is not None and not Path(measured).is_file():
            raise AnalysisError(f"--measured {measured}: no such file")
        self._measured_given = measured is not None  # a path of the caller's, not the study's
        self.measured = measured if measured is not None else self.manifest.get("measured")
        self.g, self.k, self.a = g, k, a
        self.criterion, self.threshold, self.confidence = criterion, threshold, confidence
        self.results = StudyResults()

    @property
    def options(self) -> dict:
        """The options of this analysis, as written into analysis.json (``StudyAnalysis(dir,
        **options)`` repeats it)."""
        return {
            "measured": None if self.measured is None else str(self.measured),
            "g": self.g,
            "k": self.k,
            "a": self.a,
            "criterion": self.criterion,
            "threshold": self.threshold,
            "confidence": self.confidence,
        }

    def run(self) -> StudyAnalysis:
        r = self.results
        for case in self.manifest["cases"]:
            run_dir = self.study_dir / "cases" / case["name"]
            meta = {
                "label": case["name"],
                "diameter_ratio": case.get("diameter_ratio"),
                "psd_label": case.get("psd_label"),
                "seed": case.get("seed"),
                "psd_mean_diameter_raw_m": case.get("psd_mean_diameter_raw_m"),
            }
            if is_run_dir(run_dir):
                try:  # one damaged case must not stop the analysis of the others
                    r.cases.append(analyze_run(run_dir, meta))
                except NoDataError as err:
                    r.missing.append(MissingCase(case["name"], f"no data: {err}"))
                except AnalysisError as err:
                    r.missing.append(MissingCase(case["name"], f"unreadable: {err}"))
            else:
                status = (
                    "failed"
                    if (run_dir / "error.txt").exists()
                    else ("interrupted" if (run_dir / "checkpoint.npz").exists() else "not started")
                )
                r.missing.append(MissingCase(case["name"], status))
        # every case goes to the fits and the criterion, which name the ones they leave out and why
        # (polydisperse cases included: "polydisperse cases are left out of the fit")
        every = list(r.cases)
        for density in ("particle", "bulk"):
            for fit in FITS:
                key = f"{fit}_{density}"
                try:
                    r.beverloo[key] = fit_beverloo(
                        every, fit=fit, density=density, k=self.k, a=self.a, g=self.g, confidence=self.confidence
                    )
                except FitError as err:
                    r.beverloo[key] = FitFailure(str(err), fit, density)
        if self.g != G_PAPER:  # the paper's own convention, for comparison with its C = 0.56
            try:
                r.beverloo["C_particle_g9.8"] = fit_beverloo(
                    every, fit="C", density="particle", k=self.k, a=self.a, g=G_PAPER
                )
            except FitError as err:
                r.beverloo["C_particle_g9.8"] = FitFailure(str(err))  # written as {"error": ...} only
        r.criterion = bed_height_criterion(every, quantity=self.criterion, threshold=self.threshold)
        poly = [c for c in r.cases if c.polydisperse]
        if poly or self.measured:
            measured = None
            mfile = None
            if self.measured:
                mpath = Path(self.measured)
                if not self._measured_given and not mpath.is_absolute() and not mpath.exists():
                    mpath = self.study_dir / mpath
                measured, mfile = read_measured_flow(mpath), str(mpath)
            ck = r.beverloo.get("Ck_particle")
            kfit = finite_or_none(ck.k) if isinstance(ck, BeverlooFit) else None
            r.powders = compare_powders(
                poly,
                measured,
                g=self.g,
                k=kfit if kfit is not None else self.k,
                measured_file=mfile,
                k_fitted=kfit is not None,
            )
        return self

    def analysis(self) -> Analysis:
        """The study's :class:`Analysis` (kind 'study', these options, these results)."""
        return Analysis("study", self.results, self.options)


def finished_cases(study_dir: Path, manifest: dict) -> list[str]:
    """Names of the study's cases whose run directory is finished, in manifest order."""
    return [c["name"] for c in manifest["cases"] if is_run_dir(study_dir / "cases" / c["name"])]


def analyze(path: str | Path, **kwargs) -> Analysis:
    """Analyse a run or a study directory, write ``analysis.json`` into it (from
    :meth:`Analysis.to_dict`, once everything is analysed) and return the typed
    :class:`Analysis`. A study's analysis.json records its ``options`` (measured, g, k, a,
    criterion, threshold, confidence); ``hopperflow report`` reads it rather than overwrite it
    (report.py)."""
    path = Path(path)
    if is_study_dir(path):
        out = StudyAnalysis(path, **kwargs).run().analysis()
    elif is_run_dir(path):
        out = Analysis("run", StudyResults(cases=[analyze_run(path)]))
    else:
        raise AnalysisError(
            f"{path}: neither a run directory (summary.json + timeseries.csv) nor a study directory (manifest.json)"
        )
    write_json(path / "analysis.json", out.to_dict())
    if out.kind == "run":
        from ..io.rundir import note_files

        note_files(path, ["analysis.json"])  # the run's own file (--fresh removes it with the run)
    return out
