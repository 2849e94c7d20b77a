"""Tables of rows: Parquet where pyarrow is installed, CSV otherwise; chunk files and checks.

:func:`write_table` and :func:`read_table` move rows to and from one file (written
atomically); :func:`chunk_path`, :func:`finished_chunks`, :func:`verified_chunks` and
:func:`merge_chunks` find, check and join the per-chunk tables of a results folder.

Every table a sweep writes carries a record (a small JSON object): in Parquet the key-value
metadata ``coopreach`` of its schema, in CSV a first line ``# coopreach {...}`` (read it with
``pandas.read_csv(path, skiprows=1)``). A chunk's record is ``{"format": 1, "kind": "chunk",
"spec_sha256": ..., "chunk": c, "run_ids": [start, stop]}`` (run ids ``start <= r < stop``);
the final ``results`` table's is the same with ``"kind": "results"`` and no ``chunk``. A chunk
is used only when its record names this sweep's hash (:attr:`SweepSpec.sha256`) and this chunk,
its ``run_id`` column holds exactly the chunk's run ids in order, its ``sample`` column matches,
and its columns have the expected kinds (:func:`check_chunk`).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import logging
import math
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import SweepError
from ..files.atomic import atomic_write
from .spec import SweepSpec

CHUNK_DIR = "chunks"
_TEXT_COLUMNS = ("coupling", "error", "error_type")
_INT_COLUMNS = ("run_id", "sample")
META_KEY = "coopreach"
"""Key of the record in a Parquet schema's metadata."""
META_FORMAT = 1
"""Version of the record; a table with another version is not trusted."""
_CSV_META = "# coopreach "
_CHUNK_NAME = re.compile(r"chunk-(\d+)(\.parquet|\.csv)")
REJECTED_SUFFIX = ".rejected"
"""Appended to the name of a chunk file that failed its check (kept, never read again)."""

log = logging.getLogger("coopreach.sweep")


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


def write_table(path: Path, rows: Sequence[Mapping[str, Any]],
                meta: Mapping[str, Any] | None = None, *,
                into: dict[str, Any] | None = None, remove_stale: bool = True) -> Path:
    """Write rows to ``path`` (.parquet or .csv) atomically, with the record ``meta``.

    ``into`` (a dict), for a Parquet table: receives ``"sha256"``, the SHA-256 of the bytes
    written, and ``"columns"``, the columns as :func:`read_table` reads them back from those
    bytes (so that a sweep can merge the chunks it wrote without reading them again). A CSV
    table leaves it empty. ``remove_stale``: as for
    :func:`~coopreach.files.atomic.atomic_write`.
    """
    return write_columns(path, _columns(rows), meta, into=into, remove_stale=remove_stale)


def write_columns(path: Path, cols: Mapping[str, Sequence[Any] | np.ndarray],
                  meta: Mapping[str, Any] | None = None, *,
                  into: dict[str, Any] | None = None, remove_stale: bool = True) -> Path:
    """Write columns (equal lengths) to ``path`` atomically, with the record ``meta``.

    ``into`` and ``remove_stale``: as for :func:`write_table`.
    """
    path = Path(path)
    record = json.dumps(dict(meta), separators=(",", ":")) if meta is not None else None
    if path.suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table({n: c.tolist() if isinstance(c, np.ndarray) and c.dtype == object
                          else c for n, c in cols.items()})
        if record is not None:
            table = table.replace_schema_metadata({META_KEY: record})
        if into is None:
            atomic_write(path, lambda fh: pq.write_table(table, fh),
                         remove_stale=remove_stale)
        else:  # the same bytes, known before they go to the file
            buffer = io.BytesIO()
            pq.write_table(table, buffer)
            data = buffer.getvalue()
            atomic_write(path, lambda fh: fh.write(data), remove_stale=remove_stale)
            into["sha256"] = hashlib.sha256(data).hexdigest()
            into["columns"] = _arrow_columns(table)
    else:
        lists = [c.tolist() if isinstance(c, np.ndarray) else list(c) for c in cols.values()]

        def write(fh: Any) -> None:
            if record is not None:
                fh.write(f"{_CSV_META}{record}\n")
            w = csv.writer(fh)
            w.writerow(list(cols))
            w.writerows(zip(*[[repr(v) if isinstance(v, float) else v for v in c]
                              for c in lists], strict=True))

        atomic_write(path, write, mode="w", remove_stale=remove_stale)
    return path


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of the bytes of ``path``."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_table(path: Path) -> dict[str, np.ndarray]:
    """Columns of a table written by :func:`write_table` (its record is skipped)."""
    return _read(Path(path))[0]


def read_meta(path: Path) -> dict[str, Any] | None:
    """The record of a table, or None if it has none (not written by a sweep of this version).

    Reads only the Parquet footer or the CSV's first line. Raises what the reader raises on
    an unreadable file (``OSError``, pyarrow's ``ArrowInvalid``, ``ValueError``).
    """
    path = Path(path)
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        raw = (pq.read_schema(path).metadata or {}).get(META_KEY.encode())
        return _parse_meta(raw.decode("utf-8")) if raw is not None else None
    with open(path, newline="", encoding="utf-8") as fh:
        first = fh.readline()
    return _parse_meta(first[len(_CSV_META):]) if first.startswith(_CSV_META) else None


def _parse_meta(text: str) -> dict[str, Any] | None:
    try:
        meta = json.loads(text)
    except json.JSONDecodeError:
        return None
    return meta if isinstance(meta, dict) else None


def _arrow_columns(table: Any) -> dict[str, np.ndarray]:
    """The columns of a pyarrow table as :func:`read_table` gives them (text as objects)."""
    return {n: np.asarray(table.column(n).to_pylist(),
                          dtype=object if table.schema.field(n).type == "string" else None)
            for n in table.column_names}


def _read(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any] | None]:
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        raw = (table.schema.metadata or {}).get(META_KEY.encode())
        meta = _parse_meta(raw.decode("utf-8")) if raw is not None else None
        return _arrow_columns(table), meta
    with open(path, newline="", encoding="utf-8") as fh:
        meta = None
        first = fh.readline()
        if first.startswith(_CSV_META):
            meta = _parse_meta(first[len(_CSV_META):])
        else:
            fh.seek(0)
        reader = csv.reader(fh)
        header = next(reader, [])
        raw_cols = list(zip(*reader, strict=True)) or [()] * len(header)
    cols: dict[str, np.ndarray] = {}
    for n, values in zip(header, raw_cols, strict=True):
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
    return cols, meta


# ---- chunk files ---------------------------------------------------------------------------
def chunk_path(out: Path, chunk: int, suffix: str | None = None) -> Path:
    """``out/chunks/chunk-NNNNN.parquet`` (or ``.csv``)."""
    return Path(out) / CHUNK_DIR / f"chunk-{chunk:05d}{suffix or table_suffix()}"


def chunk_meta(spec: SweepSpec, chunk: int) -> dict[str, Any]:
    """The record of chunk ``chunk`` of ``spec``."""
    runs = spec.chunk_runs(chunk)
    return {"format": META_FORMAT, "kind": "chunk", "spec_sha256": spec.sha256,
            "chunk": chunk, "run_ids": [runs.start, runs.stop]}


def results_meta(spec: SweepSpec) -> dict[str, Any]:
    """The record of the final ``results`` table of ``spec``."""
    return {"format": META_FORMAT, "kind": "results", "spec_sha256": spec.sha256,
            "run_ids": [0, spec.n_runs]}


def _ids(start: int, stop: int) -> str:
    return f"run id {start}" if stop - start == 1 else f"run ids {start}..{stop - 1}"


def _show_ids(ids: Sequence[int]) -> str:
    ids = list(ids)
    if not ids:
        return "no run ids"
    if ids == list(range(ids[0], ids[0] + len(ids))):
        return _ids(ids[0], ids[0] + len(ids))
    head = ", ".join(str(i) for i in ids[:6])
    return f"run ids {head}{', ...' if len(ids) > 6 else ''} ({len(ids)} rows)"


def check_rows(rows: Sequence[Mapping[str, Any]], spec: SweepSpec, chunk: int) -> None:
    """Raise :class:`SweepError` unless ``rows`` hold exactly the run ids of ``chunk``, in order.

    Checked on every chunk an executor hands back, before its table is written.
    """
    want = spec.chunk_runs(chunk)
    got = [r.get("run_id") for r in rows]
    if got != list(want):
        raise SweepError(
            f"chunk {chunk} came back with {_show_ids(got)}; expected {_ids(want.start, want.stop)}"
            " (the executor returned rows of other runs); the chunk is not saved: rerun to "
            "recompute it")


def _kinds_problem(cols: Mapping[str, np.ndarray], spec: SweepSpec) -> str | None:
    """What is wrong with the columns of a chunk's table, or None."""
    params = spec.parameter_names
    need = ["run_id", "sample", *params, "error", "error_type", "elapsed_s"]
    missing = [n for n in need if n not in cols]
    if missing:
        return f"it lacks the column{'s' if len(missing) > 1 else ''} {', '.join(missing)}"
    lengths = {len(c) for c in cols.values()}
    if len(lengths) > 1:
        return f"its columns have different lengths {sorted(lengths)}"
    text = {"error", "error_type", *(n for n in spec.text_columns if n in params)}
    for n, c in cols.items():
        if n in _INT_COLUMNS:
            ok = c.dtype.kind in "iu" or len(c) == 0
        elif n in text:  # a text parameter read from CSV may parse as numbers
            ok = (c.dtype == object and all(isinstance(v, str) for v in c.tolist())) or (
                n in params and c.dtype.kind in "iuf")
        else:
            ok = c.dtype.kind in "biuf" or len(c) == 0  # b: delay_modulation
        if not ok:
            kind = "integers" if n in _INT_COLUMNS else "text" if n in text else "numbers"
            return f"its column {n!r} does not hold {kind} (dtype {c.dtype})"
    return None


def _brief(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:200]}{'…' if len(text) > 200 else ''}"


def load_chunk(path: Path, spec: SweepSpec, chunk: int
               ) -> tuple[dict[str, np.ndarray] | None, str]:
    """The columns of chunk ``chunk``'s table at ``path`` and ``""``, or None and why not.

    The table must be readable, carry a record naming ``spec``'s hash and this chunk, hold
    exactly the chunk's run ids in order (and their sample numbers), and have the columns
    of a chunk with the expected kinds.
    """
    want = spec.chunk_runs(chunk)
    try:
        meta = read_meta(path)
    except Exception as exc:  # noqa: BLE001 - any reader error: the file cannot be used
        return None, f"it cannot be read ({_brief(exc)})"
    if meta is None:
        return None, ("it carries no coopreach record (written by an older coopreach, or "
                      "not by a sweep)")
    if meta.get("format") != META_FORMAT or meta.get("kind") != "chunk":
        return None, (f"its record is not a chunk's of format {META_FORMAT} "
                      f"(kind {meta.get('kind')!r}, format {meta.get('format')!r})")
    if meta.get("spec_sha256") != spec.sha256:
        return None, (f"it belongs to another sweep (spec hash "
                      f"{str(meta.get('spec_sha256'))[:12]}, this sweep's is "
                      f"{spec.sha256[:12]})")
    ids = meta.get("run_ids")
    if meta.get("chunk") != chunk or ids != [want.start, want.stop]:
        theirs = (_ids(*ids) if isinstance(ids, list) and len(ids) == 2
                  and all(isinstance(i, int) for i in ids) else f"run ids {ids!r}")
        return None, (f"it is chunk {meta.get('chunk')!r} ({theirs}), not chunk {chunk} "
                      f"({_ids(want.start, want.stop)})")
    try:
        cols, _ = _read(Path(path))
    except Exception as exc:  # noqa: BLE001 - any reader error: the file cannot be used
        return None, f"it cannot be read ({_brief(exc)})"
    problem = _kinds_problem(cols, spec)
    if problem:
        return None, problem
    got = cols["run_id"].tolist()
    if got != list(want):
        return None, (f"its run_id column holds {_show_ids(got)}, not "
                      f"{_ids(want.start, want.stop)}")
    if cols["sample"].tolist() != [r % spec.samples for r in want]:
        return None, "its sample column does not match its run ids"
    return cols, ""


def check_chunk(path: Path, spec: SweepSpec, chunk: int) -> str:
    """Why the table at ``path`` is not a valid chunk ``chunk`` of ``spec``; ``""`` if it is."""
    return load_chunk(path, spec, chunk)[1]


def chunk_files(out: Path) -> list[tuple[int, Path]]:
    """``(chunk, path)`` of every file in ``out/chunks`` named like a chunk, sorted.

    One listing of the folder: no file is looked up per chunk, so a sweep of 10^9 runs
    costs only as much as the files present.
    """
    folder = Path(out) / CHUNK_DIR
    try:
        entries = list(os.scandir(folder))
    except (FileNotFoundError, NotADirectoryError):
        return []
    except OSError as exc:
        raise SweepError(f"cannot list {str(folder)!r} ({exc.strerror}); pass --out with a "
                         "folder you can read and write") from None
    found = []
    for e in entries:
        m = _CHUNK_NAME.fullmatch(e.name)
        if m and e.is_file():
            found.append((int(m.group(1)), Path(e.path)))
    return sorted(found, key=lambda cp: (cp[0], cp[1].suffix != ".parquet"))


def finished_chunks(out: Path, spec: SweepSpec) -> dict[int, Path]:
    """Chunks of ``spec`` whose table exists in ``out`` (either format), not yet checked."""
    done: dict[int, Path] = {}
    for c, p in chunk_files(out):
        if 0 <= c < spec.n_chunks and p.name == chunk_path(out, c, p.suffix).name:
            done.setdefault(c, p)
    return done


def _reject(path: Path, why: str, log_fn: Any) -> None:
    target = path.with_name(path.name + REJECTED_SUFFIX)
    n = 1
    while target.exists():
        n += 1
        target = path.with_name(f"{path.name}{REJECTED_SUFFIX}{n}")
    try:
        os.replace(path, target)
        kept = f"the file is kept as {target.name}"
    except OSError as exc:
        raise SweepError(f"{why}, and it cannot be moved aside ({exc.strerror}); move "
                         f"{str(path)!r} away and rerun") from None
    log_fn(f"{why}; {kept}")


def verified_chunks(out: Path, spec: SweepSpec, log_fn: Any = None) -> dict[int, Path]:
    """Chunks of ``spec`` in ``out`` whose table passes :func:`check_chunk`.

    Every other file named like a chunk (unreadable, another sweep's, another chunk's, a
    chunk number past this sweep's last) is renamed ``NAME.rejected`` and reported through
    ``log_fn`` (default: a warning of the ``coopreach.sweep`` logger), so that it is
    recomputed and never read again.
    """
    log_fn = log_fn or log.warning
    good: dict[int, Path] = {}
    for c, p in chunk_files(out):
        where = f"{CHUNK_DIR}/{p.name}"
        if c >= spec.n_chunks:
            _reject(p, f"{where} is not used: this sweep has chunks 0..{spec.n_chunks - 1}",
                    log_fn)
            continue
        if p.name != chunk_path(out, c, p.suffix).name:
            _reject(p, f"{where} is not used: chunk {c} is named "
                       f"{chunk_path(out, c, p.suffix).name}", log_fn)
            continue
        if c in good:
            continue  # the same chunk in the other format, already verified
        why = check_chunk(p, spec, c)
        if why:
            _reject(p, f"chunk {c} ({where}) is recomputed: {why}", log_fn)
        else:
            good[c] = p
    return good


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


def check_run_ids(ids: np.ndarray, spec: SweepSpec, complete: bool, where: str) -> None:
    """Raise :class:`SweepError` unless every run id in ``ids`` (sorted) appears once.

    With ``complete``, every run id of ``spec`` must be there.
    """
    ids = np.asarray(ids)
    if len(ids) > 1:
        dup = np.unique(ids[1:][ids[1:] == ids[:-1]])
        if len(dup):
            raise SweepError(f"{where} holds run ids more than once ({_show_ids(dup.tolist())});"
                             " rerun `coopreach sweep` on its sweep.toml to recompute the "
                             "chunks involved")
    if complete and not np.array_equal(ids, np.arange(spec.n_runs)):
        missing = np.setdiff1d(np.arange(spec.n_runs), ids)
        extra = np.setdiff1d(ids, np.arange(spec.n_runs))
        what = []
        if len(missing):
            what.append(f"missing {_show_ids(missing[:6].tolist())}"
                        f"{', ...' if len(missing) > 6 else ''}")
        if len(extra):
            what.append(f"{_show_ids(extra[:6].tolist())} not in the sweep")
        raise SweepError(f"{where} has {len(ids)} rows for the sweep's {spec.n_runs} runs "
                         f"({'; '.join(what)}); rerun `coopreach sweep` on its sweep.toml to "
                         "recompute the missing chunks")


def merge_chunks(out: Path, spec: SweepSpec, complete: bool = False,
                 known: Mapping[int, tuple[str, dict[str, np.ndarray]]] | None = None
                 ) -> dict[str, np.ndarray]:
    """Every finished chunk's rows, sorted by run id; each chunk checked as it is read.

    ``known`` maps a chunk to ``(sha256, columns)`` of the table this process wrote
    (:func:`write_table`'s ``into``): a chunk file whose bytes still have that SHA-256 holds
    those columns, so it is not read again (they pass the same checks); any other chunk
    file is read and checked by :func:`load_chunk`.

    Raises
    ------
    SweepError
        A chunk fails :func:`check_chunk`, a run id appears twice, or (with ``complete``)
        a run id of ``spec`` is missing.
    """
    parts = []
    known = known or {}
    for c, p in sorted(finished_chunks(out, spec).items()):
        cols = _known_columns(p, spec, c, known.get(c))
        if cols is None:
            cols, why = load_chunk(p, spec, c)
        if cols is None:
            raise SweepError(f"chunk {c} ({CHUNK_DIR}/{p.name} in {str(out)!r}) cannot be used: "
                             f"{why}; rerun "
                             f"`coopreach sweep {Path(out) / 'sweep.toml'}` to recompute it")
        parts.append(cols)
    merged = _concat(parts)
    check_run_ids(merged.get("run_id", np.array([], dtype=int)), spec, complete,
                  f"the sweep in {str(out)!r}")
    return merged


def _known_columns(path: Path, spec: SweepSpec, chunk: int,
                   entry: tuple[str, dict[str, np.ndarray]] | None
                   ) -> dict[str, np.ndarray] | None:
    """The columns of ``entry`` if ``path`` still holds its bytes and they pass the checks."""
    if entry is None:
        return None
    digest, cols = entry
    try:
        if file_sha256(path) != digest:
            return None
    except OSError:
        return None
    want = spec.chunk_runs(chunk)
    if (_kinds_problem(cols, spec) is not None or cols["run_id"].tolist() != list(want)
            or cols["sample"].tolist() != [r % spec.samples for r in want]):
        return None  # load_chunk says why
    return cols
