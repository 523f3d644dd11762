"""The package's import graph: no module imports itself back through any chain (imports inside functions count)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"


def module_files() -> dict[str, Path]:
    """Every module of dexgys by dotted name (a package by its own name)."""
    mods = {}
    for path in sorted((SRC / "dexgys").rglob("*.py")):
        parts = path.relative_to(SRC).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        mods[name] = path
    return mods


def imported(name: str, path: Path, known: set[str]) -> set[str]:
    """The dexgys modules one module imports, anywhere in its body."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            # `from pkg import mod` imports the module pkg.mod; `from mod import name` imports mod.
            targets = [module] + [f"{module}.{a.name}" for a in node.names]
        else:
            continue
        out.update(t for t in targets if t in known and t != name)
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[v] = min(low[v], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    found.append(sorted(comp))
    return found


def import_graph() -> dict[str, set[str]]:
    """dexgys module -> the dexgys modules it imports."""
    mods = module_files()
    return {name: imported(name, path, set(mods)) for name, path in mods.items()}


def test_cycle_finder_finds_a_cycle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [["a", "b", "c"]]


def test_no_import_cycle() -> None:
    found = cycles(import_graph())
    assert not found, "import cycles: " + "; ".join(" <-> ".join(c) for c in found)


@pytest.mark.parametrize("name", ["dexgys.objects.asset", "dexgys.cli.main"])
def test_graph_sees_the_imports(name: str) -> None:
    # A walker that saw no edges would pass the cycle test vacuously.
    assert import_graph()[name]


# The layers of docs/architecture.md: a package may import packages of lower layers only (and its own).
LAYERS: dict[str, int] = {
    "errors": 0,
    "atomic": 0,
    "config": 0,
    "geometry": 0,
    "assets": 0,
    "cluster": 0,
    "_gl": 0,
    "hands": 1,
    "objects": 1,
    "metrics": 2,
    "sim": 3,
    "synthesis": 3,
    "viz": 4,
    "data": 5,
    "language": 6,
    "models": 7,
    "training": 8,
    "inference": 8,
    "build": 9,
    "report": 9,
    "robot": 9,
    "cli": 10,
    "dexgys": 10,
}
# Packages of one layer that may import each other (none of them imports the other back).
SAME_LAYER = {
    ("atomic", "errors"),
    ("config", "errors"),
    ("assets", "errors"),
    ("cluster", "errors"),
    ("assets", "atomic"),
    ("config", "atomic"),
}


def package_of(module: str) -> str:
    """The top-level dexgys package of a module (`dexgys` for the package root itself)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "dexgys"


def layer_violations(graph: dict[str, set[str]]) -> list[str]:
    """Imports that go up a layer or sideways without being listed in SAME_LAYER."""
    bad = []
    for src, targets in sorted(graph.items()):
        a = package_of(src)
        for dst in sorted(targets):
            b = package_of(dst)
            if a == b:
                continue
            if LAYERS[b] > LAYERS[a] or (LAYERS[b] == LAYERS[a] and (a, b) not in SAME_LAYER):
                bad.append(f"{src} -> {dst}")
    return bad


def test_every_package_has_a_layer() -> None:
    assert {package_of(m) for m in module_files()} <= set(LAYERS)


def test_layer_check_finds_an_upward_import() -> None:
    assert layer_violations({"dexgys.hands.model": {"dexgys.sim.scene"}}) == ["dexgys.hands.model -> dexgys.sim.scene"]


def test_no_import_goes_up_a_layer() -> None:
    bad = layer_violations(import_graph())
    assert not bad, "imports against the layers of docs/architecture.md: " + "; ".join(bad)
