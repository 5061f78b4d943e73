"""The package's shape: no import cycle, leaves that stay leaves, an explicit public API, short modules.

The import graph is read from the source (every ``import`` and ``from ... import`` of a graspjax
module, function-local ones included), so a cycle hidden inside a function is found too.
"""

from __future__ import annotations

import ast
import pathlib

import pytest

import graspjax

PACKAGE = pathlib.Path(graspjax.__file__).parent
MAX_LINES = 500  # a longer module says why in its docstring ("Longer than 500 lines: ...")


def _module_name(path: pathlib.Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _modules() -> dict[str, pathlib.Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _imports(path: pathlib.Path, modules: dict) -> set[str]:
    """The graspjax modules ``path`` imports (``from graspjax.a import b`` counts graspjax.a.b when
    that is a module, else graspjax.a)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name in modules)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0 and node.module.startswith("graspjax"):
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                out.add(sub if sub in modules else node.module)
    return out


def import_graph() -> dict[str, set[str]]:
    modules = _modules()
    graph = {}
    for name, path in modules.items():
        deps = _imports(path, modules)
        # a package's __init__ is executed by importing any of its modules, but an edge into it only
        # counts when a module imports names from it directly
        graph[name] = {d for d in deps if d != name}
    return graph


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    colour, stack = {}, []

    def visit(n):
        colour[n] = "grey"
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if m == "graspjax":  # the top-level API imports everything; nothing may import it back
                continue
            if colour.get(m) == "grey":
                return stack[stack.index(m):] + [m]
            if m not in colour:
                found = visit(m)
                if found:
                    return found
        stack.pop()
        colour[n] = "black"
        return None

    for n in sorted(graph):
        if n not in colour:
            found = visit(n)
            if found:
                return found
    return None


def test_the_import_graph_has_no_cycle():
    graph = import_graph()
    assert len(graph) > 30  # the walk found the package's modules
    assert _find_cycle(graph) is None, " -> ".join(_find_cycle(graph))


def test_the_cycle_finder_finds_a_cycle():
    assert _find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


@pytest.mark.parametrize("leaf", ["graspjax.io.files", "graspjax.status", "graspjax._version"])
def test_leaves_import_nothing_from_the_package(leaf):
    assert import_graph()[leaf] == set()


def test_only_the_cli_and_the_top_level_import_the_top_level_package():
    """Inside the package, modules import each other, never ``graspjax`` itself (which imports
    everything): the command line is the one exception, for ``graspjax.__version__``-style uses."""
    offenders = [m for m, deps in import_graph().items() if "graspjax" in deps and not m.startswith("graspjax.cli")]
    assert offenders == []


def test_stages_import_only_earlier_stages():
    """model <- grasp <- optimize <- verify <- cli (solvers, io.config and io.files serve all)."""
    order = {"model": 0, "grasp": 1, "solvers": 1, "optimize": 2, "verify": 3, "io": 3, "cli": 4}
    order["solvers"] = 0  # the linear algebra and its precision switch serve every stage
    allowed_everywhere = {"graspjax.io.config", "graspjax.io.files", "graspjax.io.checkpoint", "graspjax.io.trace_cache", "graspjax.status",
                          "graspjax._validation", "graspjax._version", "graspjax._xla_flags"}
    # the MJX distances as the optimizer's non-penetration rows (problem.clearance = "mjx")
    allowed_edges = {("graspjax.optimize.problem", "graspjax.verify.mjx_check"),
                     ("graspjax.optimize.formulations", "graspjax.verify.mjx_check")}
    bad = []
    for m, deps in import_graph().items():
        parts = m.split(".")
        if len(parts) < 3 or parts[1] not in order:
            continue
        for d in deps:
            dp = d.split(".")
            if d in allowed_everywhere or len(dp) < 2 or dp[1] not in order or (m, d) in allowed_edges:
                continue
            if order[dp[1]] > order[parts[1]]:
                bad.append(f"{m} -> {d}")
    assert bad == []


def test_public_api_is_explicit():
    names = graspjax.__all__
    assert len(names) == len(set(names))
    assert 40 <= len(names) <= 64, len(names)  # issue 34: the names a user needs, about 40-60 (+2 for issue 38's file hands)
    for n in names:
        assert hasattr(graspjax, n), n
    src = (PACKAGE / "__init__.py").read_text()
    assert "import *" not in src
    assert "cli" not in {n.split(".")[0] for n in names}
    # every result type a public function returns is public too
    for t in ("SweepResult", "GraspEvaluation", "GraspChecks", "ALResult", "GFOResult", "SGIResult",
              "ContactReport", "PhysicsReport", "Clearances", "IKSolution", "Sensitivities"):
        assert t in names


def test_no_star_imports_anywhere():
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                assert all(a.name != "*" for a in node.names), path


def test_long_modules_say_why():
    long = []
    for name, path in _modules().items():
        text = path.read_text()
        n = text.count("\n")
        doc = ast.get_docstring(ast.parse(text)) or ""
        if n > MAX_LINES and "Longer than 500 lines:" not in doc:
            long.append(f"{name} ({n} lines)")
    assert long == []
