"""Draw ``docs/_static/architecture.svg``, the package graph, from the package's imports.

Run ``python docs/architecture_graph.py`` after adding a package or an import between two
packages; ``tests/test_architecture_graph.py`` fails when the SVG on disk differs from what
this writes. The graph is the one ``tests/test_architecture.py`` checks for circles: a node per
top-level module or package of ``coopreach``, an arrow A → B when a module of A imports one of B
(imports inside functions count). Two simplifications keep it readable, and both are stated on
the figure: the foundations every family imports (``BASE``) are a strip at the bottom instead of
a node with an arrow from nearly everything, and an arrow implied by a longer path is left out
(the transitive reduction: A → C is not drawn when A → B → C is), so A depends on B exactly when
a path of arrows leads from A down to B.

The layout is layered, written here without graphviz: each node sits one row above the lowest
of the rows it imports from, as close as that allows below its importers; a long arrow passes
through a gap in every row it crosses; the order within a row is chosen by barycentres to cut
crossings. Everything is deterministic (names sort ties), so the file changes only when the
graph does.
"""

from __future__ import annotations

import functools
import importlib.util
from pathlib import Path
from xml.sax.saxutils import escape

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "coopreach"
SVG = ROOT / "docs" / "_static" / "architecture.svg"
BASE = ("exceptions", "_checks", "_compat")
"""Imported by nearly every family: drawn as one strip, without arrows."""

ROLES = {
    "entry": ("the command line and the tools for users' code", "#e8f0fb",
              ["__main__", "cli", "testing"]),
    "run": ("running experiments: scenarios, drivers, sweeps, budgets", "#fbe9e9",
            ["scenarios", "sim", "sweep", "budget"]),
    "control": ("the controller: terms, laws, couplings, the loop and its variants", "#e6f4e6",
                ["terms", "sym", "controllers", "couplings", "closed_loop", "delays", "camera",
                 "sampled", "carry"]),
    "model": ("the robots: URDF models, one arm, a pair, the catalogue", "#efe8f7",
              ["model", "system", "robots"]),
    "output": ("what reads a run: trajectories, files, measures, figures, report, viewer",
               "#fffbe3", ["trajectory", "files", "analysis", "results", "plotting", "studies",
                           "visualization"]),
}
"""The colour of each family; a family not listed is drawn white (give it a role here)."""
UNLISTED = "#ffffff"

ROW = 58.0        # vertical distance between rows
BOX_H = 26.0      # a node's height
GAP = 14.0        # horizontal space between neighbours in a row
DUMMY_W = 8.0     # the width a long arrow takes where it crosses a row
CHAR_W = 7.2      # width of a character of the monospace label, at 12 px
MARGIN = 24.0
MIN_WIDTH = 760.0  # the title's width
TOP = 64.0        # room for the title and the key above the first row
SWEEPS = 24       # barycentre passes (down and up) when ordering the rows


def package_graph() -> dict[str, set[str]]:
    """The family graph that ``tests/test_architecture.py`` checks.

    Returns
    -------
    dict
        family -> the families it imports, names without the ``coopreach.`` prefix, the
        ``BASE`` families left out.
    """
    spec = importlib.util.spec_from_file_location(
        "architecture_checks", ROOT / "tests" / "test_architecture.py")
    checks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(checks)

    def short(name: str) -> str:
        return name.removeprefix("coopreach.")

    return {short(u): {short(v) for v in vs} - set(BASE)
            for u, vs in checks._package_graph().items() if short(u) not in BASE}


def reduction(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The transitive reduction of an acyclic graph: the arrows no longer path implies."""
    @functools.cache
    def below(u: str) -> frozenset[str]:
        return frozenset().union(*({v} | below(v) for v in graph[u]))

    return {u: {v for v in vs if not any(v in below(w) for w in vs if w != v)}
            for u, vs in graph.items()}


def levels(graph: dict[str, set[str]]) -> dict[str, int]:
    """A row per node, 0 at the bottom.

    One above the highest row it imports from, then raised to just below its lowest importer
    (so a family sits next to what uses it).
    """
    @functools.cache
    def longest(u: str) -> int:
        return 1 + max((longest(v) for v in graph[u]), default=-1)

    level = {u: longest(u) for u in graph}
    importers = {u: {w for w in graph if u in graph[w]} for u in graph}
    for u in sorted(graph, key=lambda n: (-level[n], n)):
        if importers[u]:
            level[u] = min(level[w] for w in importers[u]) - 1
    return level


def _label(name: str) -> str:
    return f"{name}/" if (PKG / name).is_dir() else f"{name}.py"


def _role(name: str) -> str:
    return next((r for r, (_, _, members) in ROLES.items() if name in members), "")


def layout(graph: dict[str, set[str]]):
    """Rows, positions and the arrows' paths of the reduced graph.

    Returns
    -------
    nodes : dict
        name -> (x centre, y centre, width) of every real node.
    edges : list
        (importer, imported, [(x, y), ...]) with the points an arrow passes through, from the
        bottom of the importer to the top of the imported.
    height : float
        The lowest row's centre.
    """
    level = levels(graph)
    rows: dict[int, list[str]] = {}
    chains: list[tuple[str, str, list[str]]] = []
    width = {u: len(_label(u)) * CHAR_W + 16 for u in graph}
    for u in graph:
        rows.setdefault(level[u], []).append(u)
    for u in sorted(graph):
        for v in sorted(graph[u]):
            chain = []
            for lv in range(level[u] - 1, level[v], -1):
                d = f"{u}>{v}@{lv}"
                rows.setdefault(lv, []).append(d)
                width[d] = DUMMY_W
                level[d] = lv
                chain.append(d)
            chains.append((u, v, chain))
    up: dict[str, list[str]] = {n: [] for n in width}
    down: dict[str, list[str]] = {n: [] for n in width}
    for u, v, chain in chains:
        path = [u, *chain, v]
        for a, b in zip(path, path[1:], strict=False):
            down[a].append(b)
            up[b].append(a)
    top = max(rows)
    order = {lv: sorted(rows[lv]) for lv in rows}

    def count(order_: dict[int, list[str]]) -> int:
        pos = {n: i for lv in order_ for i, n in enumerate(order_[lv])}
        total = 0
        for lv in order_:
            pairs = [(pos[a], pos[b]) for a in order_[lv] for b in down[a]]
            total += sum(1 for i, (a1, b1) in enumerate(pairs) for a2, b2 in pairs[i + 1:]
                         if (a1 - a2) * (b1 - b2) < 0)
        return total

    best, best_count = {lv: list(o) for lv, o in order.items()}, count(order)
    for sweep in range(SWEEPS):
        going_down = sweep % 2 == 0
        for lv in (range(top - 1, -1, -1) if going_down else range(1, top + 1)):
            if lv not in order:
                continue
            pos = {n: i for o in order.values() for i, n in enumerate(o)}

            def key(n: str, pos: dict = pos, going_down: bool = going_down) -> tuple:
                near = up[n] if going_down else down[n]
                bary = sum(pos[m] for m in near) / len(near) if near else pos[n]
                return (bary, pos[n])

            order[lv] = sorted(order[lv], key=key)
        c = count(order)
        if c < best_count:
            best, best_count = {lv: list(o) for lv, o in order.items()}, c
    order = best

    x: dict[str, float] = {}
    for row in order.values():
        at = 0.0
        for n in row:
            x[n] = at + width[n] / 2
            at += width[n] + GAP
    for _ in range(40):
        for _, row in sorted(order.items()):
            want = [sum(x[m] for m in up[n] + down[n]) / len(up[n] + down[n])
                    if up[n] + down[n] else x[n] for n in row]
            sep = [(width[a] + width[b]) / 2 + GAP for a, b in zip(row, row[1:], strict=False)]
            left, right = list(want), list(want)
            for i in range(1, len(row)):
                left[i] = max(want[i], left[i - 1] + sep[i - 1])
            for i in range(len(row) - 2, -1, -1):
                right[i] = min(want[i], right[i + 1] - sep[i])
            for n, a, b in zip(row, left, right, strict=True):
                x[n] = (a + b) / 2
    shift = MARGIN - min(x[n] - width[n] / 2 for n in x)
    y = {n: TOP + (top - level[n]) * ROW + BOX_H / 2 for n in width}
    nodes = {u: (x[u] + shift, y[u], width[u]) for u in graph}
    edges = []
    for u, v, chain in chains:
        pts = [(x[u] + shift, y[u] + BOX_H / 2)]
        for d in chain:
            pts += [(x[d] + shift, y[d] - BOX_H / 2), (x[d] + shift, y[d] + BOX_H / 2)]
        pts.append((x[v] + shift, y[v] - BOX_H / 2))
        edges.append((u, v, pts))
    return nodes, edges, TOP + top * ROW + BOX_H / 2


def _f(v: float) -> str:
    return f"{v:.1f}".removesuffix(".0")


def _path(pts: list[tuple[float, float]]) -> str:
    """Vertical where the arrow crosses a row, a smooth S-curve between rows."""
    (x0, y0), rest = pts[0], pts[1:]
    d = [f"M {_f(x0)} {_f(y0)}"]
    for i, (x1, y1) in enumerate(rest):
        if i % 2 == 0:  # between rows
            mid = (y0 + y1) / 2
            d.append(f"C {_f(x0)} {_f(mid)} {_f(x1)} {_f(mid)} {_f(x1)} {_f(y1)}")
        else:           # through a row's gap
            d.append(f"L {_f(x1)} {_f(y1)}")
        x0, y0 = x1, y1
    return " ".join(d)


def svg(graph: dict[str, set[str]] | None = None) -> str:
    """The SVG text of the package graph.

    Parameters
    ----------
    graph : dict, optional
        family -> the families it imports; the package's own (:func:`package_graph`) by
        default.
    """
    full = package_graph() if graph is None else graph
    drawn = reduction(full)
    nodes, edges, bottom = layout(drawn)
    right = max(x + w / 2 for x, _, w in nodes.values()) + MARGIN
    width = max(right, MIN_WIDTH)
    centre = (width - right) / 2  # the graph in the middle of a canvas the title sets
    nodes = {n: (x + centre, y, w) for n, (x, y, w) in nodes.items()}
    edges = [(u, v, [(x + centre, y) for x, y in pts]) for u, v, pts in edges]
    base_y = bottom + BOX_H / 2 + 28
    legend_y = base_y + BOX_H + 26
    height = legend_y + 18 * len(ROLES) + MARGIN
    n_full, n_drawn = sum(map(len, full.values())), sum(map(len, drawn.values()))
    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{_f(width)}" height="{_f(height)}" '
        f'viewBox="0 0 {_f(width)} {_f(height)}"',
        '     font-family="DejaVu Sans, Helvetica, Arial, sans-serif" font-size="12" '
        'fill="#222">',
        "  <!-- written by docs/architecture_graph.py from the package's imports; "
        "do not edit -->",
        "  <title>coopreach: the packages and their imports</title>",
        f"  <desc>{len(nodes)} top-level modules and packages of coopreach; an arrow from A "
        f"to B means that A imports B ({n_drawn} arrows drawn of {n_full}: an import implied "
        f"by a path of arrows is left out). {', '.join(BASE)} are imported by nearly every "
        "package and drawn as a strip at the bottom.</desc>",
        "  <defs>",
        '    <marker id="arrow" viewBox="0 0 10 10" refX="9" refY="5" markerWidth="7" '
        'markerHeight="7" orient="auto-start-reverse">',
        '      <path d="M 0 0 L 10 5 L 0 10 z" fill="#555"/>',
        "    </marker>",
        "  </defs>",
        f'  <text x="{_f(MARGIN)}" y="22" font-weight="bold" font-size="14">coopreach: '
        "a box per top-level module or package, an arrow A → B when A imports B</text>",
        f'  <text x="{_f(MARGIN)}" y="42" font-size="11" fill="#444">{n_drawn} of the '
        f"{n_full} imports between them drawn: one that a path of arrows already implies is "
        "left out. Dependencies point down.</text>",
    ]
    for u, v, pts in edges:
        out.append(f'  <path d="{_path(pts)}" fill="none" stroke="#666" stroke-width="1.3" '
                   f'marker-end="url(#arrow)"><title>{escape(u)} imports {escape(v)}</title>'
                   "</path>")
    for name in sorted(nodes):
        x, y, w = nodes[name]
        role = _role(name)
        fill = ROLES[role][1] if role else UNLISTED
        out.append(f'  <g><title>coopreach.{escape(name)}</title>'
                   f'<rect x="{_f(x - w / 2)}" y="{_f(y - BOX_H / 2)}" width="{_f(w)}" '
                   f'height="{_f(BOX_H)}" rx="5" fill="{fill}" stroke="#555" '
                   'stroke-width="1.1"/>'
                   f'<text x="{_f(x)}" y="{_f(y + 4)}" text-anchor="middle" '
                   'font-family="DejaVu Sans Mono, Menlo, Consolas, monospace">'
                   f"{escape(_label(name))}</text></g>")
    strip = "   ".join(_label(b) for b in BASE)
    out += [
        f'  <rect x="{_f(MARGIN)}" y="{_f(base_y)}" width="{_f(width - 2 * MARGIN)}" '
        f'height="{_f(BOX_H)}" rx="5" fill="#f2f2f2" stroke="#555" stroke-width="1.1"/>',
        f'  <text x="{_f(width / 2)}" y="{_f(base_y + BOX_H / 2 + 4)}" text-anchor="middle">'
        f'<tspan font-family="DejaVu Sans Mono, Menlo, Consolas, monospace">{strip}</tspan>'
        "   imported by nearly every package (no arrows)</text>",
    ]
    for k, (_, (text, fill, _members)) in enumerate(ROLES.items()):
        ly = legend_y + 18 * k
        out.append(f'  <rect x="{_f(MARGIN)}" y="{_f(ly - 10)}" width="14" height="12" '
                   f'fill="{fill}" stroke="#555" stroke-width="0.8"/>'
                   f'<text x="{_f(MARGIN + 22)}" y="{_f(ly)}" font-size="11">{escape(text)}'
                   "</text>")
    out.append("</svg>")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    SVG.write_text(svg())
    print(f"wrote {SVG.relative_to(ROOT)}")
