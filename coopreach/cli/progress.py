"""Progress of the long commands when their output is not a terminal: one line per step.

On a terminal ``run`` and ``sweep`` draw a tqdm bar (``reproduce`` names each run); when
stderr is redirected (a log file, CI, ``nohup``) a bar would be one unreadable line, so
:class:`LineProgress` prints a line per step instead, with the time elapsed and an estimate
of the time left (from the mean time per unit of work so far). ``--quiet`` silences both.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from typing import Any, TextIO

RUN_PROGRESS_LINES = 10
"""Lines ``run`` prints over a run when its output is not a terminal (every 10 %)."""


def clock(seconds: float) -> str:
    """``H:MM:SS`` (or ``M:SS`` under an hour) of a duration in seconds."""
    s = max(int(round(seconds)), 0)
    h, m = divmod(s // 60, 60)
    return f"{h}:{m:02d}:{s % 60:02d}" if h else f"{m}:{s % 60:02d}"


class LineProgress:
    """Print ``PREFIX: [done/total UNIT] what, elapsed M:SS, about M:SS left`` per step.

    Parameters
    ----------
    prefix : str
        What is running (the command), at the start of each line.
    total : float, optional
        The work to do, in ``unit``; ``None`` when unknown (no estimate, no total shown).
    unit : str
        The unit of ``total`` and of :meth:`step`'s ``done`` (e.g. ``"runs"``, ``"s"``).
    stream : file, optional
        Where the lines go (default ``sys.stderr``), each flushed at once.
    """

    def __init__(self, prefix: str, total: float | None = None, unit: str = "steps",
                 stream: TextIO | None = None) -> None:
        self.prefix, self.total, self.unit = prefix, total, unit
        self.stream = stream
        self.start = time.monotonic()
        self.done = 0.0
        self.first = 0.0

    def _remaining(self) -> str:
        work = self.done - self.first
        if self.total is None or work <= 0:
            return ""
        left = max(self.total - self.done, 0.0)
        return f", about {clock((time.monotonic() - self.start) * left / work)} left"

    def line(self, what: str) -> str:
        """The line for the current state (without printing it)."""
        count = (f"[{self.done:.4g}/{self.total:.4g} {self.unit}] " if self.total is not None
                 else f"[{self.done:.4g} {self.unit}] ")
        return (f"{self.prefix}: {count}{what}"
                f", elapsed {clock(time.monotonic() - self.start)}{self._remaining()}")

    def step(self, what: str, done: float | None = None) -> None:
        """Record progress (``done`` units in all; default one more) and print its line."""
        self.done = self.done + 1 if done is None else float(done)
        print(self.line(what), file=self.stream or sys.stderr, flush=True)

    def resume_from(self, done: float) -> None:
        """Start from ``done`` units already finished (a resumed sweep): no estimate from them."""
        self.done = self.first = float(done)

    # the tqdm methods the sweep's loop calls ------------------------------------------------
    def update(self, n: float = 1) -> None:
        """Add ``n`` units and print the line (tqdm's ``update``)."""
        self.step("a chunk finished", self.done + n)

    def write(self, text: str) -> None:
        """Print a note line (tqdm's ``write``)."""
        print(f"{self.prefix}: {text}", file=self.stream or sys.stderr, flush=True)

    def close(self) -> None:
        """Nothing to clear (tqdm's ``close``)."""


def progress_mode(quiet: bool, stream: Any = None) -> str:
    """``"quiet"``, ``"bar"`` (a terminal) or ``"lines"`` (stderr redirected)."""
    if quiet:
        return "quiet"
    return "bar" if (stream or sys.stderr).isatty() else "lines"


def progress_bar(total: float, desc: str) -> Any:
    """A tqdm bar over simulated seconds on a terminal; ``None`` when not a terminal."""
    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=round(total, 3), desc=desc, unit="s(sim)", leave=False,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s "
                           "[{elapsed}<{remaining}]")


def simulated_time_progress(quiet: bool, t_final: float, desc: str
                            ) -> tuple[Callable[[float], None], Callable[[], None]]:
    """``(progress(t), close())`` of one run over ``t_final`` simulated seconds.

    As ``coopreach run`` reports a pair's run: on a terminal a tqdm bar
    (:func:`progress_bar`); when stderr is redirected a line per tenth of the run
    (:class:`LineProgress` ``run DESC``, unit ``s simulated``, :data:`RUN_PROGRESS_LINES`);
    with ``quiet`` nothing. ``close()`` clears the bar.
    """
    mode = progress_mode(quiet)
    bar = progress_bar(t_final, desc) if mode == "bar" else None
    lines = (LineProgress(f"run {desc}", total=t_final, unit="s simulated")
             if mode == "lines" else None)
    last, mark = [0.0], [t_final / RUN_PROGRESS_LINES]

    def progress(t: float) -> None:
        if bar is not None:
            bar.update(round(t - last[0], 3))
            last[0] = t
        if lines is not None and t >= mark[0] * (1 - 1e-9):
            lines.step(f"{100 * t / t_final:.0f} % simulated", done=round(t, 6))
            mark[0] = (math.floor(t / t_final * RUN_PROGRESS_LINES + 1e-9) + 1) * (
                t_final / RUN_PROGRESS_LINES)

    def close() -> None:
        if bar is not None:
            bar.close()

    return progress, close
