"""The native numba CPU engine (the embedded default)."""

from hopperflow.engines.native.driver import run

__all__ = ["run"]
