"""The layers point one way: the import graph of every module, read with ast (nothing is executed;
imports inside functions count too), has no cycle between modules, none between packages (each module
counted in its parent package), and no import against the layer table. docs/architecture.md and the
README show the same table."""

from __future__ import annotations

import ast
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
ROOTS = ("rpr_interfaces", "rpr_sim", "rpr_controllers", "rpr_arm", "bench")

# layer -> the layers its modules may import (its own included)
ALLOWED: dict[str, frozenset[str]] = {
    "interfaces": frozenset({"interfaces"}),
    "model": frozenset({"model", "interfaces"}),
    "laws": frozenset({"laws", "model"}),
    "world": frozenset({"world", "model"}),
    "nodes": frozenset({"nodes", "laws", "world", "model", "interfaces"}),
    "tools": frozenset({"tools", "nodes", "laws", "world", "model", "interfaces"}),
}
PLACES = {  # module prefix -> layer; the longest prefix wins
    "rpr_interfaces": "interfaces",
    "rpr_sim.model": "model",
    "rpr_sim.world": "world",
    "rpr_sim.nodes": "nodes",
    "rpr_controllers.nodes": "nodes",
    "rpr_controllers": "laws",
    "rpr_sim.tools": "tools",
    "rpr_arm.testing": "tools",  # the test kit for users' laws (a pytest plugin)
    "bench": "tools",
}
CONTAINERS = {"rpr_sim", "rpr_arm"}  # packages that only hold layers: their __init__ imports nothing of the project


def module_files() -> dict[str, Path]:
    out: dict[str, Path] = {}
    for root in ROOTS:
        for path in sorted((REPO / root).rglob("*.py")):
            parts = list(path.relative_to(REPO).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def imports_of(name: str, path: Path, modules: Iterable[str]) -> set[str]:
    """The project modules that ``name`` imports anywhere in its file."""
    known = set(modules)
    package = name if is_package(path) else name.rpartition(".")[0]
    found: set[str] = set()

    def nearest(target: str) -> str | None:
        while target:
            if target in known:
                return target
            target = target.rpartition(".")[0]
        return None

    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if (hit := nearest(alias.name)) is not None:
                    found.add(hit)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            for alias in node.names:
                full = f"{base}.{alias.name}"
                hit = full if full in known else nearest(base)
                if hit is not None:
                    found.add(hit)
    found.discard(name)
    return found


def import_graph() -> dict[str, set[str]]:
    files = module_files()
    return {name: imports_of(name, path, files) for name, path in files.items()}


def layer_of(module: str) -> str | None:
    best = max((p for p in PLACES if module == p or module.startswith(p + ".")), key=len, default=None)
    return PLACES[best] if best else None


def package_of(module: str, files: Mapping[str, Path]) -> str:
    return module if is_package(files[module]) else module.rpartition(".")[0] or module


def cycles(graph: Mapping[str, Iterable[str]]) -> list[list[str]]:
    """The strongly connected components with more than one node (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = 0

    def visit(v: str) -> None:
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def package_graph(graph: Mapping[str, Iterable[str]], files: Mapping[str, Path]) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for module, targets in graph.items():
        src = package_of(module, files)
        edges = out.setdefault(src, set())
        edges.update(t for t in (package_of(t, files) for t in targets) if t != src)
    return out


def violations(graph: Mapping[str, Iterable[str]]) -> list[str]:
    out = []
    for module, targets in sorted(graph.items()):
        src = layer_of(module)
        if module in CONTAINERS:
            out += [f"{module} -> {t}: a container package imports nothing" for t in sorted(targets)]
            continue
        if src is None:
            out.append(f"{module}: in no layer (see PLACES)")
            continue
        for t in sorted(targets):
            dst = layer_of(t)
            if dst is not None and dst not in ALLOWED[src]:
                out.append(f"{module} ({src}) -> {t} ({dst})")
    return out


# --- the checker can fail ----------------------------------------------------------------------------

def test_the_cycle_finder_finds_a_cycle_and_only_cycles():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set(), "c": {"b"}}) == []


def test_the_layer_check_refuses_an_upward_import():
    assert violations({"rpr_interfaces.wire": {"rpr_sim.tools.core_loop"}}) == [
        "rpr_interfaces.wire (interfaces) -> rpr_sim.tools.core_loop (tools)"]
    assert violations({"rpr_controllers.base": {"rpr_sim.world.plant"}}) == [
        "rpr_controllers.base (laws) -> rpr_sim.world.plant (world)"]
    assert violations({"rpr_sim.stray": set()}) == ["rpr_sim.stray: in no layer (see PLACES)"]


def test_imports_inside_functions_and_relative_imports_count(tmp_path):
    src = tmp_path / "m.py"
    src.write_text("def f():\n    from rpr_sim.tools import core_loop\n    from . import plant\n")
    found = imports_of("rpr_sim.world.m", src, {"rpr_sim.tools.core_loop", "rpr_sim.world.plant", "rpr_sim.tools"})
    assert found == {"rpr_sim.tools.core_loop", "rpr_sim.world.plant"}


# --- the tree ------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph()


def test_every_module_is_in_a_layer(graph):
    stray = [m for m in graph if layer_of(m) is None and m not in CONTAINERS]
    assert not stray, f"modules in no layer: {stray}"


def test_no_cycle_between_modules(graph):
    assert cycles(graph) == []


def test_no_cycle_between_packages(graph):
    assert cycles(package_graph(graph, module_files())) == []


def test_no_import_against_the_layer_table(graph):
    assert violations(graph) == []


def test_the_model_needs_numpy_and_pinocchio_alone():
    """Third-party imports of the model layer: numpy, Pinocchio, PyYAML and the standard library
    (ament_index_python only inside config_dir's fallback, for an installed package's share/)."""
    allowed = {"numpy", "pinocchio", "yaml", "ament_index_python", "__future__"}
    import sys

    stdlib = set(sys.stdlib_module_names)
    bad = []
    for name, path in module_files().items():
        if layer_of(name) != "model":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            roots = ([a.name.split(".")[0] for a in node.names] if isinstance(node, ast.Import)
                     else [(node.module or "").split(".")[0]] if isinstance(node, ast.ImportFrom) and not node.level
                     else [])
            bad += [f"{name}: {r}" for r in roots if r not in allowed | stdlib | set(ROOTS)]
    assert not bad


def _table(text: str) -> dict[str, frozenset[str]]:
    """The layer table of a Markdown file: rows '| layer | where | may import |'."""
    rows = {}
    for line in text.splitlines():
        cells = [c.strip().strip("*`") for c in line.strip().strip("|").split("|")]
        if len(cells) >= 3 and cells[0] in ALLOWED:
            words = set(re.findall(r"[a-z]+", cells[-1].lower()))
            rows[cells[0]] = frozenset(words & set(ALLOWED)) | {cells[0]}
    return rows


@pytest.mark.parametrize("doc", ["README.md", "docs/architecture.md"])
def test_the_docs_show_the_layer_table(doc):
    rows = _table((REPO / doc).read_text(encoding="utf-8"))
    assert rows == ALLOWED, f"{doc}'s layer table differs from test_layers.ALLOWED"
