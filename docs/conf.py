"""Sphinx configuration of the coopreach documentation site.

Build (warnings are errors, as in tests/test_docs.py)::

    sphinx-build -W --keep-going -b html docs docs/_build/html

Nothing is executed and nothing is fetched: the API pages import coopreach and read its
docstrings, the notebooks are rendered from the committed ``.ipynb`` files as they are
(myst-nb, ``nb_execution_mode = "off"``), and MathJax is served from the build folder
(sphinx-mathjax-offline), not from a CDN. The performance page's tables are read from the
JSON records in ``benchmarks/`` at build time (``docs/_ext/guide_tables.py``).
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # document this checkout, not whatever coopreach is installed
sys.path.insert(0, str(Path(__file__).resolve().parent / "_ext"))  # guide_tables

import coopreach  # noqa: E402

project = "coopreach"
author = "coopreach developers"
copyright = "coopreach developers"  # noqa: A001
release = version = coopreach.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",
    "numpydoc",
    "myst_nb",
    "guide_tables",
]

exclude_patterns = ["_build", "**/.ipynb_checkpoints"]
source_suffix = {".rst": "restructuredtext", ".ipynb": "myst-nb"}
root_doc = "index"

# ---- autodoc and numpydoc ------------------------------------------------------------------
autodoc_default_options = {"members": True, "member-order": "bysource"}
autodoc_typehints = "none"          # the numpy-style docstrings carry the types and shapes
autosummary_generate = False        # the API pages are written by hand: nothing is generated
numpydoc_show_class_members = False  # autodoc lists the members; numpydoc would stub them
numpydoc_class_members_toctree = False

# ---- notebooks: rendered as committed, never run -------------------------------------------
nb_execution_mode = "off"
nb_merge_streams = True

# ---- HTML ----------------------------------------------------------------------------------
# furo: a theme made for reading API docs (search, a page's own table of contents, dark mode).
# It loads nothing from the network: system fonts, its CSS and JS copied into _static.
html_theme = "furo"
html_title = f"coopreach {release}"
html_static_path: list[str] = []
html_theme_options = {
    "navigation_with_keys": True,
    "top_of_page_buttons": [],  # no "view/edit this page" links to a forge
}

# ---- cross-references to re-exported names -------------------------------------------------
PUBLIC_NAMESPACES = ("coopreach", "coopreach.exceptions", "coopreach.terms", "coopreach.sim")
"""Where a bare name in a docstring is looked up after the docstring's own module."""


def _home(obj: object) -> str | None:
    """``module.qualname`` of a class or function defined in coopreach, else None."""
    home, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    if isinstance(home, str) and home.startswith("coopreach") and qualname:
        return f"{home}.{qualname}"
    return None


def _lookup(module: str, name: str) -> str | None:
    try:
        return _home(getattr(importlib.import_module(module), name))
    except (ImportError, AttributeError):
        return None


def _canonical(target: str, current: str | None) -> str | None:
    """Where the object a docstring names is documented, if that is not ``target`` itself.

    ``coopreach.ClosedLoop`` -> ``coopreach.closed_loop.ClosedLoop``; a bare ``GainError`` (or
    ``DualArm.split``) is what that name means in the docstring's module ``current``, or else
    in :data:`PUBLIC_NAMESPACES`.
    """
    module, _, name = target.rpartition(".")
    if module.startswith("coopreach"):
        found = _lookup(module, name)
    else:  # a bare name, or Class.member
        head, _, member = target.partition(".")
        found = next(filter(None, (_lookup(m, head) for m in (current, *PUBLIC_NAMESPACES)
                                   if m)), None)
        if found and member:
            found = f"{found}.{member}"
    return found if found != target else None


def _resolve_reexport(app, env, node, contnode):
    """Resolve a re-exported or bare name to the one place its object is documented.

    Docstrings name public, re-exported names (``coopreach.ClosedLoop``) and bare names of
    other modules' objects (``GainError``); the API pages document each object once, in the
    module that defines it.
    """
    if node.get("refdomain") != "py":
        return None
    target = _canonical(node.get("reftarget", ""), node.get("py:module"))
    if target is None:
        return None
    domain = env.get_domain("py")
    return domain.resolve_xref(env, node.get("refdoc"), app.builder, node["reftype"], target,
                               node, contnode)


def setup(app):
    """Connect the resolver of re-exported names."""
    app.connect("missing-reference", _resolve_reexport)
