"""The architecture page's package graph (docs/_static/architecture.svg) is what
docs/architecture_graph.py draws from the package's imports today, its arrows keep every
dependency, and the page lists every top-level module and package."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"


@pytest.fixture(scope="module")
def drawing():
    spec = importlib.util.spec_from_file_location("architecture_graph",
                                                  DOCS / "architecture_graph.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def graph(drawing) -> dict[str, set[str]]:
    return drawing.package_graph()


def test_committed_svg_is_current(drawing, graph) -> None:
    """A new package or a new import between packages changes the picture: redraw it."""
    assert drawing.SVG.read_text() == drawing.svg(graph), "run python docs/architecture_graph.py"


def test_a_new_import_changes_the_picture(drawing, graph) -> None:
    """The check above can fail: one more import (analysis -> model, implied by no path
    today) gives another SVG, with that arrow in it."""
    assert "model" not in drawing.reduction(graph)["analysis"]
    more = {u: set(vs) for u, vs in graph.items()}
    more["analysis"].add("model")
    text = drawing.svg(more)
    assert text != drawing.SVG.read_text()
    assert "<title>analysis imports model</title>" in text


def _reachable(g: dict[str, set[str]], u: str) -> set[str]:
    seen, todo = set(), [u]
    while todo:
        for v in g[todo.pop()] - seen:
            seen.add(v)
            todo.append(v)
    return seen


def test_drawn_arrows_keep_every_dependency(drawing, graph) -> None:
    """Each drawn arrow is a real import, and every import left out is a path of drawn ones."""
    drawn = drawing.reduction(graph)
    assert all(drawn[u] <= graph[u] for u in graph)
    assert {u: _reachable(drawn, u) for u in graph} == {u: _reachable(graph, u) for u in graph}
    assert sum(map(len, drawn.values())) < sum(map(len, graph.values()))


def test_every_family_is_drawn_once(drawing, graph) -> None:
    top = {p.stem for p in (ROOT / "coopreach").glob("*.py")} | {
        p.name for p in (ROOT / "coopreach").iterdir()
        if p.is_dir() and (p / "__init__.py").exists()}
    top -= {"__init__"}
    assert set(graph) | set(drawing.BASE) == top
    text = drawing.SVG.read_text()
    for name in graph:
        assert text.count(f"<title>coopreach.{name}</title>") == 1, name


def test_page_lists_every_family(graph, drawing) -> None:
    """The page's table has a line for every top-level module and package."""
    page = (DOCS / "architecture.rst").read_text()
    listed = set(re.findall(r"^(?::mod:)?`+coopreach\.(\w+)`+", page, flags=re.M))
    missing = sorted((set(graph) | set(drawing.BASE)) - listed)
    assert missing == [], "add a line to docs/architecture.rst's table for each of these"
