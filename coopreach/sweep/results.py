"""The rows of a sweep: :class:`SweepResults`, its :class:`Pivot`, and :func:`load_results`.

:meth:`SweepResults.pivot` puts a metric on the levels of two parameters (numeric ones with
many distinct values, as random samples have, cut into bins), which the heat maps draw.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import OptionalDependencyError, SweepError
from . import tables
from .checksums import check_finished
from .parameters import PARAMETERS, _unknown
from .spec import SweepSpec, load_spec
from .tables import _py, check_run_ids, merge_chunks, read_meta, read_table, results_meta


@dataclass(eq=False)
class SweepResults:
    """The rows of a sweep, column by column.

    Attributes
    ----------
    columns : dict of str to ndarray
        ``run_id``, ``sample``, the parameters, the metrics of SPEC §5 (units in the names),
        ``error``, ``error_type`` and ``elapsed_s`` (wall time per run, averaged over the
        task that ran it: its chunk, or the part of its chunk a worker ran [s]).
    spec : SweepSpec or None
        The description, when read from a results folder.
    complete : bool
        Whether every run of ``spec`` has a row.
    timing : dict
        Filled by :func:`run_sweep`: ``new_runs``, ``elapsed_s``, ``runs_per_s``.
    """

    columns: dict[str, np.ndarray]
    spec: SweepSpec | None = None
    complete: bool = True
    path: Path | None = None
    timing: dict[str, float] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.columns["run_id"]) if "run_id" in self.columns else 0

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.columns:
            raise _unknown("column", name, list(self.columns), "the sweep results")
        return self.columns[name]

    def __repr__(self) -> str:
        return (f"SweepResults({len(self)} rows, {int(self.failed.sum())} failed, "
                f"{'complete' if self.complete else 'incomplete'})")

    @property
    def parameter_names(self) -> list[str]:
        """Parameter columns."""
        if self.spec is not None:
            return [n for n in self.spec.parameter_names if n in self.columns]
        return [n for n in self.columns if n in PARAMETERS]

    @property
    def metric_names(self) -> list[str]:
        """Metric columns (SPEC §5)."""
        skip = {"run_id", "sample", "error", "error_type", "elapsed_s", *PARAMETERS,
                *(self.spec.parameter_names if self.spec is not None else ())}
        return [n for n in self.columns if n not in skip]

    @property
    def failed(self) -> np.ndarray:
        """Boolean mask of the runs that recorded an error."""
        err = self.columns.get("error", np.array([""] * len(self), dtype=object))
        return np.array([bool(e) for e in err], dtype=bool)

    def rows(self) -> list[dict[str, Any]]:
        """One dict per run, sorted by run id."""
        names = list(self.columns)
        return [{n: _py(self.columns[n][i]) for n in names} for i in range(len(self))]

    def mask(self, where: Mapping[str, Any] | None = None) -> np.ndarray:
        """Rows whose columns equal the values of ``where`` (e.g. ``{"coupling": "none"}``)."""
        keep = np.ones(len(self), dtype=bool)
        for name, value in (where or {}).items():
            col = self[name]
            if col.dtype == object:
                hit = col == str(value)
            else:
                hit = col == float(value)
            if not hit.any():
                levels = sorted({_py(v) for v in col}, key=str)
                raise SweepError(f"no run has {name} = {value!r}; values: {levels}")
            keep &= hit
        return keep

    def pivot(self, metric: str, x: str, y: str, where: Mapping[str, Any] | None = None,
              reduce: str = "mean", bins: int = 10) -> Pivot:
        """``metric`` over the levels of parameters ``x`` and ``y``.

        Rows with equal ``(x, y)`` are combined by ``reduce`` (mean, median, min, max),
        failed runs left out (a cell with no successful run is NaN). A numeric parameter with
        more than 24 distinct values (random samples) is cut into ``bins`` equal bins.
        """
        for role, name in (("x", x), ("y", y)):
            if name not in self.columns or name not in self.parameter_names:
                raise _unknown(f"{role} parameter", name, self.parameter_names,
                               "the sweep results")
        if x == y:
            raise SweepError(f"x and y must be two different parameters; both are {x!r}")
        if metric not in self.metric_names:
            raise _unknown("metric", metric, self.metric_names, "the sweep results")
        funcs = {"mean": np.mean, "median": np.median, "min": np.min, "max": np.max}
        if reduce not in funcs:
            raise _unknown("reduction", reduce, list(funcs), "pivot")
        chosen, failed = self.mask(where), self.failed
        xi, xl = _levels(self.columns[x], bins)
        yi, yl = _levels(self.columns[y], bins)
        Z = np.full((len(yl), len(xl)), np.nan)
        counts = np.zeros((len(yl), len(xl)), dtype=int)
        n_failed = np.zeros((len(yl), len(xl)), dtype=int)
        values = np.asarray(self.columns[metric], dtype=float)
        for j in range(len(yl)):
            for i in range(len(xl)):
                cell = chosen & (xi == i) & (yi == j)
                n_failed[j, i] = int((cell & failed).sum())
                sel = cell & ~failed & ~np.isnan(values)
                counts[j, i] = int(sel.sum())
                if counts[j, i]:
                    Z[j, i] = float(funcs[reduce](values[sel]))
        return Pivot(metric, x, y, xl, yl, Z, counts, n_failed)

    def to_pandas(self) -> Any:
        """Return the rows as a pandas DataFrame (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise OptionalDependencyError("to_pandas needs pandas; pip install pandas") from None
        return pd.DataFrame(self.columns)


@dataclass(frozen=True, eq=False)
class Pivot:
    """A metric on the levels of two parameters: ``Z[j, i]`` at ``(x[i], y[j])``.

    ``counts[j, i]`` successful runs make up a cell, ``n_failed[j, i]`` failed ones are left
    out; a cell without a successful run is NaN.
    """

    metric: str
    x_name: str
    y_name: str
    x: list[Any]
    y: list[Any]
    Z: np.ndarray
    counts: np.ndarray
    n_failed: np.ndarray


def _levels(col: np.ndarray, bins: int) -> tuple[np.ndarray, list[Any]]:
    """Index of each row's level, and the levels (numbers sorted; text in first-seen order)."""
    if col.dtype == object:
        levels = list(dict.fromkeys(col.tolist()))
        index = {v: i for i, v in enumerate(levels)}
        return np.array([index[v] for v in col.tolist()]), levels
    values = np.asarray(col, dtype=float)
    levels = np.unique(values[np.isfinite(values)])
    if len(levels) <= 24:
        return np.searchsorted(levels, values), [float(v) for v in levels]
    edges = np.linspace(levels[0], levels[-1], bins + 1)
    index = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, bins - 1)
    return index, [float(v) for v in 0.5 * (edges[:-1] + edges[1:])]


def load_results(out: str | os.PathLike[str]) -> SweepResults:
    """Read the rows of the sweep in folder ``out``: ``results.*``, or its finished chunks.

    The results table must carry the record of this folder's sweep.toml and hold each run id
    exactly once; each chunk is checked as :func:`~coopreach.sweep.tables.merge_chunks` does,
    and its bytes against the SHA-256 recorded when it was written.

    Raises
    ------
    SweepError
        If ``out`` holds no sweep (no ``sweep.toml``), its results table is unreadable or
        another sweep's, or a chunk fails its check.
    """
    out = Path(out)
    if not (out / "sweep.toml").is_file():
        raise SweepError(f"no sweep results in {str(out)!r} (no sweep.toml); run `coopreach "
                         f"sweep SPEC_FILE --out {out}` first")
    spec = load_spec(out / "sweep.toml")
    for suffix in (tables.table_suffix(), ".parquet", ".csv"):
        final = out / f"results{suffix}"
        if final.is_file():
            cols = _read_results(final, spec)
            break
    else:
        final, cols = None, merge_chunks(out, spec)
        check_finished(out, spec)
    n = len(cols.get("run_id", ()))
    return SweepResults(cols, spec, complete=n == spec.n_runs, path=final)


def _read_results(path: Path, spec: SweepSpec) -> dict[str, np.ndarray]:
    """The columns of a final results table, checked against ``spec``."""
    fix = (f"delete it and rerun `coopreach sweep {path.parent / 'sweep.toml'}` to rebuild "
           "it from the chunks")
    try:
        meta = read_meta(path)
        cols = read_table(path)
    except Exception as exc:  # noqa: BLE001 - any reader error: the file cannot be used
        raise SweepError(f"cannot read {str(path)!r} ({type(exc).__name__}: "
                         f"{' '.join(str(exc).split())[:200]}); {fix}") from None
    want = results_meta(spec)
    if meta is None or {k: meta.get(k) for k in want} != want:
        why = ("carries no coopreach record" if meta is None
               else "belongs to another sweep" if meta.get("spec_sha256") != spec.sha256
               else f"has the record {meta}, expected {want}")
        raise SweepError(f"{str(path)!r} {why}; {fix}")
    if "run_id" not in cols:
        raise SweepError(f"{str(path)!r} has no run_id column; {fix}")
    check_run_ids(cols["run_id"], spec, True, repr(str(path)))
    return cols
