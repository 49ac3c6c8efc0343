"""The import graph is the architecture: no cycle, and no lower floor imports a higher one.

Every ``import`` of an afcontrol module counts, also those inside functions (a lazy import is still a
dependency). Parsed with ast, nothing is imported.
"""

from __future__ import annotations

import ast

from conftest import REPO

PACKAGE = REPO / "afcontrol"

#: Floors that take plain values (STYLE 15) and the floors above them that they must never import.
LOWER = ("errors", "kinds", "model", "fuzzy", "trajectories", "plant", "controllers", "simulation")
HIGHER = ("scenario", "cli", "sweep", "reproduce", "batch", "viz", "plots")

#: Known cycle being removed on another branch (OutputDir moves out of cli); tolerated until it merges.
TOLERATED: list = []  # the cli <-> reproduce (OutputDir) cycle is gone: afcontrol/output.py


def _modules() -> dict:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(REPO).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def import_graph() -> dict[str, set[str]]:
    """Module name -> the afcontrol modules it imports (``from pkg import name`` counts as pkg.name if a module)."""
    mods = _modules()
    graph = {}
    for name, path in mods.items():
        pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                deps.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                mod = node.module or ""
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    mod = ".".join(base + ([mod] if mod else []))
                for a in node.names:
                    deps.add(f"{mod}.{a.name}" if f"{mod}.{a.name}" in mods else mod)
        graph[name] = {d for d in deps if d in mods and d != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[set[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(comp)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _floor(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_the_graph_is_read():
    g = import_graph()
    assert "afcontrol.scenario.design" in g["afcontrol.scenario.build"]
    assert "afcontrol.kinds" in g["afcontrol.plant.disturbance"]
    assert cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [{"a", "b"}]


def test_there_is_no_import_cycle():
    assert [c for c in cycles(import_graph()) if c not in TOLERATED] == []


def test_lower_floors_never_import_higher_ones():
    up = sorted(f"{m} -> {d}" for m, deps in import_graph().items() if _floor(m) in LOWER
                for d in deps if _floor(d) in HIGHER)
    assert up == []


def test_controllers_and_tuning_never_see_a_scenario():
    for m, deps in import_graph().items():
        if _floor(m) == "controllers":
            assert not any(_floor(d) == "scenario" for d in deps), m
    text = (PACKAGE / "controllers" / "tuning.py").read_text(encoding="utf-8")
    assert "scenario." not in text.replace("afcontrol.scenario.design", "")
