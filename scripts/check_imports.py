"""Imports run one way: lists every import circle among the modules of ``app/``, Python and JavaScript.

    python -m scripts.check_imports [--root app]

Reads the source (nothing is imported or run). Python (AST): every import counts, at module level,
inside functions and methods, and under ``if TYPE_CHECKING:``. ``from pkg import name`` depends on
``pkg.name`` when that is a module, else on ``pkg``; importing a submodule is not counted as importing
its package's ``__init__`` (Python does run it, but a package that re-exports its submodules would make
every submodule a circle). JavaScript (the demo's ES modules): every relative ``import ... from "./x.js"``,
``import "./x.js"`` and ``import("./x.js")``. Prints each circle as a chain of modules and exits 1 when
there is one.
"""

from __future__ import annotations

import argparse
import ast
import re
import sys
from pathlib import Path

_JS_IMPORT = re.compile(r"""(?:\bimport\b[^;'"]*?\bfrom\s*|\bimport\s*\(?\s*)["'](\.{1,2}/[^"']+)["']""")


def module_names(root: Path) -> dict[str, Path]:
    """Dotted name -> file of every module under ``root`` (a package folder named like its import)."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def js_modules(root: Path) -> dict[str, Path]:
    """Name (the path below ``root``'s parent, e.g. ``app/static/js/page.js``) -> file of every ES module."""
    return {path.relative_to(root.parent).as_posix(): path for path in sorted(root.rglob("*.js"))}


def js_imports_of(path: Path, modules: dict[str, Path]) -> list[tuple[str, int, bool]]:
    """(imported module of ``modules``, line, False) of every relative import of one ES module."""
    text = path.read_text()
    by_file = {p.resolve(): name for name, p in modules.items()}
    found = []
    for m in _JS_IMPORT.finditer(text):
        target = by_file.get((path.parent / m.group(1)).resolve())
        if target is not None:
            found.append((target, text.count("\n", 0, m.start()) + 1, False))
    return found


def _resolve(name: str, module: str, is_package: bool, level: int) -> str:
    if level == 0:
        return name
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def imports_of(module: str, path: Path, modules: dict[str, Path]) -> list[tuple[str, int, bool]]:
    """(imported module of ``modules``, line, inside a function) of every import in one file."""
    tree = ast.parse(path.read_text(), str(path))
    is_package = path.name == "__init__.py"
    found: list[tuple[str, int, bool]] = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            nested = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                for alias in child.names:
                    target = _longest_module(alias.name, modules)
                    if target:
                        found.append((target, child.lineno, in_function))
            elif isinstance(child, ast.ImportFrom):
                base = _resolve(child.module or "", module, is_package, child.level)
                for alias in child.names:
                    target = f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else _longest_module(base, modules)
                    if target:
                        found.append((target, child.lineno, in_function))
            visit(child, nested)

    visit(tree, False)
    return [(t, line, f) for t, line, f in found if t != module]


def _longest_module(name: str, modules: dict[str, Path]) -> str | None:
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        if ".".join(parts[:n]) in modules:
            return ".".join(parts[:n])
    return None


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(graph)))
    for v in sorted(graph):
        if v not in index:
            connect(v)
    return sorted(out)


def _chain(component: list[str], graph: dict[str, set[str]]) -> list[str]:
    """One cycle through the component's first module, found by a breadth-first search inside it."""
    start, members = component[0], set(component)
    paths = {w: [start, w] for w in sorted(graph[start] & members)}
    queue = list(paths)
    while queue:
        v = queue.pop(0)
        if start in graph[v]:
            return paths[v] + [start]
        for w in sorted(graph[v] & members):
            if w not in paths:
                paths[w] = paths[v] + [w]
                queue.append(w)
    return component


def check(root: Path) -> tuple[list[list[str]], dict[str, set[str]], dict[tuple[str, str], list[tuple[int, bool]]]]:
    modules = module_names(root)
    graph: dict[str, set[str]] = {m: set() for m in modules}
    where: dict[tuple[str, str], list[tuple[int, bool]]] = {}
    found = [(module, imports_of(module, path, modules)) for module, path in modules.items()]
    scripts = js_modules(root)
    graph.update({m: set() for m in scripts})
    found += [(module, js_imports_of(path, scripts)) for module, path in scripts.items()]
    for module, imports in found:
        for target, line, in_function in imports:
            graph[module].add(target)
            where.setdefault((module, target), []).append((line, in_function))
    return circles(graph), graph, where


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m scripts.check_imports", description=__doc__.split("\n")[0])
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1] / "app")
    args = parser.parse_args(argv)
    found, graph, where = check(args.root)
    edges = sum(len(v) for v in graph.values())
    in_functions = sum(1 for sites in where.values() if all(f for _, f in sites))
    for component in found:
        chain = _chain(component, graph)
        steps = []
        for a, b in zip(chain, chain[1:]):
            line, in_function = where[(a, b)][0]
            steps.append(f"{a} -> {b} (line {line}{', in a function' if in_function else ''})")
        print(f"circle of {len(component)} modules: {', '.join(component)}\n  " + "\n  ".join(steps))
    print(f"{len(graph)} modules, {edges} imports between them ({in_functions} only inside functions): "
          f"{len(found)} import circle(s)")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
