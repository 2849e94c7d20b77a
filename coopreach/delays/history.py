r"""The past of a run, for delayed terms: a buffer of accepted steps with interpolation.

A delayed coupling reads the other arm's state at t − T(t). The integrator records each
accepted step point (t_k, y_k, ẏ_k), y = (q, v, signals of terms), ẏ = (v, a, their rates);
:meth:`History.at` interpolates between step points:

- order 1 (semi-implicit Euler, first order): linear;
- order 3 (RK4, RK45): cubic Hermite from values and rates at both ends, error O(h⁴) per
  step, the order of RK4 and of RK45's own dense output;
- DOP853 records each step's own 7th-order interpolant (its dense output), so the past
  keeps the method's order.

Before t = 0 the signal is its value at t = 0 with zero rate (the arms at rest there,
SPEC §6.1). Steps are bounded by the smallest delay, so every query falls in the recorded
past; points older than the largest delay are dropped, so memory stays bounded.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._checks import Vector

GROW = 1024
"""Rows added when the buffer is full."""


class History:
    """Recorded step points of one run.

    Parameters
    ----------
    y0 : ndarray, shape (m,)
        The signals at t = 0 (q, v), also their value before 0.
    order : int
        1 (linear) or 3 (cubic Hermite).
    keep : float
        How far back queries reach [s] (the largest delay); older points are dropped.
    """

    def __init__(self, y0: Vector, order: int = 3, keep: float = np.inf) -> None:
        self.order = int(order)
        self.keep = float(keep)
        m = len(y0)
        self._t = np.empty(GROW)
        self._y = np.empty((GROW, m))
        self._dy = np.empty((GROW, m))
        self._start = 0
        self._n = 0
        self._dense: list = [None] * GROW
        self.y0 = np.array(y0, dtype=float)
        self.offsets: dict[int, int] = {}
        """First column of each signal-owning term's own signals, by ``id(term)``."""

    @property
    def t_last(self) -> float:
        """Time of the last recorded point [s] (−inf when empty)."""
        return float(self._t[self._n - 1]) if self._n else -np.inf

    def __len__(self) -> int:
        return self._n - self._start

    def times_between(self, a: float, b: float) -> Vector:
        """Recorded step times strictly inside (a, b) [s]."""
        ts = self._t[self._start: self._n]
        return ts[(ts > a) & (ts < b)].copy()

    def record(self, t: float, y: Vector, dy: Vector, dense: Any = None) -> None:
        """Append the step point (t, y, ẏ).

        ``dense`` is the step's own interpolant from the previous point to this one
        (``dense(t)[:m]`` gives y), or ``None`` for Hermite. A point at or before the last
        one replaces the points after it (a restarted step).
        """
        if self._n and t <= self._t[self._n - 1]:
            self._n = self._start + int(np.searchsorted(self._t[self._start:self._n], t))
        if self._n == len(self._t):
            self._grow()
        self._t[self._n] = t
        self._y[self._n] = y
        self._dy[self._n] = dy
        self._dense[self._n] = dense
        self._n += 1
        # drop points no query can reach
        cutoff = t - self.keep
        if self._n - self._start > 4 and self._t[self._start + 1] < cutoff:
            self._start += int(np.searchsorted(self._t[self._start:self._n], cutoff)) - 1
            self._start = max(self._start, 0)

    def _grow(self) -> None:
        live = slice(self._start, self._n)
        n = self._n - self._start
        size = max(2 * n, n + GROW)
        t, y, dy = np.empty(size), np.empty((size, self._y.shape[1])), np.empty(
            (size, self._y.shape[1]))
        t[:n], y[:n], dy[:n] = self._t[live], self._y[live], self._dy[live]
        self._dense = self._dense[live] + [None] * (size - n)
        self._t, self._y, self._dy = t, y, dy
        self._start, self._n = 0, n

    def at(self, t: float) -> Vector:
        """The signals y(t) (m,), interpolated; y(0) for t ≤ 0."""
        if t <= 0.0 or self._n == 0:
            return self.y0
        ts = self._t
        n = self._n
        if t >= ts[n - 1]:
            # only round-off can bring a query past the last point (steps ≤ smallest delay)
            return self._y[n - 1].copy()
        j = self._start + int(np.searchsorted(ts[self._start:n], t, side="right")) - 1
        if j < self._start:
            return self._y[self._start].copy()
        t0, t1 = ts[j], ts[j + 1]
        h = t1 - t0
        s = (t - t0) / h
        y0, y1 = self._y[j], self._y[j + 1]
        if self.order == 1:
            return y0 + s * (y1 - y0)
        dense = self._dense[j + 1]
        if dense is not None:
            return dense(t)[: len(y0)]
        s2, s3 = s * s, s * s * s
        return ((2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * h * self._dy[j]
                + (3 * s2 - 2 * s3) * y1 + (s3 - s2) * h * self._dy[j + 1])

    def rate_at(self, t: float) -> Vector:
        """dy/dt (m,) of the interpolant :meth:`at` at t; 0 for t ≤ 0.

        The derivative of the interpolant itself (not of the recorded rates), so a signal
        recorded from it stays consistent with what the interpolation returns.
        """
        if t <= 0.0 or self._n == 0:
            return np.zeros_like(self.y0)
        ts, n = self._t, self._n
        if t >= ts[n - 1]:
            return self._dy[n - 1].copy()
        j = self._start + int(np.searchsorted(ts[self._start:n], t, side="right")) - 1
        if j < self._start:
            return self._dy[self._start].copy()
        h = ts[j + 1] - ts[j]
        s = (t - ts[j]) / h
        y0, y1 = self._y[j], self._y[j + 1]
        if self.order == 1:
            return (y1 - y0) / h
        s2 = s * s
        return ((6 * s2 - 6 * s) * y0 / h + (3 * s2 - 4 * s + 1) * self._dy[j]
                + (6 * s - 6 * s2) * y1 / h + (3 * s2 - 2 * s) * self._dy[j + 1])
