"""The package's import graph, its cycles, and imports that go up the layers.

    python -m gphdm._devtools.imports     # prints the graph by subpackage, then any problem; exit 1 if any

Every ``import`` / ``from ... import`` of a ``gphdm`` module counts, also those inside functions
(a lazy import is still a dependency). Layers, low to high: the leaves (manifolds, distributions,
kernels, taxonomy, datasets and the package's helper modules) < models < training, generation,
metrics < recognition (it uses generation) < plotting < explorer < cli and the top-level estimator and experiments. A low module may not import a higher one.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Subpackages that must import none of HIGH.
LOW = ("manifolds", "kernels", "distributions", "taxonomy", "datasets", "optim")
HIGH = ("models", "training", "generation", "recognition", "plotting", "explorer", "cli", "estimator", "experiments")


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, modules) -> set[str]:
    """The gphdm modules that the file imports: ``from p import m`` counts module ``p.m`` when it is one,
    else ``p``; a dotted name counts its longest prefix that is a module."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    try:
        me = module_name(path)
    except ValueError:  # a file outside the package (tests): no relative imports
        me = path.stem
    package = me if path.name == "__init__.py" else me.rsplit(".", 1)[0]

    def resolve(name):
        while name and name not in modules:
            name = name.rsplit(".", 1)[0] if "." in name else ""
        return name

    found = set()
    for node in ast.walk(tree):
        targets = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
        for name in targets:
            if name.split(".")[0] == "gphdm":
                r = resolve(name)
                if r and r != me and r != "gphdm":
                    found.add(r)
    return found


def graph() -> dict[str, set[str]]:
    files = {module_name(p): p for p in ROOT.rglob("*.py") if "_devtools" not in p.parts}
    return {mod: imports_of(path, files) for mod, path in files.items()}


def _cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one node (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(g.get(v, ())):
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

    sys.setrecursionlimit(max(1000, 10 * len(g)))
    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def subpackage(mod: str) -> str:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else "gphdm"


def problems(g: dict[str, set[str]] | None = None) -> list[str]:
    g = graph() if g is None else g
    out = [f"module cycle: {' <-> '.join(c)}" for c in _cycles(g)]
    pg: dict[str, set[str]] = {}
    for mod, deps in g.items():
        pg.setdefault(subpackage(mod), set()).update(subpackage(d) for d in deps if subpackage(d) != subpackage(mod))
    out += [f"subpackage cycle: {' <-> '.join(c)}" for c in _cycles(pg)]
    for mod, deps in sorted(g.items()):
        if subpackage(mod) in LOW:
            out += [f"upward import: {mod} imports {d}" for d in sorted(deps) if subpackage(d) in HIGH]
    return out


def main() -> int:
    g = graph()
    by_pkg: dict[str, set[str]] = {}
    for mod, deps in g.items():
        by_pkg.setdefault(subpackage(mod), set()).update(subpackage(d) for d in deps)
    for pkg in sorted(by_pkg):
        print(f"{pkg} -> {', '.join(sorted(by_pkg[pkg] - {pkg})) or '(nothing)'}")
    found = problems(g)
    print("\n".join(found) if found else "no cycles, no upward imports")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
