"""argparse types of the command line: positive numbers with one-line messages."""

from __future__ import annotations

import argparse


def _finite_positive(text: str, unreadable: str, bad: str) -> float:
    """``text`` as a finite float > 0, or an ArgumentTypeError with the given messages."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{unreadable}, got {_shown(text)}") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"{bad}, got {_shown(text)}")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite number of seconds > 0."""
    what = "expected a number of seconds > 0"
    return _finite_positive(text, what, what)


MAX_INT = 2**63 - 1
"""Largest integer option (--workers, --max-runs, --max-frames): a signed 64-bit integer.

Beyond it a count only overflows where it meets a float or the engine's int."""


def _shown(text: str) -> str:
    return repr(text) if len(text) <= 40 else repr(text[:20] + "…" + text[-19:])


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1 and <= :data:`MAX_INT`."""
    what = "expected an integer >= 1 and <= 2**63 - 1"
    try:
        value = int(text)
    except ValueError:  # also an integer of over 4 300 digits
        raise argparse.ArgumentTypeError(f"{what}, got {_shown(text)}") from None
    if not 1 <= value <= MAX_INT:
        raise argparse.ArgumentTypeError(f"{what}, got {_shown(text)}")
    return value


def positive_factor(text: str) -> float:
    """argparse type: a finite number > 0 (a speed factor)."""
    return _finite_positive(text, "expected a number > 0", "expected a finite number > 0")
