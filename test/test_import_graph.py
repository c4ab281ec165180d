"""No import cycles inside asv_sampling: imports between its modules run one way only.

Why: a circle (a imports b imports a) works only by the luck of which module is imported first, hides which part
depends on which, and keeps a part from being reused alone (the MAVLink side without ROS, a boat's bring-up
without the fleet). The check is static: every module's module-level imports (``if TYPE_CHECKING:`` blocks
included, since a type-only circle is still a circle in the design; imports inside functions are deliberate lazy
imports and not counted), resolved to asv_sampling modules, then every strongly connected component of more than
one module (or a module importing itself) is a cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = "asv_sampling"
ROOT = Path(__file__).resolve().parents[1] / PACKAGE

# Known cycles still allowed, each named with the issue that removes it (none today: issue 16 broke the last two,
# mavlink client <-> targets <-> vehicle and experiments methods <-> runner).
ALLOWED: set[frozenset[str]] = set()


def module_names() -> dict[str, Path]:
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _module_level(tree: ast.Module) -> list[ast.Import | ast.ImportFrom]:
    """Imports executed (or, under TYPE_CHECKING, named) at import time: not inside a function body."""
    found: list[ast.Import | ast.ImportFrom] = []
    todo: list[ast.AST] = list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            found.append(node)
        elif not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            todo.extend(ast.iter_child_nodes(node))
    return found


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The asv_sampling modules ``name`` imports at module level."""
    is_package = path.name == "__init__.py"
    package = name if is_package else name.rpartition(".")[0]
    out: set[str] = set()
    for node in _module_level(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        else:
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            # ``from x import y``: y is a submodule when there is one, else a name defined in x
            targets = [f"{source}.{a.name}" if f"{source}.{a.name}" in modules else source for a in node.names]
        for target in targets:
            while target and target not in modules:  # ``import a.b.c`` of a name: its nearest module
                target = target.rpartition(".")[0]
            if target.startswith(PACKAGE) and target != name:
                out.add(target)
    return out


def cycles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[frozenset[str]] = []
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
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = set()
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.add(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(frozenset(component))
    return found


def package_graph() -> dict[str, set[str]]:
    modules = module_names()
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def test_no_import_cycle_inside_the_package() -> None:
    found = cycles(package_graph())
    unexpected = [sorted(c) for c in found if c not in ALLOWED]
    assert not unexpected, "import cycles inside asv_sampling (break them: a small shared module, one direction): " + \
        "; ".join(" <-> ".join(c) for c in unexpected)


def test_the_allowed_exceptions_still_exist() -> None:
    """An allowed cycle that is gone must leave ALLOWED too, so the exception list never hides a new one."""
    found = set(cycles(package_graph()))
    gone = [sorted(c) for c in ALLOWED if c not in found]
    if gone:
        pytest.fail(f"allowed import cycle(s) no longer exist, delete them from ALLOWED: {gone}")


def test_the_check_sees_a_cycle_and_a_type_only_one(tmp_path) -> None:
    """The checker itself: a circle through a TYPE_CHECKING import and a relative import is found; a lazy import
    inside a function is not counted."""
    pkg = tmp_path / "asv_sampling" / "sub"
    pkg.mkdir(parents=True)
    (pkg.parent / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .b import thing\n")
    (pkg / "b.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .c import C\nthing = 1\n")
    (pkg / "c.py").write_text("from asv_sampling.sub import a\n\ndef lazy():\n    from . import d\n")
    (pkg / "d.py").write_text("from .c import lazy\n")
    modules = {}
    for path in sorted((tmp_path / "asv_sampling").rglob("*.py")):
        parts = list(path.relative_to(tmp_path).with_suffix("").parts)
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    graph = {n: imports_of(n, p, modules) for n, p in modules.items()}
    assert graph["asv_sampling.sub.c"] == {"asv_sampling.sub.a"}  # the lazy import is not an edge
    assert cycles(graph) == [frozenset({"asv_sampling.sub.a", "asv_sampling.sub.b", "asv_sampling.sub.c"})]
