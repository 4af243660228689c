"""Engines behind one typed protocol, registered by name.

An engine is anything with ``run(setup, out_dir, *, bed, progress) -> EngineOutput``
(:class:`Engine`); ``setup`` is the scenario resolved once (:class:`hopperflow.model.setup.Setup`:
the walls, the particle spec, the contact constants, the time step, the protocol; each section's
raw values read through, read-only), ``bed`` the starting bed it was resolved with. It is registered lazily by module path, so that listing the engines imports
none of them; an engine whose module does not (yet) provide ``run`` — the GPU engine until it
lands — is registered but not *offered*: :func:`available_engines` (the CLI's ``--engine``
choices) leaves it out and :func:`get_engine` explains. ``out_dir`` may be None: the engine then
keeps nothing on disk (no checkpoints or snapshots; the Python API's in-memory runs).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from .base import EngineOutput, SimulationError


@runtime_checkable
class Engine(Protocol):
    """The one engine interface (a module or an object)."""

    def run(self, setup, out_dir: str | Path | None, *, bed=None, progress=None) -> EngineOutput: ...


@dataclass(frozen=True)
class EngineEntry:
    name: str
    module: str  # import path of the module (or "module:attribute") that provides ``run``
    description: str = ""

    def load(self) -> Engine | None:
        """The engine, or None when its module does not provide ``run`` (not available)."""
        mod_name, _, attr = self.module.partition(":")
        try:
            obj: Any = importlib.import_module(mod_name)
        except ImportError:
            return None
        if attr:
            obj = getattr(obj, attr, None)
        return obj if obj is not None and callable(getattr(obj, "run", None)) else None


ENGINES: dict[str, EngineEntry] = {}


def register_engine(name: str, module, description: str = "") -> None:
    """Register an engine under ``name``: ``module`` is an import path ("pkg.mod" or
    "pkg.mod:attr") or an engine object itself."""
    if isinstance(module, str):
        ENGINES[name] = EngineEntry(name, module, description)
    else:
        ENGINES[name] = _Given(name, "", description, module)


def unregister_engine(name: str) -> None:
    ENGINES.pop(name, None)


@dataclass(frozen=True)
class _Given(EngineEntry):
    obj: object = None

    def load(self):
        return self.obj if callable(getattr(self.obj, "run", None)) else None


def _plugins() -> None:
    from ..model.plugins import load_plugins

    load_plugins()


def engine_names() -> tuple[str, ...]:
    """Every registered name (what a scenario's ``engine.name`` may say), the plugins' included."""
    _plugins()
    return tuple(ENGINES)


def available_engines() -> tuple[str, ...]:
    """The names of the engines that can run here (offered by the CLI)."""
    _plugins()
    return tuple(n for n, e in ENGINES.items() if e.load() is not None)


def check_engine_name(name: str) -> str:
    """``name`` if an engine is registered under it (the plugins' included); otherwise a
    ScenarioError naming ``engine.name`` and the registered names. The scenario schema knows no
    engines (the model layer imports nothing above it): every run checks here, before anything
    is written (:func:`hopperflow.workflows.checks.check_start`)."""
    from ..model.setup import ScenarioError

    names = engine_names()
    if name not in names:
        raise ScenarioError(f"engine.name = {name!r}: expected one of {', '.join(repr(n) for n in names)}")
    return name


def get_engine(name: str) -> Engine:
    _plugins()
    entry = ENGINES.get(name)
    if entry is None:
        raise SimulationError(f"engine.name = {name!r}: expected one of {', '.join(available_engines())}")
    eng = entry.load()
    if eng is None:
        raise SimulationError(
            f"engine {name!r} is not available in this version; use "
            f"{' or '.join(repr(n) for n in available_engines() if n != name)}"
        )
    return eng


register_engine("native", f"{__package__}.native", "numba CPU engine (the default)")
register_engine("gpu", f"{__package__}.gpu", "CUDA engine (docs/gpu.md)")
register_engine("lammps", f"{__package__}.lammps", "LAMMPS (PyPI build or a site lmp)")
