"""Names that become directory names: a scenario's, a study's and its cases'."""

from __future__ import annotations

import re

SAFE_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9._+=-]{0,127}$")


def _short(value, limit: int = 80) -> str:
    r = repr(value)
    return r if len(r) <= limit else f"{r[: limit - 20]}... ({len(r)} characters)"


def check_name(name: str, what: str, *, segments: bool = False) -> str:
    """``name`` if it is safe as a directory name: letters, digits, ``_ . + = -``, not starting
    with ``.`` or ``-``, at most 128 characters; with ``segments`` several such names joined by
    ``/`` (a study case's scenario name ``study/case``). Raises ValueError naming ``what``."""
    parts = name.split("/") if segments else [name]
    for p in parts:
        if not SAFE_NAME.match(p):
            raise ValueError(
                f"{what} = {_short(name)} is not a safe name: use letters, digits and _ . + = - "
                "(no path separators, not starting with '.' or '-', 1 to 128 characters)"
            )
    return name
