"""The package's modules import one way: no module imports another that imports it back.

Every ``import`` statement of every module is read with :mod:`ast` (also those inside
functions, which run later but still make the two modules depend on each other), so
the test does not depend on what happens to be imported first.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "sklearn_ihgmm"


def _module_names():
    names = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names[".".join(parts)] = path
    return names


def _imports(name, path, modules):
    """The package modules that module ``name`` imports, anywhere in its code."""
    is_package = path.name == "__init__.py"
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from the module's package, up level - 1
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                base = ".".join(base + ([node.module] if node.module else []))
            else:
                base = node.module
            # ``from package import submodule`` imports the submodule
            subs = [f"{base}.{alias.name}" for alias in node.names]
            targets = [s for s in subs if s in modules] or [base]
            if len(targets) < len(subs):  # some names are not modules: the package too
                targets.append(base)
        else:
            continue
        found.update(t for t in targets if t in modules and t != name)
    return found


def _graph():
    modules = _module_names()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def test_the_import_reader_sees_relative_imports_inside_functions():
    graph = _graph()
    assert "sklearn_ihgmm.maps._map" in graph["sklearn_ihgmm.maps"]
    assert "sklearn_ihgmm._estimator" in graph["sklearn_ihgmm.maps._map"]  # in a method
    assert "sklearn_ihgmm._wire" in graph["sklearn_ihgmm.maps._delta"]  # from .. import
    assert "sklearn_ihgmm._frames" in graph["sklearn_ihgmm._rosbag"]


def test_no_two_modules_import_each_other():
    graph = _graph()
    pairs = sorted(
        (a, b) for a, targets in graph.items() for b in targets if a < b and a in graph[b]
    )
    assert pairs == [], "modules that import each other: " + ", ".join(
        f"{a} <-> {b}" for a, b in pairs
    )


def test_no_import_cycle():
    """No longer circle either (a imports b imports c imports a)."""
    graph = _graph()
    state, stack, cycles = {}, [], []

    def visit(node):  # depth-first; a back edge closes a cycle
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                cycles.append(stack[stack.index(nxt) :] + [nxt])
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node)
    assert cycles == [], "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_render_and_registration_stay_below_the_map():
    """They take a map by duck typing (its mixture arrays), so neither imports maps/."""
    graph = _graph()
    for name in ("sklearn_ihgmm.render", "sklearn_ihgmm.registration"):
        above = {
            m for m in graph[name] if m.startswith(("sklearn_ihgmm.maps", "sklearn_ihgmm.fusion"))
        }
        assert above == set(), f"{name} imports {sorted(above)}"
