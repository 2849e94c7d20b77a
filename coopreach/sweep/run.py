"""Running (or resuming) a whole sweep into a results folder: :func:`run_sweep`.

Chunks whose table exists are not rerun; each new chunk's table is written as it arrives,
so an interrupted sweep keeps every finished chunk. A progress bar shows runs/s.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import CoopreachError, SweepError
from ..trajectory import atomic_write
from . import tables
from .chunk import _one_line, run_chunk
from .engines import _executor
from .parameters import _TABLES
from .results import SweepResults
from .spec import SweepSpec, load_spec
from .tables import CHUNK_DIR, _py, chunk_path, finished_chunks, merge_chunks, write_table

# ``tables.table_suffix()`` is looked up on its module at each call, so that replacing it
# there (the tests do, to write CSV without uninstalling pyarrow) reaches every caller.


def _progress(total: int, initial: int, desc: str, enabled: bool | None) -> Any:
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit="run", dynamic_ncols=True,
                smoothing=0.1)


def _prepare(out: Path, spec: SweepSpec) -> None:
    try:
        (out / CHUNK_DIR).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SweepError(f"cannot create the results folder {str(out)!r} ({exc.strerror}); "
                         "pass --out with a folder you can write to") from None
    stored = out / "sweep.toml"
    if stored.is_file():
        old = load_spec(stored)
        if old.data != spec.data:
            diff = [f"[{t}]" for t in _TABLES if old.data[t] != spec.data[t]]
            raise SweepError(
                f"{str(out)!r} holds a different sweep (differs in {', '.join(diff)}); "
                f"resume it with `coopreach sweep {stored}`, or pick another --out")
    else:
        text = spec.to_toml()
        atomic_write(stored, lambda fh: fh.write(text), mode="w")


def run_sweep(
    spec: SweepSpec | Mapping[str, Any] | str | os.PathLike[str],
    out: str | os.PathLike[str],
    executor: cf.Executor | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | None = None,
) -> SweepResults:
    """Run (or resume) a sweep into the folder ``out``; return every row.

    Parameters
    ----------
    spec : SweepSpec, dict, or path to a .toml/.json file
        The description.
    out : path
        Results folder (see :mod:`coopreach.sweep`). Chunks already there are not rerun.
    executor : concurrent.futures.Executor, optional
        Where chunks run; left open. None: a Dask cluster if ``scheduler`` is given, else a
        local process pool.
    workers : int, optional
        Processes of the local pool; None: one per core.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``); its dashboard link is shown.
    progress : bool, optional
        Show a progress bar over runs (runs/s); None: only on a terminal.

    Raises
    ------
    SweepError
        Invalid description, or ``out`` holds a different sweep.
    SchedulerUnreachable
        Nothing answered at ``scheduler``.
    KeyboardInterrupt
        Interrupted: every chunk finished so far is written; rerun to resume.
    """
    spec = SweepSpec.coerce(spec)
    out = Path(out)
    _prepare(out, spec)
    done = finished_chunks(out, spec)
    todo = [c for c in range(spec.n_chunks) if c not in done]
    initial = spec.n_runs - sum(len(spec.chunk_runs(c)) for c in todo)
    bars: list[Any] = []

    def make_bar(note: str) -> Any:  # after submitting: a forked pool has no tqdm thread
        bar = _progress(spec.n_runs, initial, f"sweep {spec.scenario}", progress)
        if bar is not None:
            bars.append(bar)
            if note:
                bar.write(note)
        return bar

    t0 = time.perf_counter()
    try:
        if todo:
            with _executor(executor, workers, scheduler, len(todo)) as (ex, note):
                _execute(spec, out, ex, todo, lambda: make_bar(note))
    finally:
        for bar in bars:
            bar.close()
    elapsed = time.perf_counter() - t0
    cols = merge_chunks(out, spec)
    final = out / f"results{tables.table_suffix()}"
    if len(cols.get("run_id", ())) == spec.n_runs:
        write_table(final, _rows(cols))
    new = spec.n_runs - initial
    res = SweepResults(cols, spec, complete=len(cols.get("run_id", ())) == spec.n_runs,
                       path=final)
    res.timing = {"new_runs": float(new), "elapsed_s": elapsed,
                  "runs_per_s": new / elapsed if new and elapsed > 0 else math.nan}
    return res


def _rows(cols: Mapping[str, np.ndarray]) -> list[dict[str, Any]]:
    n = len(cols.get("run_id", ()))
    return [{k: _py(c[i]) for k, c in cols.items()} for i in range(n)]


def _execute(spec: SweepSpec, out: Path, ex: cf.Executor, todo: Sequence[int],
             make_bar: Callable[[], Any]) -> None:
    """Submit every chunk in ``todo``, write each chunk's table as it arrives."""
    data = spec.to_dict()
    suffix = tables.table_suffix()
    futures: dict[cf.Future, int] = {}
    written: set[int] = set()
    bar = None

    def save(fut: cf.Future, chunk: int) -> None:
        write_table(chunk_path(out, chunk, suffix), fut.result())
        written.add(chunk)
        if bar is not None:
            bar.update(len(spec.chunk_runs(chunk)))

    try:
        for c in todo:
            futures[ex.submit(run_chunk, data, list(spec.chunk_runs(c)))] = c
        bar = make_bar()
        for fut in cf.as_completed(futures):
            save(fut, futures[fut])
    except BaseException as exc:
        for fut in futures:
            fut.cancel()
        for fut, chunk in futures.items():  # keep every chunk that did finish
            if chunk not in written and fut.done() and not fut.cancelled() \
                    and fut.exception() is None:
                save(fut, chunk)
        if isinstance(exc, (KeyboardInterrupt, CoopreachError)):
            raise
        what = _one_line(f"{type(exc).__name__}: {exc}", 300)
        raise SweepError(f"a chunk of the sweep failed ({what}); the "
                         f"{len(written)} finished chunks are kept: rerun to resume") from exc
