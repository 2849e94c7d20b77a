"""Sphinx configuration of the coopreach documentation site.

Build (warnings are errors, as in tests/test_docs.py)::

    sphinx-build -W --keep-going -b html docs docs/_build/html

Nothing is executed and nothing is fetched: the API pages import coopreach and read its
docstrings, the notebooks are rendered from the committed ``.ipynb`` files as they are
(myst-nb, ``nb_execution_mode = "off"``), and MathJax is served from the build folder
(sphinx-mathjax-offline), not from a CDN.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # document this checkout, not whatever coopreach is installed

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
html_theme = "alabaster"
html_title = f"coopreach {release}"
html_static_path: list[str] = []
html_theme_options = {
    "description": "Cooperative reaching control for two robot arms, on Pinocchio",
    "fixed_sidebar": True,
    "page_width": "1200px",
    "sidebar_width": "240px",
    "code_font_size": "0.8em",
    "show_relbars": True,
}
html_sidebars = {"**": ["about.html", "navigation.html", "relations.html", "searchbox.html"]}


# ---- cross-references to re-exported names -------------------------------------------------
def _canonical(target: str) -> str | None:
    """``coopreach.ClosedLoop`` -> ``coopreach.closed_loop.ClosedLoop`` (where it is defined)."""
    module, _, name = target.rpartition(".")
    if not module.startswith("coopreach"):
        return None
    try:
        obj = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError):
        return None
    home = getattr(obj, "__module__", None)
    qualname = getattr(obj, "__qualname__", name)
    return f"{home}.{qualname}" if home and f"{home}.{qualname}" != target else None


def _resolve_reexport(app, env, node, contnode):
    """Resolve a re-exported or bare name to the one place its object is documented.

    Docstrings name public, re-exported names (``coopreach.ClosedLoop``) and, inside a module,
    bare names of other modules' objects (``GainError``). The API pages document each object
    once, in its own module. A bare name resolves only if exactly one object carries it.
    """
    if node.get("refdomain") != "py":
        return None
    domain = env.get_domain("py")
    reftarget = node.get("reftarget", "")
    target = _canonical(reftarget)
    if target is None and reftarget and "." not in reftarget:
        types = domain.objtypes_for_role(node["reftype"]) or []
        matches = [(name, entry) for name, entry in domain.objects.items()
                   if name.startswith("coopreach.") and name.endswith("." + reftarget)
                   and entry.objtype in types]
        canonical = [m for m in matches if not m[1].aliased]
        if len(canonical) == 1:
            target = canonical[0][0]
    if target is None:
        return None
    return domain.resolve_xref(env, node.get("refdoc"), app.builder, node["reftype"], target,
                               node, contnode)


def setup(app):
    """Connect the resolver of re-exported names."""
    app.connect("missing-reference", _resolve_reexport)
