"""The layer rule of the package layout (docs/INTERFACES.md, "Layout"): every import, lazy and
type-checking ones included, points from a layer to the same layer or one below, and no two files
(nor two first-level folders taken as one room each) import each other, directly or around a
circle. The layers, bottom to top:

    _version < model < io < measure < engines < analysis < present < workflows < cli < __init__

These tests read the source (``ast``); they fail on the flat layout of 1e18ccd, where e.g.
``scenario.py`` imported ``engine/registry.py`` and ``runner.py`` ↔ ``progress.py`` ↔
``tables.py`` ↔ ``study.py`` ↔ ``api.py`` formed a circle.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "hopperflow"
LAYERS = ("_version", "presets", "model", "io", "measure", "engines", "analysis", "present", "workflows", "cli")
TOP = len(LAYERS)  # hopperflow/__init__.py: the package facade (hf.run, hf.load_scenario) stands above all


def _module_of(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_of(p): p for p in SRC.rglob("*.py")}


def _imports(path: Path, known: set[str]) -> set[str]:
    """The hopperflow modules a file imports (every import statement, at any depth)."""
    is_pkg = path.name == "__init__.py"
    pkg = _module_of(path).split(".") if is_pkg else _module_of(path).split(".")[:-1]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = pkg[: len(pkg) - node.level + 1] if node.level else []
            mod = ".".join([*base, *([node.module] if node.module else [])])
            names = [f"{mod}.{a.name}" for a in node.names] + [mod]
        for n in names:
            # the longest known module the name starts with (an attribute import names its module)
            parts = n.split(".")
            for k in range(len(parts), 0, -1):
                cand = ".".join(parts[:k])
                if cand in known:
                    out.add(cand)
                    break
    return out


def _layer(module: str) -> int:
    parts = module.split(".")
    if len(parts) == 1:
        return TOP
    return LAYERS.index(parts[1])


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    known = set(mods)
    return {m: _imports(p, known) - {m} for m, p in mods.items()}


def _parent_packages(module: str) -> set[str]:
    parts = module.split(".")
    return {".".join(parts[:k]) for k in range(1, len(parts))}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_every_first_level_entry_is_a_layer():
    extra = sorted(
        p.name
        for p in SRC.iterdir()
        if (p.suffix == ".py" or (p.is_dir() and any(p.rglob("*.py"))))  # not a stale __pycache__ folder
        and p.name not in ("__init__.py", "__pycache__", "examples")
        and p.name.removesuffix(".py") not in LAYERS
    )
    assert extra == [], f"files or folders outside the layers: {extra}"


def test_imports_point_down_only():
    bad = sorted(
        f"{m} ({LAYERS[_layer(m)] if _layer(m) < TOP else 'top'}) imports {d} ({LAYERS[_layer(d)] if _layer(d) < TOP else 'top'})"
        for m, deps in _graph().items()
        for d in deps
        if _layer(d) > _layer(m) and d not in _parent_packages(m)
    )
    assert bad == []


def test_no_import_circle_between_files():
    # a package's __init__ runs before any of its modules: an import of the package from one of
    # its own modules is not counted as an arrow to the __init__'s imports
    graph = {m: {d for d in deps if d not in _parent_packages(m)} for m, deps in _graph().items()}
    assert _cycles(graph) == []


def test_no_import_circle_between_first_level_rooms():
    rooms: dict[str, set[str]] = {}
    for m, deps in _graph().items():
        room = m.split(".")[1] if "." in m else "__init__"
        for d in deps:
            droom = d.split(".")[1] if "." in d else "__init__"
            if droom != room and not (room != "__init__" and droom == "__init__"):
                rooms.setdefault(room, set()).add(droom)
    assert _cycles(rooms) == []


def test_the_rule_catches_an_upward_import(tmp_path):
    """The checker itself: a model module importing a workflow is reported."""
    graph = {"hopperflow.model.scenario": {"hopperflow.workflows.runner"}, "hopperflow.workflows.runner": set()}
    bad = [(m, d) for m, deps in graph.items() for d in deps if _layer(d) > _layer(m)]
    assert bad == [("hopperflow.model.scenario", "hopperflow.workflows.runner")]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c"]]
