"""The import graph of ``jaxmpc/`` is a graph of floors: no module imports, directly or
through others, a module that imports it back. Every import counts: at the top of a module,
inside a function (the command line's lazy ones) and under ``TYPE_CHECKING``, so that no
type-only import climbs a floor either. The checker is shown to fail on a package that
has such a cycle."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "jaxmpc"


def import_graph(package: Path) -> dict[str, set[str]]:
    """``{module: modules of the package it imports}`` for every ``.py`` file under
    ``package`` (``from package import name`` counts as the module ``name`` when there is
    one; the package's own ``__init__`` is left out: it imports nothing eagerly)."""
    root = package.name
    modules = {}
    for path in package.rglob("*.py"):
        parts = path.relative_to(package.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        modules[name] = path
    graph = {}
    for name, path in modules.items():
        here = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = here
                for _ in range(max(node.level - 1, 0)):
                    base = base.rpartition(".")[0]
                module = (f"{base}.{node.module}" if node.module else base) if node.level \
                    else (node.module or "")
                candidates = [module] + [f"{module}.{alias.name}" for alias in node.names]
            elif isinstance(node, ast.Import):
                candidates = [alias.name for alias in node.names]
            else:
                continue
            found |= {c for c in candidates if c in modules and c not in (name, root)}
        graph[name] = found
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of ``graph`` with more than one module (Tarjan's
    algorithm, iterative), each sorted."""
    index, low, on_stack, stack, found, counter = {}, {}, set(), [], [], 0
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
            elif child not in index:
                index[child] = low[child] = counter
                counter += 1
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(sorted(graph[child]))))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return found


def test_the_import_graph_of_jaxmpc_has_no_cycle():
    graph = import_graph(PACKAGE)
    assert len(graph) > 40 and "jaxmpc.config" in graph["jaxmpc.steps"]
    assert cycles(graph) == []


def test_the_checker_finds_a_cycle_through_a_type_checking_import(tmp_path):
    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "sub" / "__init__.py").write_text("")
    (package / "schema.py").write_text("from pkg.sub.algorithm import run\n")
    (package / "sub" / "algorithm.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg import schema\n"
        "def run():\n    from ..leaf import value\n    return value\n")
    (package / "leaf.py").write_text("value = 1\n")
    graph = import_graph(package)
    assert graph["pkg.sub.algorithm"] == {"pkg.schema", "pkg.leaf"}
    assert cycles(graph) == [["pkg.schema", "pkg.sub.algorithm"]]
    (package / "sub" / "algorithm.py").write_text("from ..leaf import value\n")
    assert cycles(import_graph(package)) == []
