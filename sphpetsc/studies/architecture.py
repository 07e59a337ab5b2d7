"""The package's import graph, read from its source: modules, sizes, cycles, private names
imported across modules, and which modules import mpi4py or petsc4py.

``python -m sphpetsc.studies.architecture [PACKAGE_DIR]`` prints the table of
``docs/results/architecture.md``; ``tests/test_architecture.py`` holds the package to it.
It reads files with :mod:`ast` and imports nothing, so it can read an older checkout too.
"""

from __future__ import annotations

import argparse
import ast
import sys
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["LAYERS", "Graph", "read_graph", "summary"]

#: The folders (and modules) allowed to import mpi4py or petsc4py (DESIGN.md): the parallel
#: and PETSc layers, output (it gathers), and the pipeline, command line and studies above.
LAYERS = ("parallel", "petsc", "io", "pipeline", "api", "cli", "studies")


@dataclass
class Graph:
    """What :func:`read_graph` found in one package."""

    package: str
    lines: dict[str, int] = field(default_factory=dict)
    edges: dict[str, set[str]] = field(default_factory=dict)
    private: list[tuple[str, str, str]] = field(default_factory=list)
    mpi: dict[str, set[str]] = field(default_factory=dict)
    subpackages: list[str] = field(default_factory=list)

    def cycles(self) -> list[list[str]]:
        """The strongly connected components of more than one module (Tarjan)."""
        index: dict[str, int] = {}
        low: dict[str, int] = {}
        stack: list[str] = []
        on: set[str] = set()
        out: list[list[str]] = []
        counter = [0]

        def visit(v: str) -> None:
            index[v] = low[v] = counter[0]
            counter[0] += 1
            stack.append(v)
            on.add(v)
            for w in self.edges.get(v, ()):
                if w not in index:
                    visit(w)
                    low[v] = min(low[v], low[w])
                elif w in on:
                    low[v] = min(low[v], index[w])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))

        for v in sorted(self.edges):
            if v not in index:
                visit(v)
        return out

    def layer_violations(self) -> list[tuple[str, str]]:
        """(module, package) for each import of mpi4py/petsc4py outside :data:`LAYERS`."""
        bad = []
        for mod, pkgs in sorted(self.mpi.items()):
            head = mod.split(".")[1] if "." in mod else ""
            if head not in LAYERS:
                bad += [(mod, p) for p in sorted(pkgs)]
        return bad


def _module_name(root: Path, path: Path, package: str) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join([package, *parts])


def _in_type_checking(node: ast.AST, parents: dict[ast.AST, ast.AST]) -> bool:
    while node in parents:
        node = parents[node]
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            return True
    return False


def read_graph(root: str | Path) -> Graph:
    """Read every module below ``root`` (a package directory) into a :class:`Graph`.

    Imports inside functions count as edges too: a deferred import is still a dependency,
    and a cycle through one is still a cycle of the design. ``if TYPE_CHECKING`` blocks
    do not count.
    """
    root = Path(root)
    package = root.name
    graph = Graph(package)
    files = sorted(root.rglob("*.py"))
    modules = {_module_name(root, f, package): f for f in files}
    graph.subpackages = sorted(
        m for m, f in modules.items() if f.name == "__init__.py" and m != package)
    for mod, path in modules.items():
        text = path.read_text(encoding="utf-8")
        graph.lines[mod] = text.count("\n") + (not text.endswith("\n"))
        tree = ast.parse(text)
        parents = {c: p for p in ast.walk(tree) for c in ast.iter_child_nodes(p)}
        is_pkg = path.name == "__init__.py"
        here = mod if is_pkg else mod.rpartition(".")[0]
        deps: set[str] = set()
        aliases: dict[str, str] = {}
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)) and _in_type_checking(node, parents):
                continue
            if isinstance(node, ast.Import):
                for a in node.names:
                    top = a.name.split(".")[0]
                    if top in ("mpi4py", "petsc4py"):
                        graph.mpi.setdefault(mod, set()).add(top)
                    if a.name.startswith(package + ".") and a.name in modules:
                        deps.add(a.name)
                        if a.asname:
                            aliases[a.asname] = a.name
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base_parts = here.split(".")[: len(here.split(".")) - node.level + 1]
                    base = ".".join(base_parts + ([node.module] if node.module else []))
                else:
                    base = node.module or ""
                top = base.split(".")[0]
                if top in ("mpi4py", "petsc4py"):
                    graph.mpi.setdefault(mod, set()).add(top)
                if top != package:
                    continue
                for a in node.names:
                    sub = f"{base}.{a.name}"
                    if sub in modules:  # a module imported from its package
                        deps.add(sub)
                        aliases[a.asname or a.name] = sub
                        continue
                    if base in modules:
                        deps.add(base)
                    if a.name.startswith("_") and not a.name.startswith("__"):
                        graph.private.append((mod, base, a.name))
        for node in ast.walk(tree):  # module._name on an imported module of ours
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases and node.attr.startswith("_")
                    and not node.attr.startswith("__")):
                graph.private.append((mod, aliases[node.value.id], node.attr))
        deps.discard(mod)
        graph.edges[mod] = deps
    return graph


def summary(graph: Graph) -> dict[str, object]:
    """The numbers of the results page: modules, lines, largest, cycles, private imports."""
    largest = max(graph.lines, key=graph.lines.get)
    return {
        "modules": len(graph.lines),
        "subpackages": len(graph.subpackages),
        "lines": sum(graph.lines.values()),
        "largest module": f"{largest} ({graph.lines[largest]})",
        "modules over 600 lines": sum(n > 600 for n in graph.lines.values()),
        "import cycles": len(graph.cycles()),
        "private names imported across modules": len(graph.private),
        "mpi4py/petsc4py imports outside the parallel layers": len(graph.layer_violations()),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("package", nargs="?", default=str(Path(__file__).resolve().parents[1]),
                    help="the package directory to read (this sphpetsc)")
    ap.add_argument("-v", "--verbose", action="store_true",
                    help="also list the cycles, the private names and the layer breaches")
    args = ap.parse_args(argv)
    graph = read_graph(args.package)
    for k, v in summary(graph).items():
        print(f"{k}: {v}")
    if args.verbose:
        for c in graph.cycles():
            print("cycle:", " -> ".join(c))
        for mod, src, name in graph.private:
            print(f"private: {mod} uses {src}.{name}")
        for mod, pkg in graph.layer_violations():
            print(f"layer: {mod} imports {pkg}")
        for mod, n in sorted(graph.lines.items(), key=lambda kv: -kv[1]):
            if n > 600:
                print(f"long: {mod} {n}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
