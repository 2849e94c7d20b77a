"""argparse types of the command line: positive numbers with one-line messages."""

from __future__ import annotations

import argparse


def _finite_positive(text: str, unreadable: str, bad: str) -> float:
    """``text`` as a finite float > 0, or an ArgumentTypeError with the given messages."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{unreadable}, got {text!r}") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"{bad}, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite number of seconds > 0."""
    what = "expected a number of seconds > 0"
    return _finite_positive(text, what, what)


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def positive_factor(text: str) -> float:
    """argparse type: a finite number > 0 (a speed factor)."""
    return _finite_positive(text, "expected a number > 0", "expected a finite number > 0")
