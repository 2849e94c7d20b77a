"""Tables of rows: Parquet where pyarrow is installed, CSV otherwise; chunk files.

:func:`write_table` and :func:`read_table` move rows to and from one file (written
atomically); :func:`chunk_path`, :func:`finished_chunks` and :func:`merge_chunks` find and
join the per-chunk tables of a results folder.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..trajectory import atomic_write
from .spec import SweepSpec

CHUNK_DIR = "chunks"
_TEXT_COLUMNS = ("coupling", "error", "error_type")
_INT_COLUMNS = ("run_id", "sample")


def table_suffix() -> str:
    """``.parquet`` where pyarrow is installed, else ``.csv``."""
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return ".csv"
    return ".parquet"


def _columns(rows: Sequence[Mapping[str, Any]]) -> dict[str, list[Any]]:
    names: dict[str, None] = {}
    for row in rows:
        names.update(dict.fromkeys(row))
    cols: dict[str, list[Any]] = {}
    for n in names:
        text = n in _TEXT_COLUMNS or any(isinstance(r.get(n), str) for r in rows)
        fill = "" if text else math.nan
        cols[n] = [r.get(n, fill) if r.get(n) is not None else fill for r in rows]
    return cols


def write_table(path: Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    """Write rows to ``path`` (.parquet or .csv) atomically; return the path."""
    cols = _columns(rows)
    if path.suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table(cols)
        atomic_write(path, lambda fh: pq.write_table(table, fh))
    else:
        def write(fh: Any) -> None:
            w = csv.writer(fh)
            w.writerow(list(cols))
            w.writerows(zip(*[[repr(v) if isinstance(v, float) else v for v in c]
                              for c in cols.values()], strict=True))

        atomic_write(path, write, mode="w")
    return path


def read_table(path: Path) -> dict[str, np.ndarray]:
    """Columns of a table written by :func:`write_table`."""
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        return {n: np.asarray(table.column(n).to_pylist(),
                              dtype=object if table.schema.field(n).type == "string" else None)
                for n in table.column_names}
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, [])
        raw = list(zip(*reader, strict=True)) or [()] * len(header)
    cols: dict[str, np.ndarray] = {}
    for n, values in zip(header, raw, strict=True):
        if n in _INT_COLUMNS:
            cols[n] = np.array([int(v) for v in values], dtype=int)
            continue
        if n not in _TEXT_COLUMNS:
            try:
                cols[n] = np.array([float(v) if v else math.nan for v in values], dtype=float)
                continue
            except ValueError:
                pass
        cols[n] = np.array(values, dtype=object)
    return cols


def chunk_path(out: Path, chunk: int, suffix: str | None = None) -> Path:
    """``out/chunks/chunk-NNNNN.parquet`` (or ``.csv``)."""
    return Path(out) / CHUNK_DIR / f"chunk-{chunk:05d}{suffix or table_suffix()}"


def finished_chunks(out: Path, spec: SweepSpec) -> dict[int, Path]:
    """Chunks of ``spec`` whose table exists in ``out`` (either format)."""
    done = {}
    for c in range(spec.n_chunks):
        for suffix in (".parquet", ".csv"):
            p = chunk_path(out, c, suffix)
            if p.is_file():
                done[c] = p
                break
    return done


def _py(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


def _concat(tables: Sequence[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    names: dict[str, None] = {}
    for t in tables:
        names.update(dict.fromkeys(t))
    out = {}
    for n in names:
        parts = []
        text = any(n in t and t[n].dtype == object for t in tables)
        for t in tables:
            length = len(next(iter(t.values()))) if t else 0
            if n in t and text and t[n].dtype != object:
                parts.append(np.array([json.dumps(_py(v)) for v in t[n]], dtype=object))
            elif n in t:
                parts.append(t[n])
            else:
                parts.append(np.full(length, "" if text else math.nan,
                                     dtype=object if text else float))
        out[n] = np.concatenate(parts) if parts else np.array([])
    if "run_id" in out:
        order = np.argsort(out["run_id"], kind="stable")
        out = {n: c[order] for n, c in out.items()}
    return out


def merge_chunks(out: Path, spec: SweepSpec) -> dict[str, np.ndarray]:
    """Every finished chunk's rows, sorted by run id."""
    return _concat([read_table(p) for _, p in sorted(finished_chunks(out, spec).items())])
