"""The drivers in Python: fixed-step runs, and adaptive runs of scipy's methods.

Adaptive runs use either right-hand side (the Python loop's or the compiled engine's).

Both fill preallocated sample arrays (Q, V, D) and return ``(filled, t_bad, why)``: how many
samples are valid, the time of a divergence (or ``None``), and a budget message (or ``None``).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
from scipy import integrate as sci

from .._checks import Vector
from ..budget import RunBudget, StiffnessWatch
from ..exceptions import DimensionError
from .common import finite, last_interval
from .integrators import FIXED_STEP_METHODS

Callback = Callable[[float, Vector, Vector], Any]
Progress = Callable[[float], Any] | None
Outcome = tuple[int, float | None, str | None]
SampleHook = Callable[[int, float, Vector, Vector], Any] | None
"""(i, t, q, v) -> None, called at each output sample."""


def run_fixed(loop: Any, q: Vector, v: Vector, t_out: Vector, every: int, dt: float,
              method: str, Q: Vector, Vv: Vector, D: Vector, callback: Callback | None,
              progress: Progress, budget: RunBudget, on_sample: SampleHook = None,
              run: Any = None) -> Outcome:
    """Fixed-step RK4 or semi-implicit Euler with the Python loop, ``every`` steps a sample.

    A loop with delays records every step point in its history; ``on_sample(i, t, q, v)``,
    if given, is called at each sample while the past is at hand (torques, live storages).
    ``run`` is the run's :class:`~coopreach.closed_loop.RunState` (a fresh one when
    ``None``): its evaluations are counted there.
    """
    run = loop.start_run() if run is None else run
    step = FIXED_STEP_METHODS[method]
    f, rate = partial(loop.acceleration, run=run), partial(loop.dissipation_rate, run=run)
    integ = loop.system.integrate
    record = partial(loop.record, run=run) if loop.has_delays else None
    Q[0], Vv[0] = q, v
    if on_sample is not None:
        on_sample(0, 0.0, q, v)
    if callback is not None:
        callback(0.0, q, v)
    d, t = 0.0, 0.0
    evals0 = run.n_evaluations
    last_steps, last_dt = last_interval(t_out, every, dt)
    for i in range(1, len(t_out)):
        n_steps, h = (every, dt) if i < len(t_out) - 1 else (last_steps, last_dt)
        try:
            with np.errstate(all="ignore"):
                for _ in range(n_steps):
                    q, v, d = step(f, rate, integ, t, q, v, d, h, record)
                    t += h
        except DimensionError:  # the state turned non-finite inside a step
            return i, t, None
        t = float(t_out[i])
        if not finite(q, v):
            return i, t, None
        Q[i], Vv[i], D[i] = q, v, d
        if on_sample is not None:
            on_sample(i, t, q, v)
        if callback is not None:
            callback(t, q, v)
        if progress is not None:
            progress(t)
        why = budget.check(run.n_evaluations - evals0, t)
        if why is not None and i < len(t_out) - 1:
            return i + 1, None, why
    return len(t_out), None, None


WATCH_EVERY = 64
"""Evaluations between budget checks inside a scipy step (a check reads the clock: ~0.1 µs
against the ≳ 20 µs of a right-hand side called from Python)."""


class _OverBudget(Exception):
    """Raised by the right-hand side to leave scipy's step when the budget is spent."""

    def __init__(self, why: str) -> None:
        super().__init__(why)
        self.why = why


def run_adaptive(loop: Any, q0: Vector, v0: Vector, t_out: Vector, method: str, rtol: float,
                 atol: float, Q: Vector, Vv: Vector, D: Vector, callback: Callback | None,
                 progress: Progress, budget: RunBudget, fast: Any = None,
                 on_sample: SampleHook = None, breaks: Vector = (), max_step: float = np.inf,
                 run: Any = None) -> Outcome:
    """A scipy method stepped one step at a time, sampled through its dense output.

    The state y = (q, v, D) is integrated in coordinates (joints that add: nq = nv). The
    right-hand side is the compiled engine's when ``fast`` is given, else the Python loop's.
    A loop with delays restarts the method at the ``breaks`` (the delays' breakpoints),
    takes steps of at most ``max_step`` (the smallest delay: the past then always comes
    from accepted steps) and records every accepted step point; ``on_sample`` and ``run``
    as in :func:`run_fixed`.
    """
    run = loop.start_run() if run is None else run
    nq, nv = loop.system.nq, loop.system.nv
    f, rate = partial(loop.acceleration, run=run), partial(loop.dissipation_rate, run=run)
    dy = np.empty(nq + nv + 1)
    delayed = loop.has_delays
    evals0 = run.n_evaluations
    calls = [0]

    def watch(t: float) -> None:
        """Check the budget every :data:`WATCH_EVERY` evaluations, inside scipy's step.

        Its rejection loop would otherwise spin on a nan step size forever.
        """
        calls[0] += 1
        if calls[0] % WATCH_EVERY == 0:
            why = budget.check(run.n_evaluations - evals0, t)
            if why is not None:
                raise _OverBudget(why)

    if fast is not None:
        fast_rhs = fast.rhs

        def rhs(t: float, y: Vector) -> Vector:
            run.n_evaluations += 1
            watch(t)
            return fast_rhs(t, y)

        def record(t: float, y: Vector, dydt: Vector, dense: Any = None) -> None:
            fast.record(t, y[:nq], y[nq: nq + nv], dydt[nq: nq + nv])
    else:
        def rhs(t: float, y: Vector) -> Vector:
            q, v = y[:nq], y[nq: nq + nv]
            dy[:nq] = v
            dy[nq: nq + nv] = f(t, q, v)
            dy[-1] = rate(t, q, v)
            watch(t)
            return dy.copy()

        def record(t: float, y: Vector, dydt: Vector, dense: Any = None) -> None:
            loop.record(t, y[:nq], y[nq: nq + nv], dydt[nq: nq + nv], dense, run=run)

    t_final = float(t_out[-1])
    ends = [float(b) for b in breaks if 0.0 < b < t_final] + [t_final]
    y0 = np.concatenate([q0, v0, [0.0]])
    Q[0], Vv[0], D[0] = q0, v0, 0.0
    if on_sample is not None:
        on_sample(0, 0.0, q0, v0)
    if callback is not None:
        callback(0.0, q0, v0)
    i = 1
    t0 = 0.0
    stiffness = StiffnessWatch(budget, t_final, method)
    steps = 0
    for t_end in ends:
        kwargs = dict(max_step=max_step) if np.isfinite(max_step) else {}
        try:
            with np.errstate(all="ignore"):
                solver = getattr(sci, method)(rhs, t0, y0, t_end, rtol=rtol, atol=atol,
                                              **kwargs)
        except _OverBudget as exc:
            return i, None, exc.why
        if not np.all(np.isfinite(solver.f)):  # no step size can help: the state diverges
            return i, t0, None
        if delayed:
            record(t0, y0, solver.f)
        while solver.status == "running":
            t_prev = solver.t
            try:
                with np.errstate(all="ignore"):
                    msg = solver.step()
            except (FloatingPointError, ValueError, OverflowError):
                msg = "failed"
            except _OverBudget as exc:
                return i, None, exc.why
            y_now = solver.y
            ok = msg is None and finite(y_now[:nq], y_now[nq: nq + nv]) and bool(
                np.all(np.isfinite(solver.f)))
            if not ok:
                return i, float(solver.t if np.isfinite(solver.t) else t_prev), None
            steps += 1
            # DOP853's interpolant is the past at its own order (its extra stages read only
            # the past before this step)
            interp = solver.dense_output()
            if delayed:
                record(solver.t, y_now, solver.f, interp if method == "DOP853" else None)
            while i < len(t_out) and t_out[i] <= solver.t + 1e-12:
                y = interp(t_out[i]) if t_out[i] < solver.t else y_now
                if not finite(y[:nq], y[nq: nq + nv]):
                    return i, float(t_out[i]), None
                Q[i], Vv[i], D[i] = y[:nq], y[nq: nq + nv], y[-1]
                if on_sample is not None:
                    on_sample(i, float(t_out[i]), Q[i], Vv[i])
                if callback is not None:
                    callback(float(t_out[i]), Q[i], Vv[i])
                i += 1
            if progress is not None:
                progress(float(solver.t))
            why = budget.check(run.n_evaluations - evals0, float(solver.t))
            if why is None and i < len(t_out):
                why = stiffness.check(run.n_evaluations - evals0, steps, float(solver.t))
            if why is not None and i < len(t_out):
                return i, None, why
        t0, y0 = float(solver.t), solver.y.copy()
    if i < len(t_out):  # samples at the very end (round-off in t_out)
        Q[i:], Vv[i:], D[i:] = y0[:nq], y0[nq: nq + nv], y0[-1]
        if on_sample is not None:
            for j in range(i, len(t_out)):
                on_sample(j, t0, y0[:nq], y0[nq: nq + nv])
        i = len(t_out)
    return i, None, None
