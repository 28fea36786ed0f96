"""The package's import graph, built from the sources: no cycle, and no arrow running up.

Every import counts, at module level or inside a function (a function-level import hides a
cycle; it does not remove it), except those under ``if TYPE_CHECKING:`` (annotations only,
never run). The layers are those of docs/architecture.md; a module may import its own layer
and the layers below.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "pmarm"

#: lowest first; a module belongs to the longest prefix that names it
LAYERS = (
    ("pmarm._validate", "pmarm._config", "pmarm._io", "pmarm._version", "pmarm._numba_cache",
     "pmarm._records", "pmarm._pairwise", "pmarm._defaults"),
    ("pmarm.kinematics",),
    ("pmarm.sensors", "pmarm.actuators"),
    ("pmarm.plants",),
    ("pmarm.control",),
    ("pmarm.experiment",),
    ("pmarm.report",),
    ("pmarm.pipeline", "pmarm._outputs", "pmarm.hardware", "pmarm.envs"),
    ("pmarm.cli",),
    ("pmarm",),
)


def _modules() -> dict[str, Path]:
    mods = {}
    for f in SRC.rglob("*.py"):
        parts = list(f.relative_to(SRC.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = f
    return mods


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    """ids of the import nodes under ``if TYPE_CHECKING:``."""
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            test = node.test
            name = test.id if isinstance(test, ast.Name) else getattr(test, "attr", None)
            if name == "TYPE_CHECKING":
                for sub in node.body:
                    skip.update(id(n) for n in ast.walk(sub))
    return skip


def import_graph() -> dict[str, set[str]]:
    """``module -> modules of pmarm it imports`` (``from pkg import mod`` names ``pkg.mod``)."""
    mods = _modules()
    graph = {}
    for name, path in mods.items():
        tree = ast.parse(path.read_text(), str(path))
        skip = _type_checking_nodes(tree)
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        out = set()
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[:len(base) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                for alias in node.names:
                    sub = f"{target}.{alias.name}"
                    out.add(sub if sub in mods else target)
            elif isinstance(node, ast.Import):
                out.update(alias.name for alias in node.names)
        graph[name] = {m for m in out if m in mods and m != name}
    return graph


def layer(module: str) -> int:
    best, length = None, -1
    for i, names in enumerate(LAYERS):
        for prefix in names:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > length:
                best, length = i, len(prefix)
    if best is None:
        raise AssertionError(f"{module} is in no layer of docs/architecture.md; add it to LAYERS")
    return best


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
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


def test_the_import_graph_has_no_cycle():
    assert cycles(import_graph()) == []


def test_no_import_runs_up_the_layers():
    graph = import_graph()
    up = sorted(f"{m} -> {o}" for m, deps in graph.items() for o in deps if layer(o) > layer(m))
    assert up == []


def test_the_checks_see_a_cycle_and_an_upward_arrow():
    """The two checks above can fail: a planted cycle and a planted upward import are found."""
    graph = import_graph()
    graph["pmarm.kinematics.pcc"] = graph["pmarm.kinematics.pcc"] | {"pmarm.kinematics.arm"}
    assert ["pmarm.kinematics.arm", "pmarm.kinematics.pcc"] in cycles(graph)
    assert layer("pmarm.experiment.simulate") > layer("pmarm.control.ilbc")
    with pytest.raises(AssertionError, match="no layer"):
        layer("numpy")


def test_function_level_imports_are_counted(tmp_path):
    """An import inside a function is an edge like any other; one under TYPE_CHECKING is not."""
    src = ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .arm import Arm\n"
           "def f():\n    from .ik import solve\n")
    tree = ast.parse(src)
    skip = _type_checking_nodes(tree)
    names = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and id(n) not in skip]
    assert names == ["typing", "ik"]
