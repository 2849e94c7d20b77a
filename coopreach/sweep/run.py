"""Running (or resuming) a whole sweep into a results folder: :func:`run_sweep`.

The folder is locked for the run (:func:`~coopreach.sweep.lock.folder_lock`). Chunks whose
table exists and passes its check (its bytes included: their SHA-256 is recorded in
``DIR/checksums/`` as each chunk is written, :mod:`~coopreach.sweep.checksums`) are not rerun;
any other chunk file is set aside and its chunk recomputed, with a warning saying why. Each
new chunk's table is written as it arrives (by :data:`WRITER_THREADS` threads, whose fsyncs
share the disk's flushes), so an interrupted sweep keeps every finished chunk, and the final
merge takes the chunks written here from memory; at most :data:`MAX_IN_FLIGHT` chunks are
submitted at a time, and no list of every
chunk is ever built, so a huge sweep starts at once. A sweep larger than ``max_runs``
(default :data:`DEFAULT_MAX_RUNS`) is refused before anything is enumerated or written. A
progress bar shows runs/s.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import errno
import logging
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from ..exceptions import CoopreachError, SweepError, WrongTypeError
from ..files.atomic import atomic_write, remove_stale_temps_in
from . import tables
from .checksums import CHECKSUM_DIR, check_finished, checksum_problem, record_checksum
from .chunk import _one_line, run_chunk, run_chunks, warm
from .engines import _executor, _start_method, local_workers
from .lock import folder_lock
from .parameters import _TABLES
from .results import SweepResults
from .spec import SweepSpec, load_spec
from .tables import (
    CHUNK_DIR,
    _reject,
    check_rows,
    chunk_files,
    chunk_meta,
    chunk_path,
    merge_chunks,
    results_meta,
    verified_chunks,
    write_columns,
    write_table,
)

# ``tables.table_suffix()`` is looked up on its module at each call, so that replacing it
# there (the tests do, to write CSV without uninstalling pyarrow) reaches every caller.

DEFAULT_MAX_RUNS = 10_000_000
"""Largest sweep :func:`run_sweep` accepts unless told otherwise (``max_runs``,
``coopreach sweep --max-runs N``): 10^7 runs of a few ms each already take hours on a large
cluster and hold about 2 GB of rows in the final merge."""
MAX_IN_FLIGHT = 256
"""Chunks submitted to the executor and not yet finished, at most: enough to keep a cluster of
a hundred workers busy, few enough that a huge sweep costs no memory before it runs."""

TASKS_PER_THREAD = 4
"""On a Dask cluster chunks go out in tasks of several (:func:`~coopreach.sweep.chunk.run_chunks`):
each task takes the chunks left over ``TASKS_PER_THREAD`` x the cluster's threads (at least
one, at most :data:`MAX_CHUNKS_PER_TASK`), so early tasks are big (few round trips) and the
last ones single chunks (no worker idles long at the end)."""
MAX_CHUNKS_PER_TASK = 16

STOP_POLL_S = 0.2
"""While chunks run, a stop asked for by :func:`request_stop` is acted on within this [s]."""

log = logging.getLogger("coopreach.sweep")


class StopRequested(KeyboardInterrupt):
    """A stop signal (SIGTERM, SIGHUP, SIGINT) turned into an interrupt by :func:`request_stop`.

    A :class:`KeyboardInterrupt`, so a sweep stops on it as on Ctrl-C: every finished chunk
    is kept and the local pool's workers are ended.

    Attributes
    ----------
    signum : int
        The signal.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class _StopState:
    deferring = False
    signum: int | None = None


_STOP = _StopState()


def request_stop(signum: int) -> None:
    """Stop the sweep running in this process as on Ctrl-C; the body of a signal handler.

    While chunks run (threads and processes are about, and an exception raised at an
    arbitrary point could leave a lock of theirs held) the stop is noted and raised as
    :class:`StopRequested` at the next safe point, within :data:`STOP_POLL_S`; at any
    other time it is raised at once.
    """
    if not _STOP.deferring:
        raise StopRequested(signum)
    if _STOP.signum is None:
        _STOP.signum = signum


def _check_stop() -> None:
    if _STOP.signum is not None:
        signum, _STOP.signum = _STOP.signum, None
        raise StopRequested(signum)


@contextlib.contextmanager
def _deferring_stops() -> Iterator[None]:
    """While the block runs, :func:`request_stop` only takes note; act on it at the end."""
    old, _STOP.deferring, _STOP.signum = _STOP.deferring, True, None
    try:
        yield
    finally:
        _STOP.deferring = old
    _check_stop()  # a stop that came as the last chunk finished


def _progress(total: int, initial: int, desc: str,
              enabled: bool | None | Callable[[int, int, str], Any]) -> Any:
    if callable(enabled):  # the caller's own bar: update(n), write(text), close()
        return enabled(total, initial, desc)
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit="run", dynamic_ncols=True,
                smoothing=0.1)


def _check_size(spec: SweepSpec, max_runs: int | None) -> None:
    """Refuse a sweep of more than ``max_runs`` runs (from its shape alone: O(1))."""
    limit = DEFAULT_MAX_RUNS if max_runs is None else max_runs
    if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
        raise SweepError(f"max_runs must be an integer >= 1; received {max_runs!r}")
    if spec.n_runs > limit:
        shape = " x ".join(str(n) for n in spec.grid_shape) or "1"
        raise SweepError(
            f"the sweep has {spec.n_runs:,} runs (grid {shape} x {spec.samples} samples), above "
            f"the limit of {limit:,} runs; shrink the grid or the samples, or raise the limit "
            f"with `coopreach sweep --max-runs {spec.n_runs}` (run_sweep(..., "
            f"max_runs={spec.n_runs}))")


def _differs(old: SweepSpec, spec: SweepSpec) -> list[str]:
    """Tables of two descriptions that differ (their values, or the order of their keys)."""
    return [f"[{t}]" for t in _TABLES
            if old.data[t] != spec.data[t] or list(old.data[t]) != list(spec.data[t])]


def _check_folder(out: Path, spec: SweepSpec) -> None:
    """Refuse ``out`` before anything is written.

    A file, a path the system refuses (a name too long), a results table that is not a
    file, a folder with chunks but no description, or another sweep's folder.
    """
    try:
        os.lstat(out)
    except OSError as exc:  # exists() below raises on a name too long: say so first
        if exc.errno == errno.ENAMETOOLONG:
            raise SweepError(f"cannot use the results folder {str(out)[:60]!r} "
                             f"({exc.strerror}); pass --out with a shorter path") from None
    final = out / f"results{tables.table_suffix()}"
    if os.path.lexists(final) and not final.is_file():
        raise SweepError(f"{str(final)!r} is not a file; move it away or pick another --out")
    if out.exists() and not out.is_dir():
        raise SweepError(f"the results folder {str(out)!r} is a file; pass --out with a "
                         "folder (it is created if missing)")
    stored = out / "sweep.toml"
    if stored.exists() and not stored.is_file():
        raise SweepError(f"{str(stored)!r} is not a file; move it away or pick another --out")
    if stored.is_file():
        old = load_spec(stored)
        if old.sha256 != spec.sha256:
            raise SweepError(
                f"{str(out)!r} holds a different sweep (differs in "
                f"{', '.join(_differs(old, spec)) or 'its hash'}); resume it with "
                f"`coopreach sweep {stored}`, or pick another --out")
        return
    found = chunk_files(out)
    if found:
        raise SweepError(
            f"{str(out)!r} has {len(found)} chunk file{'s' if len(found) > 1 else ''} in "
            f"{CHUNK_DIR}/ but no sweep.toml, so nothing says which sweep they belong to; "
            f"put that sweep's sweep.toml back to resume it, or move {CHUNK_DIR}/ away, or "
            "pick another --out")


def _prepare(out: Path, spec: SweepSpec) -> None:
    """Under the lock: check ``out`` again, write its sweep.toml if new, make chunks/.

    The temporary files that killed sweeps left in chunks/ and checksums/ are removed here,
    once: the chunk writes of the run do not list those folders again.
    """
    _check_folder(out, spec)
    try:
        (out / CHUNK_DIR).mkdir(exist_ok=True)
        for folder in (out / CHUNK_DIR, out / CHECKSUM_DIR):  # left by killed sweeps
            remove_stale_temps_in(folder)
        stored = out / "sweep.toml"
        if not stored.is_file():
            text = spec.to_toml()
            atomic_write(stored, lambda fh: fh.write(text), mode="w")
    except OSError as exc:
        raise SweepError(f"cannot write to the results folder {str(out)!r} ({exc.strerror}); "
                         "pass --out with a folder you can write to") from None


def _make_folder(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SweepError(f"cannot create the results folder {str(out)!r} ({exc.strerror}); "
                         "pass --out with a folder you can write to") from None


def run_sweep(
    spec: SweepSpec | Mapping[str, Any] | str | os.PathLike[str],
    out: str | os.PathLike[str],
    executor: cf.Executor | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | None | Callable[[int, int, str], Any] = None,
    max_runs: int | None = None,
    on_start: Callable[[int], Any] | None = None,
) -> SweepResults:
    """Run (or resume) a sweep into the folder ``out``; return every row.

    Parameters
    ----------
    spec : SweepSpec, dict, or path to a .toml/.json file
        The description.
    out : path
        Results folder (see :mod:`coopreach.sweep`). Chunks already there that pass their
        check are not rerun; other chunk files are renamed ``*.rejected`` and recomputed,
        with a warning (logger ``coopreach.sweep``) saying which and why.
    executor : concurrent.futures.Executor, optional
        Where chunks run; left open. None: a Dask cluster if ``scheduler`` is given, else a
        local process pool.
    workers : int, optional
        Processes of the local pool; None: one per core.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``); its dashboard link is shown.
    progress : bool or callable, optional
        Show a progress bar over runs (runs/s); None: only on a terminal. A callable
        ``progress(total_runs, runs_done_before, description)`` makes the bar instead: an
        object with tqdm's ``update(n)`` (n runs more, after each chunk), ``write(text)``
        and ``close()`` (the command line's one line per chunk when not on a terminal).
    max_runs : int, optional
        Refuse a sweep of more runs than this; None: :data:`DEFAULT_MAX_RUNS` (10^7).
    on_start : callable, optional
        Called with the number of finished chunks found valid, once the folder is locked and
        checked, before any chunk runs.

    Raises
    ------
    SweepError
        Invalid description; more runs than ``max_runs``; ``out`` is a file, holds a
        different sweep, or has chunks but no sweep.toml; another process is running a
        sweep in ``out``; an executor returned another chunk's rows; the final merge does
        not find every run id exactly once.
    SchedulerUnreachable
        Nothing answered at ``scheduler``.
    KeyboardInterrupt
        Interrupted: every chunk finished so far is written; rerun to resume.
    WrongTypeError
        ``spec``, ``out``, ``executor``, ``scheduler`` or ``on_start`` has the wrong type.
    """
    _check_types(spec, out, executor, scheduler, on_start)
    spec = SweepSpec.coerce(spec)
    _check_size(spec, max_runs)
    out = Path(out)
    _check_folder(out, spec)
    _make_folder(out)
    with folder_lock(out):
        return _run_locked(spec, out, executor, workers, scheduler, progress, on_start)


def _check_types(spec: Any, out: Any, executor: Any, scheduler: Any, on_start: Any) -> None:
    """Refuse arguments of :func:`run_sweep` of the wrong type, before anything is read."""
    def got(value: Any) -> str:
        return f"{repr(value)[:60]} ({type(value).__name__})"

    if not isinstance(spec, (SweepSpec, Mapping, str, os.PathLike)):
        raise WrongTypeError(f"run_sweep's spec is a SweepSpec, a dict or the path of a .toml or "
                             f".json file; received {got(spec)}")
    if not isinstance(out, (str, os.PathLike)):
        raise WrongTypeError(f"run_sweep's out is the path of the results folder (str or "
                             f"pathlib.Path); received {got(out)}")
    if executor is not None and not isinstance(executor, cf.Executor):
        raise WrongTypeError(f"executor must be a concurrent.futures.Executor or None; "
                             f"received {got(executor)}")
    if scheduler is not None and not isinstance(scheduler, str):
        raise WrongTypeError(f"scheduler must be an address such as 'tcp://host:8786' or None; "
                             f"received {got(scheduler)}")
    if on_start is not None and not callable(on_start):
        raise WrongTypeError(f"on_start must be a function or None; received {got(on_start)}")


def _run_locked(spec: SweepSpec, out: Path, executor: cf.Executor | None, workers: int | None,
                scheduler: str | None, progress: bool | None | Callable[[int, int, str], Any],
                on_start: Callable[[int], Any] | None) -> SweepResults:
    _prepare(out, spec)
    done = _checksummed(out, verified_chunks(out, spec))
    if on_start is not None:
        on_start(len(done))
    n_todo = spec.n_chunks - len(done)
    initial = sum(len(spec.chunk_runs(c)) for c in done)
    todo = (c for c in range(spec.n_chunks) if c not in done)
    bars: list[Any] = []

    def make_bar(note: str) -> Any:  # after submitting: a forked pool has no tqdm thread
        bar = _progress(spec.n_runs, initial, f"sweep {spec.scenario}", progress)
        if bar is not None:
            bars.append(bar)
            if note:
                bar.write(note)
        return bar

    t0 = time.perf_counter()
    known: dict[int, tuple[str, Any]] = {}  # the chunks written here: not read back
    if n_todo and executor is None and scheduler is None and _start_method() == "fork":
        warm(spec)  # the forked workers inherit what the first run fills
    try:
        if n_todo:
            with _deferring_stops(), \
                    _executor(executor, workers, scheduler, n_todo) as (ex, note, threads):
                # the local pool is stopped as a whole; another executor's futures are
                # cancelled one by one
                local = executor is None and scheduler is None
                _execute(spec, out, ex, todo, lambda: make_bar(note),
                         cancel=not local, group=(n_todo, threads) if threads else None,
                         known=known,
                         split=(n_todo, local_workers(workers, n_todo)) if local else None)
    finally:
        for bar in bars:
            bar.close()
    elapsed = time.perf_counter() - t0
    # every run id exactly once, or SweepError
    cols = merge_chunks(out, spec, complete=True, known=known)
    check_finished(out, spec)  # and every chunk's bytes as they were written
    final = out / f"results{tables.table_suffix()}"
    write_columns(final, cols, results_meta(spec))
    new = spec.n_runs - initial
    res = SweepResults(cols, spec, complete=True, path=final)
    res.timing = {"new_runs": float(new), "elapsed_s": elapsed,
                  "runs_per_s": new / elapsed if new and elapsed > 0 else math.nan}
    return res


def _checksummed(out: Path, done: dict[int, Path]) -> dict[int, Path]:
    """The chunks of ``done`` whose bytes match their recorded SHA-256; the others set aside.

    Each chunk that fails (:func:`~coopreach.sweep.checksums.checksum_problem`) is renamed
    ``NAME.rejected`` with a warning saying why, and recomputed.
    """
    good = {}
    for c, p in done.items():
        why = checksum_problem(p)
        if why:
            _reject(p, f"chunk {c} ({CHUNK_DIR}/{p.name}) is recomputed: {why}", log.warning)
        else:
            good[c] = p
    return good


def _execute(spec: SweepSpec, out: Path, ex: cf.Executor, todo: Iterator[int],
             make_bar: Callable[[], Any], cancel: bool = True,
             group: tuple[int, int] | None = None,
             known: dict[int, tuple[str, Any]] | None = None,
             split: tuple[int, int] | None = None) -> None:
    """Submit the chunks of ``todo``, at most MAX_IN_FLIGHT at a time; write each as it arrives.

    ``group`` = (chunks to do, cluster threads) sends several chunks per task (Dask);
    otherwise each task is one :func:`run_chunk`. ``split`` = (chunks to do, workers) for
    the local pool, or ``group`` for Dask: the last ``chunks % workers`` chunks are each run
    as ``workers`` tasks of a part of their runs (:func:`_split_runs`), so that no worker
    idles while another runs the last chunk alone; a split chunk is written once all its
    parts are in. The rows of a chunk are checked here as
    they arrive, and its table and checksum written by one of :data:`WRITER_THREADS`
    threads (:func:`_write_chunk`); the progress bar counts a chunk once both are written.
    ``known`` receives, per chunk written, the SHA-256 and columns of its table
    (:func:`~coopreach.sweep.tables.merge_chunks` then need not read it again). On any
    error every write under way is finished before this returns or raises.
    """
    data = spec.to_dict()
    suffix = tables.table_suffix()
    pending: dict[cf.Future, list[int]] = {}
    writes: dict[cf.Future, int] = {}
    writer: list[cf.ThreadPoolExecutor] = []  # made at the first chunk (after the pool forks)
    written = 0
    bar = None
    left = group[0] if group else 0
    known = {} if known is None else known
    submitted = 0
    pieces: dict[int, list[Any]] = {}  # a split chunk's rows, part by part (None: not in)
    part_of: dict[cf.Future, int] = {}  # the part of its chunk each split task runs

    def save_rows(rows: Any, chunk: int) -> None:
        check_rows(rows, spec, chunk)
        if not writer:
            writer.append(cf.ThreadPoolExecutor(WRITER_THREADS,
                                                thread_name_prefix="coopreach-chunk-writer"))
        writes[writer[0].submit(_write_chunk, out, spec, chunk, suffix, rows, known)] = chunk

    def saved(fut: cf.Future) -> None:
        nonlocal written
        chunk = writes.pop(fut)
        fut.result()  # the write's error, if it failed
        written += 1
        if bar is not None:
            bar.update(len(spec.chunk_runs(chunk)))

    def drain() -> list[BaseException]:
        """Wait for every write under way; count those that succeeded, return the errors."""
        errors = []
        for fut in sorted(writes, key=writes.__getitem__):
            try:
                fut.exception()  # waits
                saved(fut)
            except Exception as exc:  # noqa: BLE001 - reported by the caller
                errors.append(exc)
        return errors

    def save(fut: cf.Future, chunks: list[int]) -> None:
        if fut in part_of:
            parts = pieces[chunks[0]]
            got = fut.result()
            if group is not None:  # run_chunks of one part: a list of one row list
                if not isinstance(got, list) or len(got) != 1:
                    raise SweepError(f"a task of a part of chunk {chunks[0]} came back with "
                                     f"{type(got).__name__} rather than one row list")
                got = got[0]
            parts[part_of.pop(fut)] = got
            if all(p is not None for p in parts):
                save_rows([row for p in parts for row in p], chunks[0])
            return
        if group is None:
            save_rows(fut.result(), chunks[0])
            return
        got = fut.result()
        if not isinstance(got, list) or len(got) != len(chunks):
            raise SweepError(f"a task of chunks {chunks} came back with "
                             f"{type(got).__name__} rather than one row list per chunk")
        for rows, chunk in zip(got, chunks, strict=True):
            save_rows(rows, chunk)

    # (chunks to do, workers or cluster threads): the chunks after the first `whole` (a
    # multiple of the workers) run as one part per worker (_split_runs)
    plan = split if group is None else group
    whole = plan[0] - plan[0] % plan[1] if plan else None

    def submit_parts(c: int) -> None:
        parts = _split_runs(list(spec.chunk_runs(c)), plan[1])  # type: ignore[index]
        pieces[c] = [None] * len(parts)
        for i, part in enumerate(parts):
            fut = (ex.submit(run_chunk, data, part) if group is None
                   else ex.submit(run_chunks, data, [part]))
            pending[fut], part_of[fut] = [c], i

    def fill() -> None:
        nonlocal left, submitted
        while sum(len(c) for c in pending.values()) < MAX_IN_FLIGHT:
            if whole is not None and submitted >= whole:
                c = next(todo, None)
                if c is None:
                    return
                submitted, left = submitted + 1, left - 1
                submit_parts(c)
                continue
            if group is None:
                c = next(todo, None)
                if c is None:
                    return
                submitted += 1
                pending[ex.submit(run_chunk, data, list(spec.chunk_runs(c)))] = [c]
                continue
            size = min(MAX_CHUNKS_PER_TASK, max(1, -(-left // (TASKS_PER_THREAD * group[1]))))
            if whole is not None:
                size = min(size, whole - submitted)
            chunks = [c for _, c in zip(range(size), todo, strict=False)]
            if not chunks:
                return
            submitted, left = submitted + len(chunks), left - len(chunks)
            pending[ex.submit(run_chunks, data,
                              [list(spec.chunk_runs(c)) for c in chunks])] = chunks

    try:
        fill()
        bar = make_bar()
        while pending or writes:
            finished, _ = cf.wait([*pending, *writes], timeout=STOP_POLL_S,
                                  return_when=cf.FIRST_COMPLETED)
            for fut in sorted((f for f in finished if f in pending),
                              key=lambda f: pending[f][0]):
                save(fut, pending.pop(fut))
            for fut in sorted((f for f in finished if f in writes), key=writes.__getitem__):
                saved(fut)
            _check_stop()
            fill()
    except BaseException as exc:
        if cancel:
            for fut in pending:
                fut.cancel()
        for fut, chunks in pending.items():  # keep every chunk that did finish
            if fut.done() and not fut.cancelled() and fut.exception() is None:
                try:
                    save(fut, chunks)
                except (CoopreachError, OSError) as later:
                    log.warning("chunk %s is not saved: %s",
                                ", ".join(str(c) for c in chunks), later)
        for later in drain():
            log.warning("a chunk is not saved: %s", later)
        if isinstance(exc, (KeyboardInterrupt, CoopreachError)):
            raise
        what = _one_line(f"{type(exc).__name__}: {exc}", 300)
        raise SweepError(f"a chunk of the sweep failed ({what}); the "
                         f"{written} finished chunks are kept: rerun to resume") from exc
    finally:
        if writer:
            writer[0].shutdown(wait=True)


def _split_runs(runs: list[int], n: int) -> list[list[int]]:
    """``runs`` cut into at most ``n`` consecutive parts of nearly equal sizes, none empty."""
    n = max(1, min(n, len(runs)))
    cuts = [len(runs) * i // n for i in range(n + 1)]
    return [runs[a:b] for a, b in zip(cuts, cuts[1:], strict=False)]


WRITER_THREADS = 8
"""Threads that write chunk tables and their checksums at once. Each write waits on the
disk (every atomic write fsyncs its file and its folder: ~4 ms per fsync here), and
fsyncs waiting together share the disk's flushes (16 at once took 12 ms on this machine,
one after the other 68 ms), so that the parent keeps up with workers that send a chunk
every few milliseconds."""


def _write_chunk(out: Path, spec: SweepSpec, chunk: int, suffix: str, rows: Any,
                 known: dict[int, tuple[str, Any]]) -> Path:
    """Write chunk ``chunk``'s table, then its checksum (of the bytes written); its path.

    Adds ``(sha256, columns)`` of a Parquet table to ``known``.
    """
    into: dict[str, Any] = {}
    # the folders' stale temporaries were removed at the start (_prepare), once
    path = write_table(chunk_path(out, chunk, suffix), rows, chunk_meta(spec, chunk),
                       into=into, remove_stale=False)
    record_checksum(path, into.get("sha256"), remove_stale=False)  # after the table
    if "sha256" in into:
        known[chunk] = (into["sha256"], into["columns"])
    return path
