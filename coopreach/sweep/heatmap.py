"""Heat maps of a sweep: :func:`plot_heatmap` (a Figure) and :func:`save_heatmap` (a PNG).

A metric over two parameters, optionally as the relative change against baseline rows
(e.g. ``coupling = "none"``) on a diverging scale; a grey cell says why it has no value.
"""

from __future__ import annotations

import io
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import OptionalDependencyError, SweepError
from ..files.atomic import atomic_write
from .parameters import PARAMETERS
from .results import Pivot, SweepResults, load_results


def _parse_where(where: Mapping[str, Any] | Sequence[str] | None) -> dict[str, Any]:
    if where is None:
        return {}
    if isinstance(where, Mapping):
        return dict(where)
    out = {}
    for item in where:
        if "=" not in item:
            raise SweepError(f"a filter is NAME=VALUE; received {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def _typed(results: SweepResults, where: Mapping[str, Any]) -> dict[str, Any]:
    out = {}
    for k, v in where.items():
        col = results[k]
        if col.dtype != object and isinstance(v, str):
            try:
                v = float(v)
            except ValueError:
                raise SweepError(f"{k} is numeric; received {v!r}") from None
        out[k] = v
    return out


def plot_heatmap(results: SweepResults | str | os.PathLike[str], metric: str, x: str, y: str,
                 where: Mapping[str, Any] | Sequence[str] | None = None,
                 baseline: Mapping[str, Any] | Sequence[str] | None = None,
                 reduce: str = "mean", ax: Any = None) -> Any:
    """Draw a heat map of ``metric`` over the parameters ``x`` and ``y``; return the Figure.

    With ``baseline`` (e.g. ``{"coupling": "none"}``), plot the relative change
    ``metric / metric_baseline − 1`` [%] against the rows where the ``baseline`` values
    replace those of ``where``, on a diverging scale centred at 0.
    """
    try:
        import matplotlib.pyplot as plt
        from matplotlib.colors import TwoSlopeNorm
    except ImportError:
        raise OptionalDependencyError("heat maps need matplotlib; pip install "
                                      "coopreach[plot]") from None
    res = results if isinstance(results, SweepResults) else load_results(results)
    cond = _typed(res, _parse_where(where))
    piv = res.pivot(metric, x, y, cond, reduce)
    Z, Z0, label, cmap, norm = piv.Z, None, metric, "viridis", None
    title = f"{metric} ({reduce} over runs)" if (piv.counts > 1).any() else metric
    if baseline:
        base = {**cond, **_typed(res, _parse_where(baseline))}
        Z0 = res.pivot(metric, x, y, base, reduce).Z
        with np.errstate(divide="ignore", invalid="ignore"):
            Z = np.where((piv.Z == 0) & (Z0 == 0), 0.0, 100.0 * (piv.Z / Z0 - 1.0))
        Z[~np.isfinite(Z)] = np.nan  # a change against a zero baseline has no percentage
        label = f"change of {metric} [%]"
        span = float(np.nanmax(np.abs(Z))) if np.isfinite(Z).any() else 1.0
        cmap, norm = "RdBu_r", TwoSlopeNorm(0.0, -max(span, 1e-9), max(span, 1e-9))
        title = (f"{_fmt_cond(cond) or 'rows'} vs {_fmt_cond(base)}: {metric}\n"
                 "blue = lower than the baseline, red = higher")
    elif cond:
        title += f"\n{_fmt_cond(cond)}"
    if not np.isfinite(Z).any():
        raise SweepError(f"no successful run gives {metric} for the chosen rows "
                         f"({_fmt_cond(cond) or 'all rows'}); see the error column")
    if ax is None:
        fig, ax = plt.subplots(figsize=(1.1 * len(piv.x) + 3.2, 0.7 * len(piv.y) + 2.6),
                               layout="constrained")
    else:
        fig = ax.figure
    cm = plt.get_cmap(cmap).with_extremes(bad="0.85")  # grey: no value (see _why_blank)
    im = ax.imshow(np.ma.masked_invalid(Z), origin="lower", aspect="auto", cmap=cm, norm=norm)
    ax.set_xticks(range(len(piv.x)), [_fmt(v) for v in piv.x])
    ax.set_yticks(range(len(piv.y)), [_fmt(v) for v in piv.y])
    ax.set_xlabel(f"{x}: {PARAMETERS.get(x, '')}".rstrip(": "), fontsize=9)
    ax.set_ylabel(y)
    ax.set_title(title, fontsize=10)
    fig.colorbar(im, ax=ax, label=label)
    if Z.size <= 225:
        lo, hi = im.norm.vmin, im.norm.vmax
        for j in range(Z.shape[0]):
            for i in range(Z.shape[1]):
                v = Z[j, i]
                if not np.isfinite(v):
                    why = _why_blank(piv, j, i, Z0 if baseline else None)
                    ax.text(i, j, why, ha="center", va="center", fontsize=8)
                    continue
                rel = (v - lo) / (hi - lo) if hi > lo else 0.5
                dark = rel < 0.6 if cmap == "viridis" else abs(rel - 0.5) > 0.3
                ax.text(i, j, f"{v:+.0f} %" if baseline else f"{v:.3g}", ha="center",
                        va="center", fontsize=8, color="white" if dark else "black")
    return fig


def _why_blank(piv: Pivot, j: int, i: int, Z0: np.ndarray | None) -> str:
    """Why cell (j, i) has no colour: no successful run, an infinite value, a zero baseline."""
    if not piv.counts[j, i]:
        return "failed" if piv.n_failed[j, i] else "no run"
    if np.isinf(piv.Z[j, i]):
        return "inf"
    if Z0 is not None and np.isinf(Z0[j, i]):
        return "baseline inf"
    return "baseline 0" if Z0 is not None else "n/a"


def _file_pyplot(what: str) -> Any:
    """pyplot for drawing into a file (the Agg backend unless pyplot is already in use)."""
    try:
        import matplotlib
    except ImportError:
        raise OptionalDependencyError(f"{what} need matplotlib; pip install "
                                      "coopreach[plot]") from None
    if "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")  # a file, not a window
    import matplotlib.pyplot as plt

    return plt


def _write_png(plt: Any, fig: Any, path: Path) -> Path:
    """``fig`` as PNG at ``path``, written atomically; the figure is closed."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=130)
    plt.close(fig)
    atomic_write(path, lambda fh: fh.write(buf.getvalue()))
    return path


def _fmt(v: Any) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def _fmt_cond(cond: Mapping[str, Any]) -> str:
    return ", ".join(f"{k} = {_fmt(v)}" for k, v in cond.items())


def save_heatmap(out: str | os.PathLike[str], metric: str, x: str, y: str,
                 where: Mapping[str, Any] | Sequence[str] | None = None,
                 baseline: Mapping[str, Any] | Sequence[str] | None = None,
                 reduce: str = "mean", path: str | os.PathLike[str] | None = None) -> Path:
    """Draw :func:`plot_heatmap` of the sweep in ``out`` and save it as PNG (atomically).

    The default file is ``out/heatmap-METRIC-X-Y[-FILTERS].png``.
    """
    plt = _file_pyplot("heat maps")
    fig = plot_heatmap(out, metric, x, y, where, baseline, reduce)
    if path is None:
        tags = [f"{k}={v}" for k, v in _parse_where(where).items()]
        tags += [f"vs-{k}={v}" for k, v in _parse_where(baseline).items()]
        stem = "-".join(["heatmap", metric, x, y, *tags])
        path = Path(out) / f"{stem}.png"
    return _write_png(plt, fig, Path(path))
