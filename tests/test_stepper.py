"""The engine's one adaptive stepper on a lone run: breakpoints, maximum step, progress.

``FastLoop::run_adaptive`` drives the same ask/tell ``Stepper`` as the SIMD lanes
(``coopreach/_native/stepper.cpp``), answering each request with its own engine; what only a
lone run uses (the restarts at breakpoints, ``max_step``, the progress callback, a delayed
run's past) is checked here on an undelayed loop, where the Python API cannot reach it (a
delayed loop's simulate passes its breakpoints and smallest delay: tests/test_delays.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopreach import scenarios
from coopreach.sim.common import BLOWUP_LIMIT, DEFAULT_ATOL, DEFAULT_RTOL, output_times
from coopreach.sim.compiled import available, compile_loop

pytestmark = pytest.mark.skipif(not available(), reason="the compiled loop was not built")

T_FINAL = 2.0
"""Seconds of the seed 000 pair per run: ~1 000 evaluations (a few ms)."""
SHORTER = 4.0
"""The maximum step is the free run's mean step over this (98 DOP853 steps in 2 s, 488 RK45
steps), so that it binds."""
T_ROUNDOFF = 1e-15
"""A step is t_new - t with t_new = t + h rounded at |t| <= 2 s (half an ulp 2.2e-16) [s]."""


def _run(method: str, max_step: float = math.inf, breaks=(), progress=None):
    sc = scenarios.get("planar2-shared-base")
    fast = compile_loop(sc.closed_loop("mirror"))
    return fast.run_adaptive(sc.q0(), np.zeros(4), output_times(T_FINAL, 0.01), method,
                             DEFAULT_RTOL, DEFAULT_ATOL, max_step,
                             np.asarray(breaks, dtype=float), BLOWUP_LIMIT, 10**6, math.inf,
                             progress)


@pytest.mark.parametrize("method", ["DOP853", "RK45"])
def test_progress_is_called_after_every_accepted_step(method: str) -> None:
    seen: list[float] = []
    run = _run(method, progress=seen.append)
    assert run.status.name == "ok" and run.filled == len(output_times(T_FINAL, 0.01))
    assert len(seen) == run.steps and seen[-1] == T_FINAL == run.t_reached
    assert np.all(np.diff(seen) > 0)
    free = _run(method)  # without a callback: the same run
    assert free.evaluations == run.evaluations
    np.testing.assert_array_equal(free.Q, run.Q)


@pytest.mark.parametrize("method", ["DOP853", "RK45"])
def test_no_step_is_longer_than_max_step(method: str) -> None:
    max_step = T_FINAL / _run(method).steps / SHORTER
    seen: list[float] = []
    run = _run(method, max_step=max_step, progress=seen.append)
    assert run.status.name == "ok" and seen[-1] == T_FINAL
    assert np.diff([0.0, *seen]).max() <= max_step + T_ROUNDOFF
    assert run.steps >= T_FINAL / max_step  # (it binds)


@pytest.mark.parametrize("method", ["DOP853", "RK45"])
def test_the_run_lands_on_every_breakpoint_and_restarts_there(method: str) -> None:
    """A step ends exactly at each breakpoint in (0, t_final); the others are ignored."""
    inside = [0.31, 0.77, 1.5]
    seen: list[float] = []
    run = _run(method, breaks=inside, progress=seen.append)
    assert run.status.name == "ok" and seen[-1] == T_FINAL
    assert all(b in seen for b in inside)  # exact: the step is cut at the interval's end
    free_t: list[float] = []
    free = _run(method, progress=free_t.append)
    assert not any(b in free_t for b in inside)  # the free run's steps end elsewhere
    assert run.steps > free.steps  # the steps cut at the breaks, and each restart's first
    # breakpoints at 0, t_final and beyond change nothing
    same = _run(method, breaks=[0.0, *inside, T_FINAL, 3.0])
    assert same.evaluations == run.evaluations and same.steps == run.steps
    np.testing.assert_array_equal(same.Q, run.Q)
    np.testing.assert_array_equal(same.D, run.D)
