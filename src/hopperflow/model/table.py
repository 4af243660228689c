"""Small commented CSV tables (sieve data, measured flow rates): one reader, one error style."""

from __future__ import annotations

import csv
from pathlib import Path


def read_table(path: str | Path, required: tuple[str, ...], error: type[Exception], expected: str):
    """Read a CSV where blank lines and lines starting with '#' are skipped and the first other
    line is the header (names compared lower-case).

    Returns (header_line, names, rows): rows = [(line_number, {name: stripped value})]. Raises
    ``error`` naming the file and line when there is no header or a ``required`` column is
    missing; ``expected`` describes the header for the empty-file message."""
    path = Path(path)
    lines = path.read_text().splitlines()
    body = [(i + 1, ln) for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")]
    if not body:
        raise error(f"{path}: no header; expected {expected}")
    header_line, header = body[0]
    names = [c.strip().lower() for c in next(csv.reader([header]))]
    for col in required:
        if col not in names:
            raise error(
                f"{path}, line {header_line}: missing column '{col}' (header: {header.strip()}; "
                f"required: {', '.join(required)})"
            )
    rows = [(n, dict(zip(names, (v.strip() for v in next(csv.reader([text])))))) for n, text in body[1:]]
    return header_line, names, rows
