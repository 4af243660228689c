"""The native numba CPU engine (the embedded default)."""

from .driver import run

__all__ = ["run"]
