"""The product's modules import one another without a circle (issue #46: "the import graph among the
product's modules, lazy imports included, has no circle").

The graph is static: every ``import``/``from ... import`` statement of each module of the product's packages
(``assets``, ``scenes``, ``grasping``, ``grounding``, ``hifics_sim``), wherever it stands (a function body, an
``if``, a ``try``), is an edge to the product module it names. How an import is counted:

- ``import a.b.c`` is an edge to ``a.b.c``, not to ``a`` and ``a.b``: Python runs the parents' ``__init__``
  first, but a package running its submodules is the package's business, not a circle.
- ``from a.b import x`` is an edge to ``a.b.x`` when that is a module, else to ``a.b`` (the names ``x`` of
  its ``__init__``). So ``hifics_sim/__init__`` importing ``hifics_sim.env`` on first use is one edge,
  and a circle only when ``hifics_sim.env``, or a module it imports, imports a name of
  ``hifics_sim/__init__`` back.
- Relative imports are resolved against the importing module's package.
- A string that is exactly a dotted product module's name is an edge to it: a module imported by name,
  ``import_module(NAME)`` or a table of such names (``hifics_sim/__init__``'s front door, ``hifics_sim.cli``'s
  commands), unless it is the module's own package (``resources.files("hifics_sim.bench")``).
- A plug-in named by string (``"grounding.hybrid:HybridGrounder.create"`` in the grounder registry,
  imported when asked for) is no edge: that is how a registry names what it does not import, and
  what the registered module imports (the registry, to build its parts by name) is no circle.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("assets", "scenes", "grasping", "grounding", "hifics_sim")

# Circles outside grounding/ that exist today, each as the set of modules of its strongly connected
# component. They are to be removed (issue #46), then struck from here; a new circle, or one of these
# growing, fails the test.
KNOWN_CYCLES: list[frozenset[str]] = []  # none left: keep it so


def product_modules(root: Path = ROOT) -> dict[str, Path]:
    """Module name -> file, for every module of the product's packages (a package is its ``__init__``)."""
    modules = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join(parts)] = path
    return modules


def _imported(node: ast.AST, module: str, is_package: bool, modules: dict[str, Path]) -> set[str]:
    """The product modules one import statement names (see the module doc)."""
    targets: set[str] = set()
    if isinstance(node, ast.Import):
        targets = {alias.name for alias in node.names}
    elif isinstance(node, ast.ImportFrom):
        if node.level:
            package = module.split(".") if is_package else module.split(".")[:-1]
            base = ".".join(package[: len(package) - (node.level - 1)] + ([node.module] if node.module else []))
        else:
            base = node.module or ""
        for alias in node.names:
            submodule = f"{base}.{alias.name}"
            targets.add(submodule if submodule in modules else base)
    return {target for target in targets if target in modules}


def _names_a_module(node: ast.AST, module: str, modules: dict[str, Path]) -> bool:
    """Whether ``node`` is a string that is a dotted product module's name: one imported by name
    (``import_module(NAME)``, or a table of names, as ``hifics_sim/__init__``'s), other than the module's
    own package (``resources.files("hifics_sim.bench")`` in a module of ``hifics_sim.bench``)."""
    if not (isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in modules):
        return False
    return "." in node.value and not module.startswith(node.value + ".")


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """Module -> the product modules it imports, anywhere in its file."""
    modules = product_modules(root)
    graph = {}
    for module, path in modules.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        is_package = path.name == "__init__.py"
        edges: set[str] = set()
        for node in ast.walk(tree):
            edges |= _imported(node, module, is_package, modules)
            if _names_a_module(node, module, modules):
                edges.add(node.value)
        edges.discard(module)
        graph[module] = edges
    return graph


def cycles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iteratively)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, successors = work[-1]
            for successor in successors:
                if successor not in index:
                    index[successor] = low[successor] = len(index)
                    stack.append(successor)
                    on_stack.add(successor)
                    work.append((successor, iter(sorted(graph[successor]))))
                    break
                if successor in on_stack:
                    low[node] = min(low[node], index[successor])
            else:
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


def a_circle(graph: dict[str, set[str]], component: frozenset[str]) -> list[str]:
    """One circle through the component's first module, as the modules along it (first = last)."""
    start = min(component)
    paths = {start: [start]}
    queue = [start]
    while queue:  # breadth first: the shortest way back to start
        node = queue.pop(0)
        for successor in sorted(graph[node] & component):
            if successor == start:
                return paths[node] + [start]
            if successor not in paths:
                paths[successor] = paths[node] + [successor]
                queue.append(successor)
    raise AssertionError(f"{sorted(component)} is no strongly connected component")


def describe(graph: dict[str, set[str]], components: list[frozenset[str]]) -> str:
    return "\n".join(f"  {' -> '.join(a_circle(graph, c))}  (component: {', '.join(sorted(c))})" for c in components)


def test_the_graph_sees_the_imports_it_should():
    graph = import_graph()
    assert "grounding.base" in graph["grounding.oracle"]  # a top-level import
    assert "hifics_sim.env" in graph["hifics_sim"]  # the package's import on first use, inside a function
    assert "grounding.hifics" in graph["grounding"]  # from grounding import hifics: the submodule


def test_the_cycle_finder_finds_circles():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a", "e"}, "e": {"d"}, "f": set()}
    assert sorted(map(sorted, cycles(graph))) == [["a", "b", "c"], ["d", "e"]]
    assert a_circle(graph, frozenset("abc")) == ["a", "b", "c", "a"]


def test_grounding_imports_without_a_circle():
    graph = import_graph()
    found = [c for c in cycles(graph) if any(m == "grounding" or m.startswith("grounding.") for m in c)]
    assert not found, "import circles through grounding/:\n" + describe(graph, found)


def test_no_new_import_circle_in_the_product():
    graph = import_graph()
    new = [c for c in cycles(graph) if c not in KNOWN_CYCLES]
    assert not new, "new import circles (import lazily by string, or move the shared code down a layer):\n" + describe(
        graph, new
    )
