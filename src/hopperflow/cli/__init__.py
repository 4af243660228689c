"""The command line (``hopperflow``): :mod:`.commands` (run, collide, init, status, movie, and the
commands of :mod:`.study` — study, analyze, report — and :mod:`.tools` registered on it).

``app`` and ``main`` load lazily, so that ``python -m hopperflow.cli.study`` (the study commands
alone) does not import that module twice."""

from __future__ import annotations

__all__ = ["app", "main"]


def main() -> None:
    """The ``hopperflow`` console script."""
    from .commands import main as _main

    _main()


def __getattr__(name: str):
    if name == "app":
        from .commands import app

        return app
    raise AttributeError(f"module 'hopperflow.cli' has no attribute {name!r}")
