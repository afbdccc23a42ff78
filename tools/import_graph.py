"""The module-to-module import graph of src/evoseed: modules, arrows and layers.

Read with ``ast`` (nothing is imported). Every ``import evoseed...`` and ``from ... import`` in a
module counts, at the top level or inside a function, relative imports resolved. Nodes are modules;
``pkg/__init__.py`` is the module ``pkg``. ``from pkg import name`` is an arrow to ``pkg.name`` when
that is a module, otherwise to ``pkg``. An arrow from a module to its own package (``pkg.a`` importing
``pkg``, which a package's ``__init__`` re-exporting ``pkg.a`` would turn into a cycle) does not count;
a package's ``__init__`` re-exporting its modules does count (those arrows are real imports).

By default a sub-package (``evoseed.es``, ``evoseed.bench.scale``...) is one node: the modules at the
package root and the sub-packages one level down are the nodes, and only arrows between two of them
count (a package's imports of its own modules do not). This is the rule that reproduces the figures
the issue gave for commit c14e711 (10 layers, about 100 arrows: this tool reads 96 there); the deepest
sub-package is counted as one, ``evoseed.bench.scale`` inside ``evoseed.bench``. ``--modules`` counts
every module as a node instead. The layers are the number of nodes on the longest import path (a node
importing nothing of evoseed is layer 1); cycles, if any, are reported and broken where found.

    python tools/import_graph.py [--src SRC] [--modules] [--layers] [--dot]
"""

import argparse
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def module_name(path: Path, package: Path) -> str:
    parts = list(path.relative_to(package.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def read_graph(package: Path) -> dict[str, set[str]]:
    """{module: the evoseed modules it imports}."""
    modules = {module_name(p, package): p for p in package.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        own = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = own.split(".")[: len(own.split(".")) - node.level + 1]
                    base = ".".join(anchor + ([base] if base else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
            else:
                continue
            for target in targets:
                while target and target not in modules:  # "import evoseed.es.noise as x" names a module
                    target = target.rpartition(".")[0]
                if target and target != name and not name.startswith(target + "."):
                    found.add(target)
        graph[name] = found
    return graph


def by_package(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The graph with every sub-package of evoseed folded into one node."""
    def node(name: str) -> str:
        return ".".join(name.split(".")[:2])

    folded: dict[str, set[str]] = {}
    for name, targets in graph.items():
        folded.setdefault(node(name), set()).update(node(t) for t in targets if node(t) != node(name))
    return folded


def layers(graph: dict[str, set[str]]) -> tuple[dict[str, int], list[list[str]]]:
    """({module: its layer}, the cycles met)."""
    depth: dict[str, int] = {}
    on_path: list[str] = []
    cycles = []

    def visit(name: str) -> int:
        if name in depth:
            return depth[name]
        on_path.append(name)
        below = 0
        for other in sorted(graph[name]):
            if other in on_path:
                cycles.append(on_path[on_path.index(other):] + [other])
                continue
            below = max(below, visit(other))
        on_path.pop()
        depth[name] = below + 1
        return depth[name]

    for name in sorted(graph):
        visit(name)
    return depth, cycles


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--src", type=Path, default=ROOT / "src", help="folder holding the evoseed package")
    parser.add_argument("--modules", action="store_true", help="every module a node (default: sub-packages folded)")
    parser.add_argument("--dot", action="store_true", help="print the graph in Graphviz dot")
    parser.add_argument("--layers", action="store_true", help="list the modules of each layer")
    args = parser.parse_args(argv)
    graph = read_graph(args.src / "evoseed")
    if not args.modules:
        graph = by_package(graph)
    depth, cycles = layers(graph)
    if args.dot:
        print("digraph evoseed {")
        for name in sorted(graph):
            for other in sorted(graph[name]):
                print(f'  "{name}" -> "{other}";')
        print("}")
        return 0
    print(f"{'modules' if args.modules else 'nodes'} {len(graph)}  arrows {sum(map(len, graph.values()))}  layers {max(depth.values())}")
    for cycle in cycles:
        print("cycle: " + " -> ".join(cycle))
    if args.layers:
        for level in range(max(depth.values()), 0, -1):
            print(f"{level:3d} " + " ".join(sorted(n for n, d in depth.items() if d == level)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
