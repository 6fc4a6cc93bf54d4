"""Fail when modules of the cerebra packages import each other in a cycle (`make lint`).

Every import counts, at module level or inside a function (a lazy import hides a cycle, it does not
remove it), except those under `if TYPE_CHECKING:`. Usage: python scripts/import_cycles.py [root]
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

SOURCES = ("services/*/src", "cli/src", "testsupport/src")


def modules(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every cerebra module under the source roots."""
    out: dict[str, Path] = {}
    for pattern in SOURCES:
        for src in root.glob(pattern):
            for f in src.rglob("*.py"):
                parts = f.relative_to(src).with_suffix("").parts
                if parts[-1] == "__init__":
                    parts = parts[:-1]
                if parts and parts[0] == "cerebra" and not parts[-1].endswith(("_pb2", "_pb2_grpc")):
                    out[".".join(parts)] = f
    return out


def _type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST) -> list[tuple[str, list[str], int]]:
    """(module, names, level) of every import outside `if TYPE_CHECKING:`."""
    out: list[tuple[str, list[str], int]] = []
    todo: list[ast.AST] = [tree]
    while todo:
        node = todo.pop()
        if isinstance(node, ast.If) and _type_checking(node):
            todo.extend(node.orelse)
            continue
        if isinstance(node, ast.Import):
            out.extend((a.name, [], 0) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            out.append((node.module or "", [a.name for a in node.names], node.level))
        todo.extend(ast.iter_child_nodes(node))
    return out


def edges(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for mod, names, level in _imports(ast.parse(path.read_text(), str(path))):
        if level:
            base = package.split(".")
            base = base[: len(base) - (level - 1)]
            mod = ".".join([*base, mod] if mod else base)
        for target in [f"{mod}.{n}" for n in names] + [mod]:
            if target in known and target != name:
                out.add(target)
                break
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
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
                found.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def main(argv: list[str]) -> int:
    root = Path(argv[1]) if len(argv) > 1 else Path(__file__).resolve().parent.parent
    known = modules(root)
    graph = {name: edges(name, path, known) for name, path in known.items()}
    found = cycles(graph)
    for comp in found:
        print("import cycle: " + " <-> ".join(comp), file=sys.stderr)
    print(f"{len(known)} modules, {len(found)} import cycles")
    return 1 if found else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
