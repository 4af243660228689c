"""Plugins: another package adds a contact law, a wall shape, a measurement or an engine without
editing hopperflow, by naming a module (or a callable) in the ``hopperflow.plugins`` entry-point
group of its ``pyproject.toml``::

    [project.entry-points."hopperflow.plugins"]
    linear = "mypkg.hopperflow_linear"          # a module: importing it registers
    silo = "mypkg.walls:register"               # a callable: called once, with no arguments

:func:`load_plugins` loads each once per process, before a registry is first read: the law and
engine names that a scenario accepts and that the CLI offers (``--law``, ``--engine``) then
include the plugins' (docs/INTERFACES.md, "How to add"). A plugin that fails to load is named in
one warning line on stderr and skipped; hopperflow goes on without it.
"""

from __future__ import annotations

import sys
from importlib.metadata import entry_points

GROUP = "hopperflow.plugins"
_loaded: tuple[str, ...] | None = None  # the names loaded (None: not yet)
_failed: dict[str, str] = {}  # name → the error


def load_plugins() -> tuple[str, ...]:
    """Load the ``hopperflow.plugins`` entry points (once per process); their names."""
    global _loaded
    if _loaded is not None:
        return _loaded
    _loaded = ()  # first: a plugin that reads a registry while loading does not load them again
    names = []
    for ep in entry_points(group=GROUP):
        try:
            obj = ep.load()
            if callable(obj):
                obj()
            names.append(ep.name)
        except KeyboardInterrupt:  # the user's Ctrl-C, not the plugin's failure
            raise
        except BaseException as err:  # noqa: BLE001  (SystemExit too: a broken plugin must not break hopperflow)
            _failed[ep.name] = f"{type(err).__name__}: {err}"
            print(
                f"warning: hopperflow plugin {ep.name!r} ({ep.value}) could not be loaded and is skipped: "
                f"{_failed[ep.name]}",
                file=sys.stderr,
            )
    _loaded = tuple(names)
    return _loaded


def failed_plugins() -> dict[str, str]:
    """The plugins that could not be loaded: name → the error."""
    return dict(_failed)
