"""Studies: a base scenario × what varies, run case by case, resumable (docs/spec.md §2, §7; docs/study.md).

A study is a TOML file (or a preset: ``paper``, ``paper-mini``, ``powders``)::

    name = "my-study"
    base = "paper-mini"                 # preset name or scenario TOML path; or a [base] table
    set = { "protocol.run_time" = 30 }  # dotted-key overrides of the base (or a list "a.b=v")
    seeds = [12345]                     # seeds of the D/d series (default: the base's seed)
    diameter_ratios = [5, 8, 10]        # D/d series at fixed N: d = D / (D/d)
    measured = "my_flow.csv"            # your measured flow rates (examples/measured_flow_template.csv)

    [[psd]]                             # polydisperse cases, one per PSD × seed
    label = "20-75um"
    file = "psd_20-75um.csv"            # relative to the study file, or a shipped example name
    unit = "um"
    diameter_ratio = 10                 # D / d_mean: the PSD is scaled (scale = "auto")
    seeds = [1, 2, 3]

    [[case]]                            # any other case: name + dotted-key overrides
    name = "mu0.76"
    set = { "material.friction" = 0.76 }

    [vary]                              # optional: every case above × each value listed
    "material.restitution" = [0.3, 0.6]

Layout of a study directory: ``study.toml`` (the study, resolved), ``manifest.json`` (every
case with its fully resolved scenario; both written atomically once, before any case runs) and
``cases/<case-name>/`` (a run directory each, written by :func:`hopperflow.workflows.runner.run_scenario`).
A case is finished when its ``summary.json`` exists (the runner writes it atomically); an
interrupted case resumes from its ``checkpoint.npz``. Nothing else holds state, so killing the
study at any moment and rerunning the same command neither loses nor double-counts a case. A
rerun whose definition differs from the manifest is refused (use another ``--out``).
"""

from __future__ import annotations

import copy
import json
import math
import os
import re
import time
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import tomli_w

from ..io.files import atomic_write_text
from ..model.scenario import PRESETS, ScenarioError, apply_overrides, from_dict, preset_dict

STUDY_PRESETS = {"paper": "study-paper.toml", "paper-mini": "study-paper-mini.toml", "powders": "study-powders.toml"}
ENGINES = ("native", "gpu", "lammps")
INSERT_PACKING = 0.6  # packing fraction assumed for the "fits in the hopper" estimate

# Throughput of each engine in particle-steps per second, for --dry-run and the ETA; where each
# figure comes from is in THROUGHPUT_SOURCE. This VM's speed drifts by up to 2× (docs/benchmarks.md),
# so an ETA is good to that factor.
THROUGHPUT_PARTICLE_STEPS_PER_S = {"native": 9.5e6, "gpu": 3.0e7, "lammps": 2.7e6}
THROUGHPUT_SOURCE = {
    "native": "measured: benchmarks/bench_native.py, hertz_history, 24 000 spheres discharging, "
    "2 cores, the lowest of three runs at 09:00 on 2026-12-13 (docs/benchmarks.md)",
    "gpu": "provisional estimate (one GPU), not measured: benchmarks/gpu_check.sh has not run on a "
    "device yet (docs/gpu.md)",
    "lammps": "measured per MPI rank: benchmarks/bench_lammps.py, 1 rank, hertz_history, "
    "24 000 spheres (docs/lammps.md, 2026-12-13 09:17)",
}
# what benchmarks/gpu_check.sh writes on a device (docs/gpu.md); until it exists the gpu figure above
# stays "provisional"
GPU_SPEED_FILE = Path(__file__).resolve().parents[3] / "benchmarks" / "gpu_speed.json"  # the source tree's


def gpu_speed_from_file(path: Path = GPU_SPEED_FILE) -> tuple[float, str] | None:
    """The GPU engine's measured particle-steps/s and where it comes from, read from ``path``
    (benchmarks/gpu_speed.json, written by benchmarks/gpu_check.sh on a device); None when the
    file is missing or unreadable, has no positive speed, or came from numba's CUDA simulator."""
    try:
        d = json.loads(Path(path).read_text())
        thr = float(d["particle_steps_per_s"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if d.get("simulator") or not (math.isfinite(thr) and thr > 0):
        return None
    return thr, (
        f"measured on {d.get('device')}, {d.get('measured_utc')}: {d.get('source')} "
        f"({Path(path).name}, written by {d.get('command')})"
    )


if (_gpu_measured := gpu_speed_from_file()) is not None:
    THROUGHPUT_PARTICLE_STEPS_PER_S["gpu"], THROUGHPUT_SOURCE["gpu"] = _gpu_measured


class StudyError(ValueError):
    """Bad study input: the message names the file, the line (where known) and the field."""


@dataclass
class Case:
    """One case: its directory name, what makes it a case, and its resolved scenario (dict)."""

    name: str
    kind: str  # "series" | "psd" | "custom"
    scenario: dict
    diameter_ratio: float | None = None
    psd_label: str | None = None
    seed: int | None = None
    overrides: dict = field(default_factory=dict)
    psd_mean_diameter_raw_m: float | None = None

    def to_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items()}


@dataclass
class Study:
    name: str
    source: str
    definition: dict
    cases: list[Case]
    measured: str | None = None

    def case(self, name: str) -> Case:
        return next(c for c in self.cases if c.name == name)


# --------------------------------------------------------------------------- loading


def _line_of(text: str, key: str) -> int | None:
    pat = re.compile(rf'^\s*(\[\[?)?\s*"?{re.escape(key)}"?\s*(\]\]?|=)')
    for i, ln in enumerate(text.splitlines(), 1):
        if pat.match(ln):
            return i
    return None


def _where(source: str, text: str, key: str) -> str:
    ln = _line_of(text, key)
    return f"{source}, line {ln}" if ln else source


def _set_dotted(data: dict, key: str, value: Any, source: str) -> None:
    from ..model.scenario import set_dotted

    try:
        set_dotted(data, [p for p in key.split(".") if p], value)
    except ValueError as err:
        raise StudyError(f"{source}: override '{key}': {err}") from None


def _apply(data: dict, overrides, source: str) -> dict:
    if overrides is None:
        return data
    if isinstance(overrides, dict):
        flat = _flatten(overrides)
        for k, v in flat.items():
            _set_dotted(data, k, v, source)
        return data
    if isinstance(overrides, list):
        try:
            return apply_overrides(data, [str(x) for x in overrides])
        except ScenarioError as err:
            raise StudyError(f"{source}: {err}") from None
    raise StudyError(f"{source}: field 'set' must be a table of dotted keys or a list of 'a.b=v'")


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not (key.endswith("psd") and "kind" in v):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _fmt(x: float) -> str:
    return f"{x:g}"


def load_study_text(spec: str | Path) -> tuple[dict, str, str, Path | None]:
    """(parsed TOML, raw text, source name, directory for relative paths) of a study preset/file."""
    spec = str(spec)
    if spec in STUDY_PRESETS:
        text = resources.files("hopperflow.presets").joinpath(STUDY_PRESETS[spec]).read_text()
        source, base_dir = f"study preset '{spec}'", None
    else:
        path = Path(spec)
        if not path.is_file():
            raise StudyError(f"study '{spec}' is neither a preset ({', '.join(STUDY_PRESETS)}) nor a TOML file")
        try:
            text = path.read_text()
        except UnicodeDecodeError as err:
            raise StudyError(f"{path}: not a UTF-8 text file ({err.reason} at byte {err.start})") from None
        source, base_dir = str(path), path.resolve().parent
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise StudyError(f"{source}: not valid TOML: {err}") from None
    return data, text, source, base_dir


def _resolve_file(name: str, base_dir: Path | None) -> str:
    p = Path(name)
    if p.is_absolute() and p.is_file():
        return str(p)
    for cand in ([base_dir / p] if base_dir else []) + [Path.cwd() / p]:
        if cand.is_file():
            return str(cand.resolve())
    from ..model.psd import PSDError, resolve_file

    try:
        return str(resolve_file(name))
    except PSDError:
        return name  # left for the scenario/PSD validation to report


KNOWN_KEYS = {"name", "base", "set", "seeds", "diameter_ratios", "measured", "psd", "case", "vary", "description"}


@dataclass(frozen=True)
class _StudySource:
    """A study definition as read (:func:`load_study_text`): the parsed TOML, its text, its name for
    messages and the directory its relative paths are read from."""

    data: dict
    text: str
    source: str
    base_dir: Path | None

    def where(self, key: str) -> str:
        """The source and the line that sets ``key`` (for error messages)."""
        return _where(self.source, self.text, key)


@dataclass(frozen=True)
class _StudyBase:
    """The study's base scenario: the dict every case starts from (``set`` applied), the fields the
    user set (dotted key → (value, where)), the outlet diameter D (m) and the seeds."""

    data: dict
    user_fields: dict
    outlet_diameter: float
    seeds: list


def load_study(spec: str | Path, *, engine: str | None = None) -> Study:
    """Resolve a study preset or TOML file into its cases (every scenario validated).

    The steps, in order: the known fields, the base scenario (:func:`_study_base`), the cases of
    the D/d series, of each [[psd]] table and of each [[case]] table, each crossed with ``vary``,
    the names checked, every case's scenario validated, the measured-flow file found."""
    study_file = _StudySource(*load_study_text(spec))
    data, source = study_file.data, study_file.source
    _check_study_fields(study_file)
    name = str(data.get("name", Path(str(spec)).stem))
    base = _study_base(study_file, engine)
    cases: list[Case] = []
    _add_series_cases(cases, study_file, base)
    _add_psd_cases(cases, study_file, base)
    _add_custom_cases(cases, study_file, base)
    cases = _vary_cases(cases, study_file)
    if not cases:
        raise StudyError(
            f"{source}: the study lists no cases: give a non-empty field 'diameter_ratios', "
            "a [[psd]] table or a [[case]] table"
        )
    _check_case_names(name, cases, study_file)
    _validate_case_scenarios(name, cases, source)
    measured = _measured_path(data.get("measured"), study_file.base_dir)
    definition = {k: v for k, v in data.items()}
    definition["engine_override"] = engine
    return Study(name, source, definition, cases, measured)


def _check_study_fields(study_file: _StudySource) -> None:
    """An unknown top-level field is an error naming it, its line and the allowed fields."""
    unknown = sorted(set(study_file.data) - KNOWN_KEYS)
    if unknown:
        raise StudyError(
            f"{study_file.where(unknown[0])}: unknown field '{unknown[0]}' (allowed: {', '.join(sorted(KNOWN_KEYS))})"
        )


def _base_scenario_data(study_file: _StudySource) -> tuple[Any, dict]:
    """(the ``base`` field as the user's fields read it, the base scenario's dict): ``base`` is a
    preset name, a scenario TOML (relative to the study file) or a [base] table (with ``preset``)."""
    base = study_file.data.get("base")
    source, where = study_file.source, study_file.where("base")
    if base is None:
        raise StudyError(f"{source}: missing field 'base' (a preset name, a scenario TOML or a [base] table)")
    if isinstance(base, str):
        if base in PRESETS:
            return base, preset_dict(base)
        base_path = Path(base)
        if not base_path.is_absolute() and study_file.base_dir is not None:
            base_path = study_file.base_dir / base_path
        if not base_path.is_file():
            raise StudyError(f"{where}: field 'base' = {base!r} is neither a preset ({', '.join(PRESETS)}) nor a file")
        try:
            base_data = tomllib.loads(base_path.read_text())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
            raise StudyError(f"{where}: the base scenario {base_path} is unreadable ({err})") from None
        return {"__file__": str(base_path), **copy.deepcopy(base_data)}, base_data
    if isinstance(base, dict):
        base = copy.deepcopy(base)
        preset = base.pop("preset", None)
        base_data = preset_dict(preset) if preset else {}
        _deep_merge(base_data, base)
        return base, base_data
    raise StudyError(f"{where}: field 'base' must be a string or a table")


def _study_base(study_file: _StudySource, engine: str | None) -> _StudyBase:
    """The base scenario with the study's ``set`` and the ``--engine`` override applied, validated;
    with the user's fields, the outlet diameter and the seeds (default: the base's seed)."""
    data, source = study_file.data, study_file.source
    base, base_data = _base_scenario_data(study_file)
    user_fields = _user_fields(base, base_data, data.get("set"))  # the fields the user set, by key
    base_data = _apply(copy.deepcopy(base_data), data.get("set"), source)
    if engine is not None:
        if engine not in ENGINES:
            raise StudyError(f"--engine {engine!r}: expected one of {', '.join(ENGINES)}")
        base_data.setdefault("engine", {})["name"] = engine
    try:
        base_scenario = from_dict(copy.deepcopy(base_data), f"{source}: base")
    except ScenarioError as err:
        raise StudyError(str(err)) from None
    seeds = data.get("seeds", [base_scenario.protocol.seed])
    if not isinstance(seeds, list) or not all(isinstance(s, int) and s >= 0 for s in seeds) or not seeds:
        raise StudyError(f"{study_file.where('seeds')}: field 'seeds' must be a non-empty list of integers ≥ 0")
    return _StudyBase(base_data, user_fields, base_scenario.hopper.outlet_diameter, seeds)


def _add_series_cases(cases: list[Case], study_file: _StudySource, base: _StudyBase) -> None:
    """The D/d series: one monodisperse case per ratio and seed, d = D / (D/d)."""
    source = study_file.source
    ratios = study_file.data.get("diameter_ratios", [])
    if ratios:  # the series' own rule: d = D / (D/d), monodisperse
        for key in ("particles.diameter", "particles.psd"):
            _refuse_user_field(
                base.user_fields, key, f"'diameter_ratios' = {ratios} (the D/d series sets d = D/(D/d) and no PSD)"
            )
    if not isinstance(ratios, list):
        raise StudyError(f"{study_file.where('diameter_ratios')}: field 'diameter_ratios' must be a list")
    for ratio in ratios:
        if not isinstance(ratio, (int, float)) or ratio <= 1:
            raise StudyError(
                f"{study_file.where('diameter_ratios')}: field 'diameter_ratios' "
                f"value {ratio!r}: D/d must be a number > 1"
            )
        for seed in base.seeds:
            case_name = f"Dd{_fmt(ratio)}" + (f"-s{seed}" if len(base.seeds) > 1 else "")
            overrides = {"particles.diameter": base.outlet_diameter / ratio, "protocol.seed": seed}
            scenario = copy.deepcopy(base.data)
            scenario.get("particles", {}).pop("psd", None)
            cases.append(
                Case(case_name, "series", _apply(scenario, overrides, source), float(ratio), None, seed, overrides)
            )


def _add_psd_cases(cases: list[Case], study_file: _StudySource, base: _StudyBase) -> None:
    """The [[psd]] tables: one case per table and seed, the PSD scaled to d_mean = D / diameter_ratio;
    each case records the raw (unscaled) mean diameter of its PSD."""
    psds = study_file.data.get("psd", [])
    if not isinstance(psds, list):
        raise StudyError(f"{study_file.where('psd')}: field 'psd' must be an array of tables [[psd]]")
    for index, table in enumerate(psds):
        _add_psd_table_cases(cases, study_file, base, index, table)


def _psd_table_fields(study_file: _StudySource, base: _StudyBase, index: int, table) -> tuple[dict, str, float, list]:
    """One [[psd]] table checked against the fields the user set: (the PSD's fields with
    ``scale = 'auto'`` and its label, the label, D/d_mean, the seeds)."""
    where = study_file.where("psd")
    if not isinstance(table, dict):
        raise StudyError(f"{where}: [[psd]] #{index + 1} must be a table")
    psd = dict(table)
    label = psd.pop("label", None)
    ratio = psd.pop("diameter_ratio", None)
    seeds = psd.pop("seeds", base.seeds)
    if not label:
        raise StudyError(f"{where}: [[psd]] #{index + 1}: missing field 'label'")
    if not isinstance(ratio, (int, float)) or ratio <= 1:
        raise StudyError(f"{where}: [[psd]] '{label}': field 'diameter_ratio' (D/d_mean > 1) is required")
    if psd.get("file"):
        psd["file"] = _resolve_file(psd["file"], study_file.base_dir)
    rule = f"[[psd]] '{label}': diameter_ratio = {ratio:g} (sets d_mean = D/{ratio:g}, particles.psd.scale = 'auto')"
    user_fields = base.user_fields
    _refuse_user_field(user_fields, "particles.diameter", rule)
    # the user's own particles.psd fields stay; one the [[psd]] table sets differently is an error
    table_sets = {"kind": "sieve", **psd, "label": label}  # what the [[psd]] table sets
    for key, (val, where_set) in user_fields.items():
        sub = key.removeprefix("particles.psd.")
        mine = _resolve_file(val, study_file.base_dir) if sub == "file" and isinstance(val, str) else val
        if sub != key and sub in table_sets and table_sets[sub] != mine:
            raise StudyError(
                f"{where}: [[psd]] '{label}' sets {sub} = {table_sets[sub]!r}, but particles.psd.{sub} = {val!r} "
                f"is set in {where_set}; remove one"
            )
    psd = {
        **{k.removeprefix("particles.psd."): v for k, (v, _) in user_fields.items() if k.startswith("particles.psd.")},
        **psd,
    }
    scale = psd.get("scale", "auto")
    if scale != "auto":  # the diameter ratio needs the PSD scaled to d_mean = D / ratio
        origin = user_fields.get("particles.psd.scale", (None, f"the [[psd]] table '{label}'"))[1]
        raise StudyError(
            f"{where}: {rule} conflicts with particles.psd.scale = {scale!r} set in {origin}; "
            "remove one (a study never changes a field you set)"
        )
    psd["scale"] = "auto"
    psd["label"] = label
    return psd, label, ratio, seeds


def _add_psd_table_cases(cases: list[Case], study_file: _StudySource, base: _StudyBase, index: int, table) -> None:
    """The cases of one [[psd]] table (see :func:`_add_psd_cases`)."""
    from ..model.psd import _raw_mean_and_bounds
    from ..model.scenario import PSD

    psd, label, ratio, seeds = _psd_table_fields(study_file, base, index, table)
    for seed in seeds:
        case_name = f"psd-{label}-s{seed}"
        scenario = copy.deepcopy(base.data)
        scenario.setdefault("particles", {})["psd"] = dict(psd)
        overrides = {"particles.diameter": base.outlet_diameter / ratio, "protocol.seed": seed}
        cases.append(
            Case(case_name, "psd", _apply(scenario, overrides, study_file.source), float(ratio), label, seed, overrides)
        )
    try:
        psd_model = PSD(**psd)
    except Exception as err:
        raise StudyError(f"{study_file.where('psd')}: [[psd]] '{label}': {err}") from None
    raw_mean = _raw_mean_and_bounds(psd_model)[0]  # reads and validates the sieve file now
    for case in cases:
        if case.psd_label == label:
            case.psd_mean_diameter_raw_m = raw_mean


def _add_custom_cases(cases: list[Case], study_file: _StudySource, base: _StudyBase) -> None:
    """The [[case]] tables: a name and the fields it sets on the base scenario."""
    extra = study_file.data.get("case", [])
    if not isinstance(extra, list):
        raise StudyError(f"{study_file.where('case')}: field 'case' must be an array of tables [[case]]")
    for index, table in enumerate(extra):
        where = study_file.where("case")
        if not isinstance(table, dict) or not table.get("name"):
            raise StudyError(f"{where}: [[case]] #{index + 1}: missing field 'name'")
        unknown = sorted(set(table) - {"name", "set"})
        if unknown:
            raise StudyError(f"{where}: [[case]] '{table['name']}': unknown field '{unknown[0]}' (allowed: name, set)")
        overrides = table.get("set", {})
        scenario = _apply(copy.deepcopy(base.data), overrides, study_file.source)
        recorded = _flatten(overrides) if isinstance(overrides, dict) else {"set": overrides}
        cases.append(Case(str(table["name"]), "custom", scenario, None, None, None, recorded))


def _vary_cases(cases: list[Case], study_file: _StudySource) -> list[Case]:
    """Every case crossed with each ``vary`` key's values (one case per combination)."""
    vary = study_file.data.get("vary")
    if not vary:
        return cases
    if not isinstance(vary, dict) or not all(isinstance(v, list) and v for v in vary.values()):
        raise StudyError(f"{study_file.where('vary')}: field 'vary' must map dotted keys to non-empty lists")
    for key, values in _flatten(vary).items():
        varied = []
        for case in cases:
            for value in values:
                scenario = _apply(copy.deepcopy(case.scenario), {key: value}, study_file.source)
                varied.append(
                    Case(
                        f"{case.name}-{key.split('.')[-1]}{value}",
                        case.kind,
                        scenario,
                        case.diameter_ratio,
                        case.psd_label,
                        case.seed,
                        {**case.overrides, key: value},
                        case.psd_mean_diameter_raw_m,
                    )
                )
        cases = varied
    return cases


def _check_case_names(name: str, cases: list[Case], study_file: _StudySource) -> None:
    """The study's and the cases' names are safe directory names, and the cases' are distinct."""
    from ..io.rundir import check_name

    try:
        check_name(name, f"{study_file.source}: study name")
        for case in cases:
            check_name(case.name, f"{study_file.where('case')}: case name")
    except ValueError as err:
        raise StudyError(str(err)) from None
    names = [case.name for case in cases]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise StudyError(f"{study_file.source}: case name '{dup[0]}' occurs twice; give the cases distinct names")


def _validate_case_scenarios(name: str, cases: list[Case], source: str) -> None:
    """Each case's scenario named ``study/case`` and validated (stored in its resolved dict form)."""
    for case in cases:
        case.scenario["name"] = f"{name}/{case.name}"
        try:
            case.scenario = from_dict(case.scenario, f"{source}: case '{case.name}'").to_dict()
        except ScenarioError as err:
            raise StudyError(str(err)) from None


def _measured_path(measured, base_dir: Path | None) -> str | None:
    """The measured-flow file: absolute, or found beside the study file, in the working directory
    or among the shipped examples (left as given when found nowhere)."""
    if not measured:
        return measured
    measured_path = Path(measured)
    if not measured_path.is_absolute():
        candidates = (
            ([base_dir / measured_path] if base_dir else [])
            + [Path.cwd() / measured_path]
            + [d / measured_path.name for d in _example_dirs()]
        )
        measured_path = next((c for c in candidates if c.is_file()), measured_path)
    return str(measured_path.resolve()) if measured_path.is_file() else str(measured_path)


def _example_dirs():
    from ..model.psd import EXAMPLE_DIRS

    return EXAMPLE_DIRS


def _user_fields(base, base_data: dict, overrides) -> dict[str, tuple[Any, str]]:
    """The fields the user set, dotted key → (value, where): every field of a [base] table or of a
    base scenario file, and every key of ``set`` (a preset's own values are not the user's). A
    ``particles.psd`` table counts as its fields ``particles.psd.<name>`` and as ``particles.psd``."""
    out: dict[str, tuple[Any, str]] = {}

    def walk(d: dict, prefix: str, where: str) -> None:
        for k, v in d.items():
            key = f"{prefix}{k}"
            if isinstance(v, dict):
                if key == "particles.psd":
                    out[key] = (v, where)
                walk(v, key + ".", where)
            else:
                out[key] = (v, where)

    if isinstance(base, dict):
        where = f"the base scenario file {base['__file__']}" if "__file__" in base else "the [base] table"
        walk({k: v for k, v in base.items() if k not in ("preset", "__file__")}, "", where)
    if isinstance(overrides, dict):
        flat = {}
        for k, v in overrides.items():
            flat[k] = v
        walk(_nest(flat), "", "the study's 'set'")
    elif isinstance(overrides, list):
        flat = {}
        for item in overrides:
            k, _, v = str(item).partition("=")
            flat[k.strip()] = v.strip()
        walk(_nest(flat), "", "the study's 'set'")
    return out


def _nest(flat: dict) -> dict:
    """{"a.b": 1, "c": {"d": 2}} → {"a": {"b": 1}, "c": {"d": 2}}."""
    out: dict = {}
    for k, v in flat.items():
        node = out
        parts = str(k).split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                break
        else:
            if isinstance(v, dict) and isinstance(node.get(parts[-1]), dict):
                _deep_merge(node[parts[-1]], v)
            else:
                node[parts[-1]] = v
    return out


def _refuse_user_field(user_fields: dict, key: str, rule: str) -> None:
    """A study never changes a field the user set: StudyError naming the rule and the field."""
    if key in user_fields:
        val, where = user_fields[key]
        shown = "a table" if isinstance(val, dict) else repr(val)
        raise StudyError(
            f"{rule} conflicts with {key} = {shown} set in {where}; remove one (a study never changes a field you set)"
        )


def _deep_merge(a: dict, b: dict) -> dict:
    for k, v in b.items():
        if isinstance(v, dict) and isinstance(a.get(k), dict):
            _deep_merge(a[k], v)
        else:
            a[k] = v
    return a


# --------------------------------------------------------------------------- cost


@dataclass
class CaseCost:
    name: str
    diameter_ratio: float | None
    particle_diameter_m: float
    particles_requested: int
    particles_estimate: int
    timestep_s: float
    steps: int
    particle_steps: float
    wall_time_s: dict[str, float]
    # the most an unsettled fill adds: N_est × (fill_cap − fill_time) / Δt (protocol.max_fill_time)
    fill_extension_particle_steps: float = 0.0
    # particle-steps/s per engine and where each comes from (this machine's cache, or the table)
    speed_particle_steps_per_s: dict[str, float] = field(default_factory=dict)
    speed_source: dict[str, str] = field(default_factory=dict)


def estimate_cost(scenario_dict: dict, name: str = "case", diameter_ratio: float | None = None, speed=None) -> CaseCost:
    """Upper-bound cost of one case: particle-steps = N_est × (fill_time + run_time) / Δt, with
    N_est = min(N, ⌊0.6 V_hopper / v̄⌋) (v̄ the number-mean sphere volume) and Δt from
    :func:`hopperflow.model.timestep.choose_timestep`; wall time = particle-steps / throughput of each
    engine: ``speed(engine, threads, particles)`` → (particle-steps/s, source, measured here?)
    when given (``study --dry-run`` passes :func:`hopperflow.workflows.cost.speed_for`: this machine's
    measured speed once a run has finished here), else the table
    :data:`THROUGHPUT_PARTICLE_STEPS_PER_S` (× ranks for lammps). Runs that stop early
    (empty hopper, clog) cost less; a fill that has not settled by ``fill_time`` goes on up to
    ``protocol.max_fill_time`` (default 3 × fill_time), at most ``fill_extension_particle_steps``
    more."""
    from ..model.geometry import total_volume
    from ..model.psd import mean_particle_volume
    from ..model.timestep import choose_timestep

    s = from_dict(copy.deepcopy(scenario_dict), name)
    dt = choose_timestep(s).dt
    fits = int(INSERT_PACKING * total_volume(s.hopper) / mean_particle_volume(s.particles))
    n_est = min(s.particles.count, fits)
    steps = int(math.ceil((s.protocol.fill_time + s.protocol.run_time) / dt))
    ps = float(n_est) * steps
    wall, rates, source = {}, {}, {}
    for eng, table in THROUGHPUT_PARTICLE_STEPS_PER_S.items():
        # this machine's measured speed when the caller knows one (cost.speed_for), else the table
        thr, source[eng], here = (
            speed(eng, s.engine.threads, n_est) if speed else (table, THROUGHPUT_SOURCE[eng], False)
        )
        rates[eng] = thr * (s.engine.ranks if eng == "lammps" and not here else 1)
        wall[eng] = ps / rates[eng]
    extension = float(n_est) * max(0, int(math.ceil((s.protocol.fill_cap - s.protocol.fill_time) / dt)))
    return CaseCost(
        name,
        diameter_ratio,
        s.particles.diameter,
        s.particles.count,
        n_est,
        dt,
        steps,
        ps,
        wall,
        extension,
        rates,
        source,
    )


def format_duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "∞"
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    if seconds < 2 * 365 * 86400:
        return f"{seconds / 86400:.1f} days"
    return f"{seconds / (365.25 * 86400):.1f} years"


# --------------------------------------------------------------------------- manifest


def _atomic_write(path: Path, text: str) -> None:
    atomic_write_text(path, text, fsync=True)


def _comparable(scenario: dict) -> dict:
    d = copy.deepcopy(scenario)
    d.get("engine", {}).pop("threads", None)
    return d


def prepare_study_dir(study: Study, out: Path) -> dict:
    """Write (or check) ``study.toml`` and ``manifest.json`` in ``out``; return the manifest."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "cases").mkdir(exist_ok=True)
    manifest: dict[str, Any] = {
        "name": study.name,
        "source": study.source,
        "measured": study.measured,
        "cases": [c.to_dict() for c in study.cases],
    }
    mpath = out / "manifest.json"
    if mpath.exists():
        try:
            old = json.loads(mpath.read_text())
            if not isinstance(old, dict) or not isinstance(old.get("cases"), list):
                raise ValueError("no list of cases")
        except (ValueError, UnicodeDecodeError) as err:
            raise StudyError(
                f"{mpath} is unreadable ({err}); remove it and rerun the same command to "
                "rewrite it (finished cases are kept: each case directory checks its own "
                "scenario)"
            ) from None
        old_cases = {c["name"]: c for c in old.get("cases", [])}
        new_cases = {c["name"]: c for c in manifest["cases"]}
        if set(old_cases) != set(new_cases):
            added = sorted(set(new_cases) - set(old_cases))
            removed = sorted(set(old_cases) - set(new_cases))
            raise StudyError(
                f"{out}: this directory holds study '{old.get('name')}' with other cases "
                f"(new: {', '.join(added) or '-'}; missing: {', '.join(removed) or '-'}); "
                "use another --out or remove the directory"
            )
        for nm, c in new_cases.items():
            if _comparable(c["scenario"]) != _comparable(old_cases[nm]["scenario"]):
                raise StudyError(
                    f"{out}: case '{nm}' was started with a different scenario (e.g. another --engine or "
                    "edited study file); use another --out or remove the directory"
                )
        return old
    defn = _tomlable(study.definition)
    _atomic_write(
        out / "study.toml", "# resolved study definition (see manifest.json for every case)\n" + tomli_w.dumps(defn)
    )
    _atomic_write(mpath, json.dumps(manifest, indent=2) + "\n")
    return manifest


def _tomlable(x):
    if isinstance(x, dict):
        return {k: _tomlable(v) for k, v in x.items() if v is not None}
    if isinstance(x, list):
        return [_tomlable(v) for v in x if v is not None]
    return x


def case_status(out: Path, name: str) -> str:
    """done (summary and time series read back whole), damaged (a summary that does not: a rerun
    redoes the case), interrupted, failed or pending."""
    from ..io.rundir import finished

    d = out / "cases" / name
    if (d / "summary.json").exists():
        return "done" if finished(d) else "damaged"
    if (d / "checkpoint.npz").exists():
        return "interrupted"
    if (d / "error.txt").exists():
        return "failed"
    return "pending"


# --------------------------------------------------------------------------- running


def _threads_for(jobs: int) -> int | None:
    if jobs <= 1:
        return None
    return max(1, (os.cpu_count() or 1) // jobs)


def run_case(scenario_dict: dict, out_dir: str, threads: int | None = None, progress=None) -> dict:
    """Run one case into ``out_dir`` via :func:`hopperflow.workflows.runner.run_scenario` (resumes, or
    returns at once when finished). Returns {"ok": bool, "error": str, "wall_time_s": float,
    "particle_steps_per_s": float}. Importable by worker processes."""
    from ..engines.base import SimulationError
    from ..io.rundir import RunDirError
    from .api import run_scenario

    d = copy.deepcopy(scenario_dict)
    if threads is not None:
        d.setdefault("engine", {})["threads"] = threads
    s = from_dict(d, out_dir)
    try:
        res = run_scenario(s, Path(out_dir), from_bed=None, progress=progress, resume=True)
    except (SimulationError, ScenarioError, RunDirError) as err:
        return {"ok": False, "error": str(err)}
    except OSError as err:
        from ..io.rundir import os_error_line

        return {"ok": False, "error": os_error_line(err)}
    (Path(out_dir) / "error.txt").unlink(missing_ok=True)
    sm = res.summary
    return {
        "ok": True,
        "error": "",
        "wall_time_s": sm.get("wall_time_s"),
        "particle_steps_per_s": sm.get("particle_steps_per_s"),
    }


class _CaseProgress:
    """Engine progress protocol (update(phase, time, end, ...)) → fraction of the current case."""

    def __init__(self, callback):
        self.callback = callback
        self.fill = None

    def update(self, **kw):
        self.callback(kw)


@dataclass
class StudyOutcome:
    out: Path
    done: list[str]
    failed: dict[str, str]
    skipped: list[str]
    elapsed_s: float


def _record(c, r: dict, done: list, failed: dict, console, n_done: int) -> int:
    """Book one finished case (ok or failed); returns the new count of finished cases."""
    if r["ok"]:
        done.append(c.name)
        return n_done + 1
    from rich.markup import escape

    failed[c.name] = r["error"]
    console.print(f"[red]case {escape(c.name)} failed:[/red] {escape(r['error'])}")
    return n_done


def run_study(
    study: Study, out: str | Path, *, jobs: int = 1, console=None, show_progress: bool = True
) -> StudyOutcome:
    """Run every unfinished case of ``study`` into ``out`` (see the module docstring); the study
    directory is locked for this process (a second writer is refused with the holder's PID)."""
    from rich.console import Console

    from ..io.rundir import DirLock, claim_dir

    out = Path(out)
    console = console or Console(stderr=True)
    out.mkdir(parents=True, exist_ok=True)
    with DirLock(out, "study directory"):
        claim_dir(out, "study")  # a run directory is refused (the kind is recorded when made)
        return _run_study(study, out, jobs, console, show_progress)


def _worker_init(parent_pid: int) -> None:
    """In each worker: leave SIGINT to the parent (it stops the workers), and end when the parent
    is gone (killed with -9, it cannot stop them): a watchdog thread checks every 0.5 s."""
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch():
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watch, daemon=True, name="parent-watchdog").start()


def _stop_pool(pool) -> None:
    """Kill a pool's workers now (an interrupted study; the cases resume from their checkpoints)."""
    procs = list(getattr(pool, "_processes", {}).values())
    for p in procs:
        try:
            p.kill()
        except Exception:
            pass
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.join(5)


@dataclass
class _StudyRunState:
    """What the case loops of :func:`_run_study` share: the study, its directory, the progress bar
    and its task, each case's cost (particle steps), the threads per case, and the cases booked."""

    study: Study
    out: Path
    console: Any
    progress: Any
    task: Any
    costs: dict
    threads: int | None
    done: list = field(default_factory=list)
    failed: dict = field(default_factory=dict)
    n_done: int = 0

    def book(self, case: Case, result: dict) -> None:
        """Book one finished case (ok or failed)."""
        self.n_done = _record(case, result, self.done, self.failed, self.console, self.n_done)

    def cases_text(self) -> str:
        return f"{self.n_done}/{len(self.study.cases)} cases"


def _case_costs(study: Study) -> dict[str, float]:
    """Each case's cost in particle steps (1 where it cannot be estimated): the progress bar's weights."""
    costs = {}
    for c in study.cases:
        try:
            costs[c.name] = estimate_cost(c.scenario, c.name).particle_steps
        except Exception:
            costs[c.name] = 1.0
    return costs


def _run_study(study: Study, out: Path, jobs: int, console, show_progress: bool) -> StudyOutcome:
    """The cases not finished yet, one after the other (``jobs`` ≤ 1) or in a process pool."""
    prepare_study_dir(study, out)
    t0 = time.time()
    costs = _case_costs(study)
    skipped = [c.name for c in study.cases if case_status(out, c.name) == "done"]
    todo = [c for c in study.cases if c.name not in skipped]
    from ..present.progress import (
        StudyProgress,  # rich bar on a terminal, plain lines otherwise; OUT/progress.json
    )

    progress = StudyProgress(study.name, out, console=console, disable=not show_progress, n_cases=len(study.cases))
    state = _StudyRunState(study, out, console, progress, None, costs, _threads_for(jobs), n_done=len(skipped))
    with progress:
        state.task = progress.add_task(
            f"study {study.name}",
            total=sum(costs.values()),
            completed=sum(costs[n] for n in skipped),
            cases=state.cases_text(),
        )
        if skipped:
            console.print(f"{len(skipped)} case(s) already finished: {', '.join(skipped)}")
        if jobs <= 1:
            _run_cases_in_turn(state, todo)
        else:
            _run_cases_in_pool(state, todo, jobs)
    return StudyOutcome(out, state.done, state.failed, skipped, time.time() - t0)


def _case_progress_callback(state: _StudyRunState, case: Case, base_done: float):
    """The engine's progress callback of one case: the bar advances by the case's share of simulated
    time (fill, then run) times its cost."""

    def callback(kw):
        end = kw.get("end") or 0.0
        sim_time = kw.get("time") or 0.0
        protocol = case.scenario["protocol"]
        fill = protocol["fill_time"]
        span = max(fill + protocol["run_time"], 1e-12)
        elapsed = (sim_time + fill if sim_time < 0 else sim_time) if kw.get("phase") == "fill" else fill + sim_time
        frac = elapsed / span
        frac = min(max(frac, 0.0), 1.0)
        state.progress.update(
            state.task,
            completed=base_done + frac * state.costs[case.name],
            description=f"{case.name} ({kw.get('phase', '')} t={sim_time:.2f}/{end:.2f} s)",
        )

    return callback


def _run_cases_in_turn(state: _StudyRunState, todo: list[Case]) -> None:
    """The cases one after the other in this process, the bar following each one's simulated time."""
    progress, task = state.progress, state.task
    for case in todo:
        base_done = progress.tasks[0].completed
        progress.update(task, description=f"running {case.name}")
        callback = _case_progress_callback(state, case, base_done)
        result = run_case(case.scenario, str(state.out / "cases" / case.name), state.threads, _CaseProgress(callback))
        state.book(case, result)
        progress.update(task, completed=base_done + state.costs[case.name], cases=state.cases_text())


def _run_cases_in_pool(state: _StudyRunState, todo: list[Case], jobs: int) -> None:
    """The cases in a pool of ``jobs`` spawned processes; the bar advances as each one finishes.
    An interrupt stops the pool (its workers too) before it is raised again."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    progress, task = state.progress, state.task
    pool = ProcessPoolExecutor(
        max_workers=jobs, mp_context=mp.get_context("spawn"), initializer=_worker_init, initargs=(os.getpid(),)
    )
    try:
        futures = {pool.submit(run_case, c.scenario, str(state.out / "cases" / c.name), state.threads): c for c in todo}
        running = [c.name for c in todo[:jobs]]
        progress.update(task, description=f"running {', '.join(running)}")
        for future in as_completed(futures):
            case = futures[future]
            try:
                result = future.result()
            except Exception as err:  # a crashed worker process
                result = {"ok": False, "error": f"{type(err).__name__}: {err}"}
            state.book(case, result)
            left = [x.name for x in todo if x.name not in state.done and x.name not in state.failed]
            progress.update(
                task,
                advance=state.costs[case.name],
                cases=state.cases_text(),
                description=f"running {', '.join(left[:jobs])}" if left else "done",
            )
    except BaseException:
        _stop_pool(pool)
        raise
    pool.shutdown(wait=True)


def dry_run_data(st, jobs: int = 1, speed=None) -> dict:
    """The cost of every case of a study (for the table and ``--json``); units in the keys.
    ``speed``: see :func:`hopperflow.workflows.study.estimate_cost` (the CLI passes this machine's)."""
    import copy

    rows, tot_ps, auto_ps, ext_ps = [], 0.0, 0.0, 0.0
    tot_wall = {e: 0.0 for e in ENGINES}
    rates, source = dict(THROUGHPUT_PARTICLE_STEPS_PER_S), dict(THROUGHPUT_SOURCE)
    for c in st.cases:
        cost = estimate_cost(c.scenario, c.name, c.diameter_ratio, speed=speed)
        if c is st.cases[0] and cost.speed_source:  # the speeds used (this machine's when measured)
            rates, source = dict(cost.speed_particle_steps_per_s), dict(cost.speed_source)
        tot_ps += cost.particle_steps
        ext_ps += cost.fill_extension_particle_steps
        for e in ENGINES:
            tot_wall[e] += cost.wall_time_s[e]
        if c.scenario["protocol"].get("timestep") != "auto":
            sc = copy.deepcopy(c.scenario)
            sc["protocol"]["timestep"] = "auto"
            auto_ps += estimate_cost(sc, c.name).particle_steps
        else:
            auto_ps += cost.particle_steps
        rows.append(
            {
                "case": c.name,
                "diameter_ratio": c.diameter_ratio,
                "particle_diameter_m": cost.particle_diameter_m,
                "particles_requested": cost.particles_requested,
                "particles_estimate": cost.particles_estimate,
                "timestep_s": cost.timestep_s,
                "steps": cost.steps,
                "particle_steps": cost.particle_steps,
                "wall_time_s": dict(cost.wall_time_s),
                "fill_extension_particle_steps": cost.fill_extension_particle_steps,
            }
        )
    return {
        "study": st.name,
        "jobs": jobs,
        "cases": rows,
        "total": {"particle_steps": tot_ps, "wall_time_s": tot_wall, "fill_extension_particle_steps": ext_ps},
        "engine": st.cases[0].scenario.get("engine", {}).get("name", "native") if st.cases else None,
        "lammps_ranks": st.cases[0].scenario.get("engine", {}).get("ranks", 1) if st.cases else 1,
        "throughput_particle_steps_per_s": rates,
        "throughput_source": source,
        "particle_steps_with_auto_timestep": auto_ps,
    }
