"""Progress of the long commands when their output is not a terminal: one line per step.

On a terminal ``run`` and ``sweep`` draw a tqdm bar (``reproduce`` names each run); when
stderr is redirected (a log file, CI, ``nohup``) a bar would be one unreadable line, so
:class:`LineProgress` prints a line per step instead, with the time elapsed and an estimate
of the time left (from the mean time per unit of work so far). ``--quiet`` silences both.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO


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
