"""The package's shape, checked: no import circle inside coopreach, between modules or between
packages (imports inside functions count), a short top level (STYLE §11: a package per
family), no import of another package's private names, the compiled extension imported in
exactly one module, no module guarding against a sibling of its own package being absent
(STYLE §10: collect plugins from above), and every moved module still importable by its old
name."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "coopreach"


def _modules() -> dict[str, Path]:
    mods = {}
    for p in PKG.rglob("*.py"):
        name = ".".join(p.relative_to(PKG.parent).with_suffix("").parts)
        mods[name.removesuffix(".__init__")] = p
    return mods


def _imported(name: str, path: Path) -> Iterator[tuple[ast.stmt, str, list[str]]]:
    """Each import statement of module ``name`` (file ``path``), anywhere in its file:
    ``(node, root, names)`` with relative imports made absolute (``from ..x import a`` in
    ``coopreach.sim.y`` gives root ``coopreach.x``, names ``["a"]``)."""
    parts = name.split(".")
    is_pkg = path.name == "__init__.py"
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = parts[: len(parts) - node.level + (1 if is_pkg else 0)]
                root = ".".join(base + ([node.module] if node.module else []))
            else:
                root = node.module or ""
            yield node, root, [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield node, a.name, []


def _candidates(root: str, names: list[str]) -> list[str]:
    """The module names an import may mean: its root and each ``root.name``."""
    return [root] + [f"{root}.{n}" for n in names]


def _imports(name: str, path: Path, mods: dict[str, Path]) -> set[str]:
    """Package modules that ``name`` imports anywhere in its file."""
    out = {c for _, root, names in _imported(name, path) for c in _candidates(root, names)
           if c in mods and c != name}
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


def _unit(name: str) -> str:
    """The family a module belongs to: ``coopreach.X`` for a top-level module or package X."""
    return ".".join(name.split(".")[:2])


def _package_graph() -> dict[str, set[str]]:
    mods = _modules()
    graph: dict[str, set[str]] = {}
    for m, p in mods.items():
        if m == "coopreach":  # the root re-exports from every family; it is above them all
            continue
        graph.setdefault(_unit(m), set())
        graph[_unit(m)] |= {_unit(d) for d in _imports(m, p, mods)
                            if _unit(d) != _unit(m) and d != "coopreach"}
    return graph


def test_no_import_circle():
    mods = _modules()
    graph = {m: _imports(m, p, mods) for m, p in mods.items()}
    assert _cycles(graph) == []


def test_no_circle_between_packages():
    """``sim`` -> ``sampled`` -> ``sim`` is a circle even when no module imports itself back."""
    assert _cycles(_package_graph()) == []


def test_package_graph_sees_a_package_circle():
    """The unit of the package check is the family: a.x -> b.y and b.z -> a.w is a circle."""
    graph = {"coopreach.a": {"coopreach.b"}, "coopreach.b": {"coopreach.a"}}
    assert _cycles(graph) == [["coopreach.a", "coopreach.b", "coopreach.a"]]
    assert _unit("coopreach.sim.sampled") == "coopreach.sim"


TOP_LEVEL_LIMIT = 10
"""At most this many Python files beside the family packages (issue 24's bound)."""


def test_top_level_is_short():
    top = sorted(p.name for p in PKG.glob("*.py"))
    assert len(top) <= TOP_LEVEL_LIMIT, top


def _private_imports_across_packages() -> list[str]:
    offenders = []
    for name, path in _modules().items():
        for node, root, names in _imported(name, path):
            if not isinstance(node, ast.ImportFrom) or not root.startswith("coopreach"):
                continue
            for alias in names:
                full = f"{root}.{alias}".split(".")
                private = [x for x in full[1:] if x.startswith("_")]
                # the root package's own private modules serve every family (shape checks,
                # old names, the extension, which only sim/compiled.py imports)
                shared = full[1] in ("_checks", "_compat", "_fastloop")
                if private and not shared and _unit(root) != _unit(name):
                    offenders.append(f"{path.relative_to(PKG)}:{node.lineno}: "
                                     f"{root} import {alias}")
    return offenders


def test_no_private_names_across_packages():
    assert _private_imports_across_packages() == []


def test_no_module_imports_an_old_path():
    """The old names are for users' code: the package itself imports the new homes only."""
    from coopreach._compat import MOVED

    offenders = []
    for p in [*PKG.rglob("*.py"), *(PKG.parent / "tests").rglob("*.py"),
              *(PKG.parent / "benchmarks").rglob("*.py"), *(PKG.parent / "examples").rglob("*.py"),
              *(PKG.parent / "notebooks").glob("*.py")]:
        if p.name == "test_architecture.py":
            continue
        rel = p.relative_to(PKG.parent)
        name = ".".join(rel.with_suffix("").parts).removesuffix(".__init__")
        offenders += [f"{rel}:{node.lineno}: {c}" for node, root, names in _imported(name, p)
                      for c in _candidates(root, names) if c in MOVED]
    assert offenders == []


def test_old_import_paths_still_work():
    """Every moved module answers to its old name: the same module object, with a warning."""
    import importlib
    import sys
    import warnings

    from coopreach._compat import MOVED

    for old, new in MOVED.items():
        sys.modules.pop(old, None)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            module = importlib.import_module(old)
        assert module is importlib.import_module(new), old
        assert any(issubclass(w.category, DeprecationWarning) and new in str(w.message)
                   for w in caught), old
        sys.modules.pop(old, None)


def test_moved_attribute_of_a_package():
    import warnings

    import coopreach.sampled as sampled
    from coopreach.sim import simulate_sampled

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert sampled.simulate_sampled is simulate_sampled
    assert [w.category for w in caught] == [DeprecationWarning]
    with pytest.raises(AttributeError, match="no attribute 'nonsense'"):
        sampled.nonsense  # noqa: B018


def test_same_name_packages_keep_the_old_public_names():
    """``coopreach.cli``, ``model``, ``robots``, ``delays``, ``plotting``, ``results`` were
    modules; as packages they re-export every public name the module had."""
    import importlib

    for pkg, part in [("cli", "commands"), ("model", "robot_model"), ("robots", "catalogue"),
                      ("delays", "profiles"), ("plotting", "figures"),
                      ("results", "run_folder")]:
        package = importlib.import_module(f"coopreach.{pkg}")
        module = importlib.import_module(f"coopreach.{pkg}.{part}")
        tree = ast.parse(Path(module.__file__).read_text())
        defined = {n.name for n in tree.body
                   if isinstance(n, (ast.FunctionDef, ast.ClassDef))} | {
            t.id for n in tree.body if isinstance(n, ast.Assign) for t in n.targets
            if isinstance(t, ast.Name)}
        public = {d for d in defined if not d.startswith("_")}
        missing = sorted(d for d in public if getattr(package, d, None) is not getattr(module, d))
        assert missing == [], (pkg, missing)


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


ALLOWED_READS = ("getattr(self.inner, name)", "return getattr(term, name)", 'f"x_{side}"',
                 "getattr(term, f.name) for f in dataclasses.fields(term)",
                 "getattr(term, name)(s) for name in TORQUE_PARTS")
"""Reads that are not probes: the channel wrapper delegating to its inner term, reads of the
fields a dataclass term declares (the Term contract's defaults, ``--term``'s record of a
user's fields), a call of the declared torque methods by name, and a trajectory's arrays
by side."""


def test_nothing_probes_a_term_or_a_loop():
    """The Term contract (terms/base.py) declares what is read of a term: no ``getattr`` or
    ``hasattr`` of a term, a primitive or a loop with a default (STYLE §11)."""
    import re

    probe = re.compile(r"\b(getattr|hasattr)\((t|term|p|loop|self\.inner|inner)\b")
    offenders = [f"{p.relative_to(PKG)}:{k}: {line.strip()}"
                 for p in PKG.rglob("*.py")
                 for k, line in enumerate(p.read_text().splitlines(), 1)
                 if probe.search(line) and not any(a in line for a in ALLOWED_READS)]
    assert offenders == []
