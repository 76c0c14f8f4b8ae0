"""Imports point one way: the graph of dyngrid-internal imports has no circle.

Every module under ``dyngrid/`` is parsed with :mod:`ast` (nothing is imported); every ``import`` and
``from ... import`` anywhere in it — module level or inside a function — is an edge from that module to the
dyngrid module it names.  ``from dyngrid.rbpf import kernels`` names the module ``dyngrid.rbpf.kernels``;
relative imports are resolved against the importing module's package; importing ``a.b.c`` also runs the
package ``a.b`` (its ``__init__``), so that is an edge too unless the package is one of the importer's own.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "dyngrid"


def module_names(root: Path) -> dict[str, Path]:
    """``dotted name → file`` for every ``.py`` file under the package directory ``root``."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _ancestors(name: str) -> set[str]:
    parts = name.split(".")
    return {".".join(parts[:i]) for i in range(1, len(parts))}


def import_graph(root: Path) -> dict[str, set[str]]:
    """``module → set of package-internal modules it imports`` (at any depth of its code)."""
    modules = module_names(root)
    top = root.name
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        is_pkg = path.name == "__init__.py"
        package = name if is_pkg else name.rpartition(".")[0]
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
            if isinstance(node, ast.Import):
                targets.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - (node.level - 1)]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                targets.add(mod)
                # ``from pkg import sub`` imports the module pkg.sub when there is one
                targets.update(f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in modules)
        edges = set()
        for t in targets:
            if t != top and not t.startswith(top + "."):
                continue
            while t not in modules and "." in t:  # ``import a.b.attr`` style: the longest module prefix
                t = t.rpartition(".")[0]
            for m in {t} | _ancestors(t):
                if m in modules and m != name and m not in _ancestors(name):
                    edges.add(m)
        graph[name] = edges
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One circle per strongly connected component of more than one module (Tarjan), each as the path
    ``[a, b, ..., a]`` through the component, sorted; modules importing themselves count as well."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    comps: list[set[str]] = []
    counter = [0]

    def strong(v: str) -> None:  # iterative Tarjan: deep graphs must not hit the recursion limit
        work = [(v, iter(sorted(graph.get(v, ()))))]
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        while work:
            node, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                    break
                if w in on_stack:
                    low[node] = min(low[node], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    comp = set()
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.add(w)
                        if w == node:
                            break
                    if len(comp) > 1 or node in graph.get(node, ()):
                        comps.append(comp)

    for v in sorted(graph):
        if v not in index:
            strong(v)

    cycles = []
    for comp in comps:
        start = min(comp)
        # shortest path back to start inside the component (breadth first)
        prev = {start: None}
        frontier = [start]
        found = None
        while frontier and found is None:
            nxt = []
            for u in frontier:
                for w in sorted(graph[u] & comp):
                    if w == start:
                        found = u
                        break
                    if w not in prev:
                        prev[w] = u
                        nxt.append(w)
                if found is not None:
                    break
            frontier = nxt
        path = [start]
        u = found
        while u is not None and u != start:
            path.append(u)
            u = prev[u]
        path.append(start)
        cycles.append([path[0]] + path[1:-1][::-1] + [start])
    return sorted(cycles)


def test_dyngrid_has_no_import_circle():
    cycles = find_cycles(import_graph(PACKAGE))
    text = "\n".join(" -> ".join(c) for c in cycles)
    assert not cycles, f"import circles in dyngrid/:\n{text}"


# --- the checker itself, on planted packages --------------------------------------------------------------

def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "pkg"
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    for d in [root, *root.rglob("*")]:
        if d.is_dir() and not (d / "__init__.py").exists():
            (d / "__init__.py").write_text("")
    return root


def test_finds_a_circle_through_a_function_level_import(tmp_path):
    root = _package(tmp_path, {
        "a/x.py": "from pkg.b.y import f\n",
        "b/y.py": "def f():\n    import pkg.a.x\n    return pkg.a.x\n",
        "c.py": "from pkg.a import x\n",
    })
    g = import_graph(root)
    assert g["pkg.a.x"] == {"pkg.b", "pkg.b.y"}
    assert g["pkg.c"] == {"pkg.a", "pkg.a.x"}
    assert find_cycles(g) == [["pkg.a.x", "pkg.b.y", "pkg.a.x"]]


def test_relative_imports_and_one_way_packages(tmp_path):
    root = _package(tmp_path, {
        "a/x.py": "from .y import g\nfrom ..b import z\n",
        "a/y.py": "import os\ng = 1\n",
        "b/z.py": "from pkg.a.y import g\n",
    })
    g = import_graph(root)
    assert g["pkg.a.x"] == {"pkg.a.y", "pkg.b", "pkg.b.z"}
    assert find_cycles(g) == []
    (root / "a" / "y.py").write_text("from . import x\n")  # a three-module circle: x -> y -> x
    assert find_cycles(import_graph(root)) == [["pkg.a.x", "pkg.a.y", "pkg.a.x"]]


def test_a_package_init_counts_as_the_module_it_runs(tmp_path):
    root = _package(tmp_path, {
        "a/__init__.py": "from pkg.a.x import h\n",
        "a/x.py": "def h():\n    from pkg.b import z\n",
        "b/z.py": "from pkg.a.w import k\n",
        "a/w.py": "k = 1\n",
    })
    # b.z imports a.w, which runs a/__init__, which imports a.x, which imports b.z
    assert find_cycles(import_graph(root)) == [["pkg.a", "pkg.a.x", "pkg.b.z", "pkg.a"]]
