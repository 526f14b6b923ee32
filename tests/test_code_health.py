"""Checks on the source tree itself, so that CI catches what ruff does not."""

from __future__ import annotations

import ast
from collections import Counter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("jaxcam", "tests", "benchmarks", "experiments")


def _modules() -> list[Path]:
    return sorted(path for package in PACKAGES for path in (ROOT / package).rglob("*.py"))


def top_level_names_defined_twice(source: str) -> list[str]:
    """Names that two top-level ``def``/``class`` statements of one module define: the later
    one silently replaces the earlier (ruff's F811 misses it when nothing reads the first)."""
    tree = ast.parse(source)
    definitions = (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)
    counts = Counter(node.name for node in tree.body if isinstance(node, definitions))
    return sorted(name for name, count in counts.items() if count > 1)


def test_the_check_finds_a_second_definition():
    source = "def f():\n    return 1\n\n\nclass C:\n    pass\n\n\ndef f():\n    return 2\n"
    assert top_level_names_defined_twice(source) == ["f"]
    assert top_level_names_defined_twice("def f():\n    pass\n\n\ndef g():\n    pass\n") == []


def test_the_tree_has_modules_to_check():
    names = {path.relative_to(ROOT).as_posix() for path in _modules()}
    assert {"jaxcam/mapping.py", "tests/test_code_health.py", "benchmarks/harness.py"} <= names


@pytest.mark.parametrize("path", _modules(), ids=lambda path: path.relative_to(ROOT).as_posix())
def test_no_module_defines_a_top_level_name_twice(path):
    assert top_level_names_defined_twice(path.read_text()) == [], f"{path.relative_to(ROOT)} redefines them"


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def jaxcam_imports(only_top_level: bool) -> dict[str, set[str]]:
    """module -> the jaxcam modules it imports (``from package import submodule`` counts as the submodule);
    ``only_top_level``: the imports that run when the module is imported, not those inside functions."""
    modules = {_module_name(path): path for path in (ROOT / "jaxcam").rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text())
        found = set()
        for node in (tree.body if only_top_level else ast.walk(tree)):
            if isinstance(node, ast.Import):
                found |= {alias.name for alias in node.names if alias.name in modules}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("jaxcam"):
                found |= {f"{node.module}.{alias.name}" if f"{node.module}.{alias.name}" in modules else node.module
                          for alias in node.names}
        graph[name] = found - {name}
    return graph


def a_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` (the modules in order, the first repeated at the end), or None."""
    state: dict[str, str] = {}
    path: list[str] = []

    def visit(name):
        state[name] = "open"
        path.append(name)
        for other in sorted(graph.get(name, ())):
            if state.get(other) == "open":
                return path[path.index(other):] + [other]
            if other not in state and (cycle := visit(other)):
                return cycle
        state[name] = "done"
        path.pop()
        return None

    return next((cycle for name in sorted(graph) if name not in state and (cycle := visit(name))), None)


# Lazy imports that load an optional extra's module by name (the MJX embodiment), whose module imports back
# the interface it plugs into: not a circle a module works around.
PLUGIN_LOADS = {("jaxcam.embodiment", "jaxcam.mjx.embodiment"), ("jaxcam.mjx", "jaxcam.mjx.embodiment")}


def test_the_cycle_check_finds_a_cycle():
    assert a_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert a_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_jaxcam_has_no_import_cycle_not_even_through_a_lazy_import():
    assert a_cycle(jaxcam_imports(only_top_level=True)) is None
    graph = jaxcam_imports(only_top_level=False)
    for importer, imported in PLUGIN_LOADS:
        graph[importer].discard(imported)
    assert a_cycle(graph) is None, "a function-level import that dodges a circle: move the shared names lower"
