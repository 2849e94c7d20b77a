"""Write ``docs/api/`` from the package's layout: a page per module, a page per package.

Run ``python docs/api_pages.py`` after adding, moving or removing a module;
``tests/test_docs.py`` fails when the pages on disk differ from what this writes. A package
page lists what the package exports (its ``__all__``, each name linked to the module that
defines it) and its modules; a module page is its docstring and members (autodoc). The
optional parts (``coopreach.visualization``, ``coopreach.sweep``) are documented in brief by
hand in ``docs/api/optional.rst``.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
API = ROOT / "docs" / "api"
BRIEF = ("coopreach.visualization", "coopreach.sweep")
"""Packages documented by hand in ``optional.rst``."""
CORE = ["coopreach", "scenarios", "closed_loop", "controllers", "couplings", "terms", "sim",
        "trajectory", "budget", "system", "model", "robots", "exceptions"]
"""The core, in the order a run uses it; every other family follows under "Around the core"."""
HAND_WRITTEN = {"index.rst", "optional.rst"}


def _title(name: str) -> str:
    text = f"``{name}``"
    return f"{text}\n{'=' * len(text)}\n"


def _public(name: str) -> bool:
    return not any(part.startswith("_") for part in name.split("."))


def _families(pkg) -> list[str]:
    return sorted(m.name for m in pkgutil.iter_modules(pkg.__path__, "coopreach.")
                  if _public(m.name) and m.name not in ("coopreach.__main__",))


def _exports(package: str) -> list[str]:
    mod = importlib.import_module(package)
    lines = []
    for name in getattr(mod, "__all__", []):
        obj = getattr(mod, name)
        home = getattr(obj, "__module__", None)
        if not (inspect.isclass(obj) or inspect.isroutine(obj)) or not isinstance(home, str) \
                or not home.startswith("coopreach"):
            home = _assigned_in(name, mod, package)  # a constant: where it is assigned
        if home is None:
            continue
        ref = home[len(package) + 1:] if home.startswith(package + ".") else home
        lines.append(f"   ~{ref}.{name}")
    return lines


def _assigned_in(name: str, mod, package: str) -> str | None:
    """The submodule of ``package`` whose top level assigns ``name`` (a constant's home)."""
    for sub in pkgutil.iter_modules(mod.__path__, package + "."):
        tree = ast.parse(Path(importlib.import_module(sub.name).__file__).read_text())
        for node in tree.body:
            targets = (node.targets if isinstance(node, ast.Assign)
                       else [node.target] if isinstance(node, ast.AnnAssign) else [])
            if any(isinstance(t, ast.Name) and t.id == name for t in targets):
                return sub.name
    return None


def pages() -> dict[str, str]:
    """Every generated page: its path under ``docs/api/`` -> its text."""
    sys.path.insert(0, str(ROOT))
    import coopreach

    out: dict[str, str] = {}
    families = [f for f in _families(coopreach) if not f.startswith(BRIEF)]
    for fam in ["coopreach", *families]:
        short = fam.removeprefix("coopreach.") if fam != "coopreach" else "coopreach"
        mod = importlib.import_module(fam)
        if not hasattr(mod, "__path__") or fam == "coopreach":
            text = _title(fam) + f"\n.. automodule:: {fam}\n"
            if fam == "coopreach":
                text = (_title(fam) + f"\n.. automodule:: {fam}\n   :no-members:\n\n"
                        "Everything below is importable from ``coopreach`` itself (``from "
                        "coopreach import simulate``);\neach name links to the module that "
                        "defines it.\n\n.. autosummary::\n\n" + "\n".join(
                            f"   ~{line.strip()[1:].removeprefix('coopreach.')}"
                            for line in _exports_root(coopreach)) + "\n")
            out[f"{short}.rst"] = text
            continue
        subs = sorted(m.name for m in pkgutil.iter_modules(mod.__path__, fam + ".")
                      if _public(m.name))
        text = _title(fam) + f"\n.. automodule:: {fam}\n   :no-members:\n"
        exports = _exports(fam)
        if exports:
            text += "\nWhat it exports\n---------------\n\n.. autosummary::\n\n"
            text += "\n".join(exports) + "\n"
        text += "\nModules\n-------\n\n.. toctree::\n   :maxdepth: 1\n\n"
        text += "\n".join(f"   {short}/{s.rsplit('.', 1)[1]}" for s in subs) + "\n"
        out[f"{short}.rst"] = text
        for s in subs:
            out[f"{short}/{s.rsplit('.', 1)[1]}.rst"] = _title(s) + f"\n.. automodule:: {s}\n"
    core = [c for c in CORE if f"{c}.rst" in out]
    around = sorted(p[:-4] for p in out if "/" not in p and p[:-4] not in CORE)
    out["index.rst"] = (
        "API reference\n=============\n\nGenerated from the docstrings (numpy style) by "
        "``docs/api_pages.py``. Where a name is\nre-exported (``coopreach.simulate``, "
        "``coopreach.terms.Term``) it is documented once, in the module\nthat defines it, "
        "and the package pages link there.\n\n.. toctree::\n   :maxdepth: 1\n   :caption: "
        "The core, in the order a run uses it\n\n" + "".join(f"   {c}\n" for c in core)
        + "\n.. toctree::\n   :maxdepth: 1\n   :caption: Around the core\n\n"
        + "".join(f"   {a}\n" for a in around) + "   optional\n")
    return out


def _exports_root(coopreach) -> list[str]:
    lines = []
    for name in coopreach.__all__:
        lines.append(f"   ~{getattr(coopreach, name).__module__}.{name}")
    return lines


def write() -> list[str]:
    """Write the pages; remove generated pages that no longer have a module. Returns changes."""
    want = pages()
    changed = []
    for rel, text in want.items():
        path = API / rel
        if not path.exists() or path.read_text() != text:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            changed.append(rel)
    for path in API.rglob("*.rst"):
        rel = path.relative_to(API).as_posix()
        if rel not in want and rel not in HAND_WRITTEN:
            path.unlink()
            changed.append(f"-{rel}")
    return changed


if __name__ == "__main__":
    for line in write():
        print(line)
