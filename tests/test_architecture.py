"""The package's shape, checked: no import circle inside coopreach (imports inside functions
count), the compiled extension imported in exactly one module, and no module guarding against
a sibling of its own package being absent (STYLE §10: collect plugins from above)."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "coopreach"


def _modules() -> dict[str, Path]:
    mods = {}
    for p in PKG.rglob("*.py"):
        name = ".".join(p.relative_to(PKG.parent).with_suffix("").parts)
        mods[name.removesuffix(".__init__")] = p
    return mods


def _imports(name: str, path: Path, mods: dict[str, Path]) -> set[str]:
    """Package modules that ``name`` imports anywhere in its file."""
    parts = name.split(".")
    is_pkg = path.name == "__init__.py"
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = parts[: len(parts) - node.level + (1 if is_pkg else 0)]
                root = ".".join(base + ([node.module] if node.module else []))
            else:
                root = node.module or ""
            cands = [root] + [f"{root}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            cands = [a.name for a in node.names]
        else:
            continue
        out |= {c for c in cands if c in mods and c != name}
    # a package and its own submodules are one unit for this purpose
    return {d for d in out if not name.startswith(d + ".") and not d.startswith(name + ".")}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    found, seen, stack = [], set(), []

    def visit(u: str) -> None:
        seen.add(u)
        stack.append(u)
        for v in sorted(graph[u]):
            if v in stack:
                found.append(stack[stack.index(v):] + [v])
            elif v not in seen:
                visit(v)
        stack.pop()

    for m in sorted(graph):
        if m not in seen:
            visit(m)
    return found


def test_no_import_circle():
    mods = _modules()
    graph = {m: _imports(m, p, mods) for m, p in mods.items()}
    assert _cycles(graph) == []


def test_cycle_finder_finds_a_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c", "a"]]


def test_extension_imported_in_one_module():
    users = [p.relative_to(PKG).as_posix() for p in PKG.rglob("*.py")
             if "_fastloop" in {a.name for n in ast.walk(ast.parse(p.read_text()))
                                if isinstance(n, ast.ImportFrom) for a in n.names}
             or "import _fastloop" in p.read_text()]
    assert users == ["sim/compiled.py"]


def test_no_module_guards_against_its_own_siblings():
    """A ``try: import … except ImportError`` may guard third-party extras (and the optional
    compiled extension), never another coopreach module."""
    offenders = []
    for p in PKG.rglob("*.py"):
        for node in ast.walk(ast.parse(p.read_text())):
            if not isinstance(node, ast.Try):
                continue
            if not any(isinstance(h.type, ast.Name) and h.type.id in ("ImportError",
                                                                         "ModuleNotFoundError")
                       for h in node.handlers):
                continue
            for inner in ast.walk(ast.Module(body=node.body, type_ignores=[])):
                own = (isinstance(inner, ast.ImportFrom) and inner.level > 0
                       and not any(a.name == "_fastloop" for a in inner.names))
                own |= isinstance(inner, ast.Constant) and inner.value == "coopreach.scenarios"
                if own:
                    offenders.append(f"{p.relative_to(PKG)}:{node.lineno}")
    assert offenders == []
