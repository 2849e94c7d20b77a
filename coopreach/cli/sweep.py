"""The ``coopreach sweep`` and ``coopreach sweep-plot`` commands (see :mod:`coopreach.sweep`).

``coopreach sweep SPEC_FILE [--out DIR] [--scheduler ADDRESS] [--workers N] [--max-runs N]``
runs or resumes a sweep (SIGTERM and SIGHUP stop it as Ctrl-C does: finished chunks are kept,
the workers end, the exit status is 128 + the signal number);
``coopreach sweep-plot DIR --metric NAME --x PARAM --y PARAM`` draws a heat map of one metric
over two swept parameters into ``DIR``; without ``--y``, ``--metric NAME --x PARAM [--hue
PARAM]`` draws the metric against one parameter, a line per value of the ``--hue`` one.
:func:`add_commands` is called by :func:`coopreach.cli.build_parser`.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import signal
import sys
import threading
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from .argtypes import positive_int


def add_commands(sub: Any) -> None:
    """Add the ``sweep`` and ``sweep-plot`` subcommands to ``sub`` (argparse subparsers)."""
    run = sub.add_parser("sweep", help="run or resume a parameter sweep (grid or Monte Carlo)",
                         description="Run the sweep described in SPEC_FILE (.toml or .json). "
                                     "Rerunning it resumes: finished chunks are kept.")
    run.add_argument("spec", type=Path, metavar="SPEC_FILE", help="sweep description")
    run.add_argument("--out", type=Path, default=None, metavar="DIR",
                     help="results folder (default: results/SPEC_STEM, or the folder of "
                          "SPEC_FILE if it is a results folder's sweep.toml)")
    run.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="Dask scheduler address, e.g. tcp://127.0.0.1:8786 (default: a "
                          "local process pool)")
    run.add_argument("--workers", type=positive_int, default=None, metavar="N",
                     help="processes of the local pool (default: one per core)")
    run.add_argument("--max-runs", type=positive_int, default=None, metavar="N",
                     help="refuse a sweep of more than N runs (default: 10000000)")
    bar = run.add_mutually_exclusive_group()
    bar.add_argument("--progress", dest="progress", action="store_true", default=None,
                     help="always show the progress bar (default: only on a terminal)")
    bar.add_argument("--no-progress", dest="progress", action="store_false")
    bar.add_argument("--quiet", dest="progress", action="store_false",
                     help="no progress at all (as --no-progress); by default a line per chunk "
                          "with the time elapsed and left when the output is not a terminal")
    run.set_defaults(handler=cmd_sweep)

    plot = sub.add_parser("sweep-plot", help="heat map of one metric over two swept parameters, "
                                             "or (without --y) the metric against one")
    plot.add_argument("out", type=Path, metavar="DIR", help="results folder of a sweep")
    plot.add_argument("--metric", required=True, metavar="NAME",
                      help="metric column, e.g. sync_error_integral_rad_s")
    plot.add_argument("--x", required=True, metavar="PARAM", help="parameter on the x axis")
    plot.add_argument("--y", default=None, metavar="PARAM",
                      help="parameter on the y axis of a heat map; without it, a line plot of "
                           "the metric against --x")
    plot.add_argument("--hue", default=None, metavar="PARAM",
                      help="line plot: one line per value of this parameter, e.g. coupling")
    plot.add_argument("--where", action="append", default=None, metavar="PARAM=VALUE",
                      help="keep only these runs (repeatable), e.g. coupling=velocity")
    plot.add_argument("--baseline", action="append", default=None, metavar="PARAM=VALUE",
                      help="plot the change [%%] against these runs, e.g. coupling=none")
    plot.add_argument("--reduce", default="mean", choices=("mean", "median", "min", "max"),
                      help="how runs sharing a cell combine (default: mean)")
    plot.add_argument("--png", type=Path, default=None, metavar="FILE",
                      help="output file (default: DIR/heatmap-METRIC-X-Y.png, or "
                           "DIR/lines-METRIC-X[-HUE].png)")
    plot.set_defaults(handler=cmd_sweep_plot)


def _default_out(spec_path: Path) -> Path:
    if spec_path.name == "sweep.toml" and (spec_path.parent / "chunks").is_dir():
        return spec_path.parent
    return Path("results") / spec_path.stem


def _stop_signals() -> list[signal.Signals]:
    return [s for s in (signal.SIGTERM, getattr(signal, "SIGHUP", None), signal.SIGINT)
            if s is not None]


def _on_stop_signal(signum: int, frame: Any) -> None:
    from ..sweep.run import request_stop

    for s in _stop_signals():  # a second one must not break the clean-up
        signal.signal(s, signal.SIG_IGN)
    request_stop(signum)


@contextlib.contextmanager
def _stop_signals_interrupt() -> Iterator[None]:
    """While the sweep runs: SIGTERM, SIGHUP and SIGINT stop it at a safe point.

    Each raises :class:`~coopreach.sweep.run.StopRequested` (a KeyboardInterrupt) through
    :func:`~coopreach.sweep.run.request_stop`; installed from the main thread only.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, _on_stop_signal) for s in _stop_signals()}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


@contextlib.contextmanager
def _warnings_to_stderr() -> Iterator[None]:
    """Show the sweep's warnings (rejected chunks) on stderr, one line each."""
    logger = logging.getLogger("coopreach.sweep")
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("coopreach sweep: %(message)s"))
    handler.setLevel(logging.WARNING)
    logger.addHandler(handler)
    propagate, logger.propagate = logger.propagate, False
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate


def _sweep_progress(flag: bool | None) -> Any:
    """``--progress``/``--no-progress``/``--quiet`` as given; unset: lines when not a terminal.

    A terminal gets tqdm's bar (``None``: the sweep's own choice); redirected stderr gets a
    :class:`~coopreach.cli.progress.LineProgress`, one line per finished chunk.
    """
    from .progress import LineProgress

    if flag is not None or sys.stderr.isatty():
        return flag

    def lines(total: int, initial: int, desc: str) -> LineProgress:
        bar = LineProgress(desc, total=total, unit="runs")
        bar.resume_from(initial)
        return bar

    return lines


FAILURE_MESSAGE_CHARS = 400
"""A failure's message is cut to this many characters on the summary line (the whole message
is in the results' ``error`` column)."""


def _one_line(text: str) -> str:
    line = " ".join(text.split())
    return line if len(line) <= FAILURE_MESSAGE_CHARS else line[:FAILURE_MESSAGE_CHARS - 1] + "…"


def cmd_sweep(args: argparse.Namespace) -> int:
    """Run or resume a sweep; print where its rows went."""
    from ..exceptions import CoopreachError, UsageError
    from ..sweep import connect, dask_summary, finished_chunks, load_spec, run_sweep
    from ..sweep.run import StopRequested

    if args.scheduler is not None and args.workers is not None:
        raise UsageError("--workers sizes the local pool; a Dask cluster has its own workers "
                         "(leave out --workers or --scheduler)")
    spec = load_spec(args.spec)
    out = args.out or _default_out(args.spec)

    def started(done: int) -> None:
        print(f"sweep {spec.summary()}" + (f"; {done} chunks already done" if done else ""),
              flush=True)

    client = executor = None
    try:
        with _stop_signals_interrupt(), _warnings_to_stderr():
            if args.scheduler is not None:
                client = connect(args.scheduler)
                print(dask_summary(client))
                executor = client.get_executor(pure=False)
            res = run_sweep(spec, out, executor=executor, workers=args.workers,
                            progress=_sweep_progress(args.progress), max_runs=args.max_runs,
                            on_start=started)
    except CoopreachError:  # SchedulerUnreachable is a ConnectionError, an OSError too
        raise
    except OSError as exc:  # what the folder checks could not foresee (a disk full, ...)
        raise UsageError(f"cannot write the sweep's results into {str(out)[:60]!r} "
                         f"({exc.strerror or exc}: {str(exc.filename)[:80]}); pass --out with a "
                         "folder you can write to") from None
    except KeyboardInterrupt as exc:
        n = len(finished_chunks(out, spec))
        by = exc.signum if isinstance(exc, StopRequested) else signal.SIGINT
        what = "interrupted" if by == signal.SIGINT else f"stopped by {signal.Signals(by).name}"
        print(f"{what}: {n} of {spec.n_chunks} chunks are saved in {out}/chunks; rerun "
              f"`coopreach sweep {out / 'sweep.toml'}` to resume", file=sys.stderr)
        if by != signal.SIGINT:
            return 128 + by
        raise
    finally:
        if client is not None:
            client.close()
    failed = Counter(str(e) for e, bad in zip(res["error_type"], res.failed, strict=True)
                     if bad)
    first: dict[str, str] = {}  # the first message of each kind of failure, by run id
    for kind, message, bad in zip(res["error_type"], res["error"], res.failed, strict=True):
        if bad:
            first.setdefault(str(kind), str(message))
    rate = res.timing.get("runs_per_s", float("nan"))
    new = int(res.timing.get("new_runs", 0))
    print(f"{len(res)} runs ({new} new"
          + (f", {rate:.2f} runs/s" if new else "") + ")"
          + (f"; {sum(failed.values())} failed: "
             + ", ".join(f"{k} x{v}" for k, v in failed.items()) if failed else "; none failed"))
    for kind, message in first.items():
        message = message.removeprefix(f"{kind}: ")  # the error column repeats the kind
        print(f"  {kind} (first of {failed[kind]}): {_one_line(message)}")
    print(f"wrote {res.path}")
    return 0


def cmd_sweep_plot(args: argparse.Namespace) -> int:
    """Draw a heat map (or, without ``--y``, a line plot) of a finished or partial sweep."""
    from ..exceptions import CoopreachError, SweepError, UsageError
    from ..sweep import load_results, save_heatmap, save_lineplot

    if args.y is not None and args.hue is not None:
        raise UsageError("--hue draws lines against --x; --y draws a heat map: give one of "
                         "them")
    if args.y is None and args.baseline:
        raise UsageError("--baseline compares heat-map cells; give --y, or filter the line "
                         "plot with --where")

    try:
        found = args.out.is_dir()
    except OSError as exc:  # a name too long
        raise UsageError(f"cannot read the folder {str(args.out)[:60]!r} ({exc.strerror}); "
                         "pass the --out DIR of a sweep") from None
    if not found:
        raise UsageError(f"no folder {str(args.out)!r}; pass the --out DIR of a sweep")
    try:  # before reading the results: refused in a moment, not after the table is read
        if args.png is not None and (args.png.is_dir() or args.png.name in ("", ".", "..")):
            raise UsageError(f"--png {str(args.png)!r} is a folder; pass the path of a .png "
                             f"file, e.g. {str(args.png / 'heatmap.png')!r}")
    except OSError as exc:  # a name too long
        raise UsageError(f"cannot write the heat map {str(args.png)[:60]!r} ({exc.strerror}); "
                         "pass --png with a file in a folder you can write to") from None
    try:
        res = load_results(args.out)
    except SweepError as exc:
        raise UsageError(str(exc)) from None
    if not res.complete:
        print(f"note: the sweep is incomplete ({len(res)} of {res.spec.n_runs} runs); "
              "plotting the finished ones", file=sys.stderr)
    try:
        if args.y is None:
            path = save_lineplot(args.out, args.metric, args.x, args.hue, where=args.where,
                                 reduce=args.reduce, path=args.png)
        else:
            path = save_heatmap(args.out, args.metric, args.x, args.y, where=args.where,
                                baseline=args.baseline, reduce=args.reduce, path=args.png)
    except CoopreachError:
        raise
    except OSError as exc:
        raise UsageError(f"cannot write the plot {str(args.png or args.out)[:60]!r} "
                         f"({exc.strerror}); pass --png with a file in a folder you can write "
                         "to") from None
    print(f"wrote {path}")
    return 0
