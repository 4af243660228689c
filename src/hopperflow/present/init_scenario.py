"""``hopperflow init [PRESET] FILE.toml``: a complete, commented scenario to start from.

The text is generated from the pydantic scenario model itself (:mod:`hopperflow.model.scenario`):
every section with its docstring, every field with its description (unit), its default, its
allowed range or choices (from the field's constraints) and the preset's value. Fields whose
value is None (TOML has no null) are written commented out, with an example, so the file reads
back as the same scenario: ``load_scenario(FILE) == load_scenario(PRESET)``.
"""

from __future__ import annotations

import inspect
import types
import typing
from pathlib import Path
from typing import Any, Literal

import annotated_types as at
import tomli_w
from pydantic import BaseModel

from ..model.scenario import PRESETS, Scenario, load_scenario

_HEADER = """\
# hopperflow scenario, written by `hopperflow init {preset}` (hopperflow {version}).
# Run it with:  hopperflow run {name}
# SI units throughout. Every field is listed with its unit, default and allowed range; a
# commented-out field (leading '# ') is unset (None) and takes the behaviour its comment states.
# Override any field on the command line: hopperflow run {name} --set section.field=value
"""


def _toml_value(v: Any) -> str:
    """One TOML value on one line (``tomli_w`` on a one-key table, without the key)."""
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return tomli_w.dumps({"v": v}).split("=", 1)[1].strip()


# descriptions (with units) of fields whose model field has none
_MORE_DOC = {
    ("", "name"): "name of the scenario (the default run directory is runs/<name>)",
    ("protocol", "stop_when_empty"): "end the discharge when no sphere is left in the hopper",
    ("protocol", "seed"): "random seed of the insertion (same seed, same run)",
    ("output", "vtk"): "write the bed, the final state and the snapshots as binary VTK XML (.vtu, .pvd)",
    ("output", "lammps_dump"): "write LAMMPS dump text files (OVITO)",
    ("engine", "name"): "engine: native (numba, CPU), gpu or lammps",
    ("material", "wall_poisson_ratio"): "wall Poisson ratio; unset = the particles'",
    ("material", "wall_friction"): "particle-wall Coulomb friction; unset = the particles'",
    ("material", "wall_restitution"): "particle-wall normal restitution; unset = the particles'",
    ("contact", "law"): "contact force law (see the section's comment)",
    ("particles", "psd"): "particle size distribution",
    ("psd", "label"): "name of the PSD in tables and figures",
    (
        "psd",
        "kind",
    ): "sieve (a CSV of sieve classes), laser (a CSV of volume % per size bin), quantiles (d10/d50/d90) or lognormal",
    ("psd", "scale"): "factor applied to drawn diameters, or 'auto' (number-mean = particles.diameter)",
}


def describe(section: str, name: str, finfo) -> str:
    """The field's description (unit included), from the model or, failing that, _MORE_DOC."""
    return finfo.description or _MORE_DOC.get((section, name), "")


def _model_of(annotation) -> type[BaseModel] | None:
    """The BaseModel in ``annotation`` (``PSD | None`` → PSD), or None."""
    if inspect.isclass(annotation) and issubclass(annotation, BaseModel):
        return annotation
    for a in typing.get_args(annotation):
        if inspect.isclass(a) and issubclass(a, BaseModel):
            return a
    return None


def _type_words(annotation) -> str:
    names = []
    args = (
        typing.get_args(annotation)
        if typing.get_origin(annotation) in (typing.Union, types.UnionType)
        else (annotation,)
    )
    for a in args:
        if a is type(None):
            continue
        if typing.get_origin(a) is Literal:
            names += [repr(x).replace("'", '"') for x in typing.get_args(a)]
        elif typing.get_origin(a) is tuple:
            names.append("[x, y, z]")
        else:
            names.append(getattr(a, "__name__", str(a)))
    return " or ".join(names)


def _range(finfo) -> str:
    lo = hi = None
    for m in finfo.metadata:
        if isinstance(m, at.Gt):
            lo = f"> {m.gt:g}"
        elif isinstance(m, at.Ge):
            lo = f">= {m.ge:g}"
        elif isinstance(m, at.Lt):
            hi = f"< {m.lt:g}"
        elif isinstance(m, at.Le):
            hi = f"<= {m.le:g}"
    return ", ".join(x for x in (lo, hi) if x)


def _physical(path: list[str]) -> str:
    """The field's physical range (hopperflow.workflows.checks.PHYSICAL_RANGES; docs/ranges.md), or ""."""
    from ..model.ranges import PHYSICAL_RANGES, _describe_range

    r = PHYSICAL_RANGES.get(".".join(path))
    return _describe_range(*r) if r else ""


def _doc(model: type[BaseModel]) -> list[str]:
    doc = inspect.cleandoc(model.__doc__ or "")
    if not doc or doc.startswith(("A base class", "!!!")) or model.__doc__ is BaseModel.__doc__:
        return []
    return [f"# {ln}".rstrip() for ln in doc.splitlines()]


_EXAMPLES = {  # shown for fields left unset (None), so a user sees the shape of a value
    ("particles", "psd"): None,
    ("protocol", "settle_kinetic_energy"): 1e-3,
    ("protocol", "clog_time"): 2.0,
    ("output", "snapshot_interval"): 0.5,
    ("engine", "lammps_command"): "srun lmp",
    # docs/physics.md, contact sub-models: the sub-models (a [contact] with any of them composes a model, law = "composed")
    ("contact", "normal"): "jkr",
    ("contact", "damping"): "coeff_restitution",
    ("contact", "tangential"): "mindlin",
    ("contact", "rolling"): "sds",
    ("contact", "twisting"): "marshall",
    ("contact", "cohesion"): "sjkr",
    ("contact", "surface_energy"): 0.05,
    ("contact", "cohesion_energy_density"): 1.0e4,
    ("contact", "rolling_friction"): 0.1,
    ("contact", "rolling_stiffness"): 1.0e3,
    ("contact", "rolling_damping"): 0.0,
    ("contact", "twisting_stiffness"): 1.0e-5,
    ("contact", "twisting_damping"): 0.0,
    ("contact", "twisting_friction"): 1.0e-4,
    ("contact", "normal_stiffness"): 1.0e5,
    ("contact", "normal_damping"): 0.0,
    ("contact", "tangential_stiffness"): 1.0e4,
    ("contact", "tangential_damping_ratio"): 0.5,
    ("material", "wall_surface_energy"): 0.05,
    ("material", "wall_cohesion_energy_density"): 1.0e4,
    ("material", "wall_rolling_friction"): 0.1,
    ("material", "wall_rolling_stiffness"): 1.0e3,
    ("material", "wall_rolling_damping"): 0.0,
    ("material", "wall_twisting_stiffness"): 1.0e-5,
    ("material", "wall_twisting_damping"): 0.0,
    ("material", "wall_twisting_friction"): 1.0e-4,
}


def _section(path: list[str], model: type[BaseModel], values: dict, lines: list[str]) -> None:
    lines += ["", f"[{'.'.join(path)}]"] + _doc(model)
    sub: list[tuple[str, type[BaseModel], Any]] = []
    for name, finfo in model.model_fields.items():
        sub_model = _model_of(finfo.annotation)
        if sub_model is not None:
            sub.append((name, sub_model, values.get(name)))
            continue
        desc = describe(path[-1], name, finfo)
        bits = [desc] if desc else []
        bits.append(f"type: {_type_words(finfo.annotation)}")
        rng = _range(finfo)
        if rng:
            bits.append(f"allowed: {rng}")
        if phys := _physical(path + [name]):
            bits.append(f"physical range: {phys}")
        default = finfo.get_default()
        bits.append("default: " + ("unset" if default is None else _toml_value(default)))
        lines.append("# " + "; ".join(bits))
        v = values.get(name)
        if v is None:
            ex = _EXAMPLES.get((path[-1], name))
            lines.append(f"# {name} = {_toml_value(ex) if ex is not None else '...'}")
        else:
            lines.append(f"{name} = {_toml_value(v)}")
    for name, sub_model, v in sub:
        if v is None:
            lines += ["", f"# [{'.'.join(path + [name])}]  (unset; uncomment to use)"] + _doc(sub_model)
            for fname, finfo in sub_model.model_fields.items():
                d = finfo.get_default()
                rng = _range(finfo)
                lines.append(
                    f"# {fname} = {_toml_value(d) if d is not None else '...'}"
                    f"    # {describe(name, fname, finfo) or _type_words(finfo.annotation)}"
                    + (f"; allowed: {rng}" if rng else "")
                )
        else:
            _section(path + [name], sub_model, v, lines)


def scenario_toml(preset: str = "quick") -> str:
    """The commented TOML text of ``preset`` (a preset name or a scenario file)."""
    from .._version import __version__

    s = load_scenario(preset)
    values = s.to_dict()
    lines = _HEADER.format(preset=preset, version=__version__, name="FILE.toml").splitlines()
    lines += _doc(Scenario)
    from ..model.contact.bond import bond_numbers

    bo = bond_numbers(s)
    if bo:  # a cohesive scenario: how strong its cohesion is against gravity
        lines += [
            f"# granular Bond number Bo = F_pull-off / (m g): {bo['bond_number_smallest']:.3g} for the smallest "
            f"sphere, {bo['bond_number_median']:.3g} for the median one (Bo > 1: cohesion matters; docs/physics.md)"
        ]
    top = [(n, f) for n, f in Scenario.model_fields.items() if _model_of(f.annotation) is None]
    for name, finfo in top:
        lines.append(f"# {describe('', name, finfo)}; default: {_toml_value(finfo.get_default())}")
        lines.append(f"{name} = {_toml_value(values[name])}")
    for name, finfo in Scenario.model_fields.items():
        m = _model_of(finfo.annotation)
        if m is not None:
            _section([name], m, values.get(name) or {}, lines)
    return "\n".join(lines) + "\n"


def write_scenario(path: str | Path, preset: str = "quick", *, force: bool = False) -> Path:
    """Write :func:`scenario_toml` to ``path``; refuses to overwrite unless ``force``."""
    path = Path(path)
    if path.exists() and not force:
        raise FileExistsError(f"{path} exists; use --force to overwrite it")
    if preset not in PRESETS and not Path(preset).is_file():
        from ..model.scenario import ScenarioError

        raise ScenarioError(f"unknown preset '{preset}'; presets are: {', '.join(PRESETS)}")
    text = scenario_toml(preset).replace("FILE.toml", path.name)
    path.write_text(text)
    return path
