"""The packages import one way (docs/architecture.md), counting imports inside functions.

Layers, lowest first: ``envs.world`` < ``envs.language`` < ``envs.tasks`` < ``envs.faces`` < ``envs``
(the package's own ``__init__``, the public constructors) < ``agents`` < ``benchmark``; ``tools``
(authoring, not installed) may use anything, and nothing of the runtime imports it. A module may
import its own layer and the layers below it, never one above, and no two modules import each other
through any chain.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("envs", "agents", "benchmark", "tools")
LAYERS = ("envs.world", "envs.language", "envs.tasks", "envs.faces", "envs", "agents", "benchmark", "tools")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    found = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            found[module_name(path)] = path
    return found


def imports(path: Path, known: dict[str, Path]) -> set[str]:
    """The project's modules that ``path`` imports anywhere in its body (functions included)."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            # ``from envs.language import grounded`` imports a module; ``from envs import make`` a name
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base for alias in node.names]
        else:
            continue
        for target in targets:
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                out.add(target)
    return out


def layer(module: str) -> int:
    """Index in :data:`LAYERS` of the most specific layer holding ``module``."""
    matches = [i for i, prefix in enumerate(LAYERS) if module == prefix or module.startswith(prefix + ".")]
    return max(matches, key=lambda i: len(LAYERS[i]))


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    known = modules()
    return {name: imports(path, known) for name, path in known.items()}


def test_the_graph_sees_imports_inside_functions(graph):
    # the oracle builds on the world's shortest paths, at module level; the evaluator imports the
    # registry inside a function: both are edges
    assert "envs.world.paths" in graph["agents.oracle"]
    assert "agents.registry" in graph["benchmark.evaluate"]
    assert {"envs.world", "envs.language", "envs.tasks", "envs.faces"} <= {m.rpartition(".")[0] for m in graph}


def test_no_module_imports_a_layer_above_its_own(graph):
    upward = sorted(f"{a} -> {b}" for a, targets in graph.items() for b in targets if layer(b) > layer(a))
    assert not upward, "imports that go up a layer:\n" + "\n".join(upward)


def test_there_is_no_import_cycle(graph):
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, "modules that import each other (through any chain): " + "; ".join(map(str, cycles))
