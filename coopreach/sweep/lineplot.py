"""Line plots of a sweep: :func:`plot_lines` (a Figure) and :func:`save_lineplot` (a PNG).

One metric against one swept parameter ``x``, one line per value of another parameter ``hue``
(e.g. the final error against a gain, one line per coupling). Runs sharing a point combine by
``reduce``; failed runs are left out, and the legend says how many.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import OptionalDependencyError, SweepError
from .heatmap import _file_pyplot, _fmt, _fmt_cond, _parse_where, _typed, _write_png
from .parameters import PARAMETERS, _unknown
from .results import SweepResults, _levels, load_results

REDUCTIONS = {"mean": np.mean, "median": np.median, "min": np.min, "max": np.max}
"""How runs sharing a point (the same ``x`` and ``hue``) combine."""


def line_data(res: SweepResults, metric: str, x: str, hue: str | None = None,
              where: Mapping[str, Any] | None = None, reduce: str = "mean", bins: int = 10
              ) -> tuple[list[Any], list[tuple[Any, np.ndarray, int]]]:
    """The points of :func:`plot_lines`: the ``x`` levels, and per ``hue`` level its values.

    Returns
    -------
    x_levels : list
        Numbers sorted (cut into ``bins`` bins beyond 24 distinct values), text as first seen.
    lines : list of (hue level, values, failed runs)
        ``values[i]`` is ``metric`` at ``x_levels[i]`` combined by ``reduce`` (NaN where no
        run succeeded); the hue level is None without ``hue``.

    Raises
    ------
    SweepError
        ``x`` or ``hue`` is not a parameter column, ``metric`` not a metric column (each
        message lists the valid ones), ``x == hue``, an unknown ``reduce``.
    """
    names = res.parameter_names
    for role, name in (("x", x), ("hue", hue)):
        if name is not None and (name not in res.columns or name not in names):
            raise _unknown(f"{role} parameter", name, names, "the sweep results")
    if hue == x:
        raise SweepError(f"--x and --hue must be two different parameters; both are {x!r}")
    if metric not in res.metric_names:
        raise _unknown("metric", metric, res.metric_names, "the sweep results")
    if reduce not in REDUCTIONS:
        raise _unknown("reduction", reduce, list(REDUCTIONS), "the line plot")
    chosen, failed = res.mask(where), res.failed
    values = np.asarray(res.columns[metric], dtype=float)
    xi, xl = _levels(res.columns[x], bins)
    if hue is None:
        hi, hl = np.zeros(len(res), dtype=int), [None]
    else:
        hi, hl = _levels(res.columns[hue], bins)
    lines = []
    for j, level in enumerate(hl):
        ys = np.full(len(xl), np.nan)
        n_failed = 0
        for i in range(len(xl)):
            point = chosen & (xi == i) & (hi == j)
            n_failed += int((point & failed).sum())
            sel = point & ~failed & ~np.isnan(values)
            if sel.any():
                ys[i] = float(REDUCTIONS[reduce](values[sel]))
        if (chosen & (hi == j)).any():
            lines.append((level, ys, n_failed))
    return xl, lines


def plot_lines(results: SweepResults | str | os.PathLike[str], metric: str, x: str,
               hue: str | None = None, where: Mapping[str, Any] | Sequence[str] | None = None,
               reduce: str = "mean", ax: Any = None) -> Any:
    """Draw ``metric`` against the parameter ``x``, a line per value of ``hue``; the Figure.

    ``where`` (``{"coupling": "none"}`` or ``["coupling=none"]``) keeps some runs. A text
    parameter ``x`` is drawn at evenly spaced positions labelled by its values.
    """
    try:
        import matplotlib.pyplot as plt
    except ImportError:
        raise OptionalDependencyError("line plots need matplotlib; pip install "
                                      "coopreach[plot]") from None
    res = results if isinstance(results, SweepResults) else load_results(results)
    cond = _typed(res, _parse_where(where))
    xl, lines = line_data(res, metric, x, hue, cond, reduce)
    if not any(np.isfinite(ys).any() for _, ys, _ in lines):
        raise SweepError(f"no successful run gives {metric} for the chosen rows "
                         f"({_fmt_cond(cond) or 'all rows'}); see the error column")
    text_x = res.columns[x].dtype == object
    pos = np.arange(len(xl), dtype=float) if text_x else np.asarray(xl, dtype=float)
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.4, 4.2), layout="constrained")
    else:
        fig = ax.figure
    for level, ys, n_failed in lines:
        label = None if hue is None else f"{hue} = {_fmt(level)}"
        if n_failed:
            label = f"{label or metric} ({n_failed} failed)"
        ax.plot(pos, ys, marker="o", linewidth=1.8, label=label)
    if text_x:
        ax.set_xticks(pos, [_fmt(v) for v in xl])
    ax.set_xlabel(f"{x}: {PARAMETERS.get(x, '')}".rstrip(": "), fontsize=9)
    ax.set_ylabel(metric)
    title = f"{metric} ({reduce} over runs)" if len(res) > len(xl) * len(lines) else metric
    ax.set_title(title + (f"\n{_fmt_cond(cond)}" if cond else ""), fontsize=10)
    ax.grid(alpha=0.3)
    if hue is not None or any(n for _, _, n in lines):
        ax.legend(fontsize=8)
    return fig


def save_lineplot(out: str | os.PathLike[str], metric: str, x: str, hue: str | None = None,
                  where: Mapping[str, Any] | Sequence[str] | None = None,
                  reduce: str = "mean", path: str | os.PathLike[str] | None = None) -> Path:
    """Draw :func:`plot_lines` of the sweep in ``out`` and save it as PNG (atomically).

    The default file is ``out/lines-METRIC-X[-HUE][-FILTERS].png``.
    """
    plt = _file_pyplot("line plots")
    fig = plot_lines(out, metric, x, hue, where, reduce)
    if path is None:
        tags = [f"{k}={v}" for k, v in _parse_where(where).items()]
        stem = "-".join(["lines", metric, x, *([hue] if hue else []), *tags])
        path = Path(out) / f"{stem}.png"
    return _write_png(plt, fig, Path(path))
