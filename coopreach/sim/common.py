"""Bookkeeping shared by every simulation driver.

Defaults, sample times, blow-up checks, budgets, run metadata and the divergence error:
written once, used by the reference path, the compiled path and batches.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._checks import Vector
from ..budget import BLOWUP_LIMIT, DEFAULT_MAX_EVALUATIONS, DEFAULT_MAX_WALL_S
from ..exceptions import BudgetExceeded, DimensionError, OptionError, SimulationDiverged
from ..terms.channel_delay import term_delays
from .integrators import FIXED_STEP_METHODS

DEFAULT_METHOD = "DOP853"
DEFAULT_RTOL = 1e-10
DEFAULT_ATOL = 1e-12
"""Defaults measured on seed 000's 60 s run: end points within 1e-6 m of a reference run at
rtol 1e-13 (see tests/test_simulation.py and the accuracy table of docs/guide/performance.rst)."""
ADAPTIVE_METHODS = ("DOP853", "RK45", "RK23", "Radau", "BDF", "LSODA")
"""scipy.integrate's methods, by name."""
METHODS = (*ADAPTIVE_METHODS, *FIXED_STEP_METHODS)
BACKENDS = ("auto", "python", "compiled")

MAX_EVALUATIONS = DEFAULT_MAX_EVALUATIONS
MAX_WALL_S = DEFAULT_MAX_WALL_S


def check_method(method: str) -> str:
    """``method`` if known; :class:`OptionError` listing the methods otherwise."""
    if method not in METHODS:
        raise OptionError(f"unknown integration method {method!r}; use one of {list(METHODS)}")
    return method


def check_backend(backend: str) -> str:
    """``backend`` if known; :class:`OptionError` otherwise."""
    if backend not in BACKENDS:
        raise OptionError(f"backend must be 'auto', 'python' or 'compiled'; got {backend!r}")
    return backend


def output_times(t_final: float, dt_out: float) -> Vector:
    """Sample times 0, dt_out, ..., and t_final itself [s]."""
    n_out = int(np.floor(t_final / dt_out + 1e-9)) + 1
    t_out = np.arange(n_out) * dt_out
    if t_out[-1] < t_final - 1e-12:
        t_out = np.append(t_out, t_final)
    return t_out


def finite(q: Vector, v: Vector) -> bool:
    """True if q and v are finite and within :data:`BLOWUP_LIMIT`."""
    return bool(np.all(np.isfinite(q)) and np.all(np.isfinite(v))
                and np.max(np.abs(q)) < BLOWUP_LIMIT and np.max(np.abs(v)) < BLOWUP_LIMIT)


def steps_per_sample(dt_out: float, dt: float) -> int:
    """Fixed steps per output sample; ``dt_out`` must be a multiple of ``dt``."""
    ratio = dt_out / dt
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise DimensionError(f"dt_out = {dt_out} s must be a multiple of dt = {dt} s")
    return int(round(ratio))


def last_interval(t_out: Vector, every: int, dt: float) -> tuple[int, float]:
    """Steps and step size of the last output interval (shorter when t_final is off-grid)."""
    if len(t_out) < 2:
        return every, dt
    span = float(t_out[-1] - t_out[-2])
    if abs(span - every * dt) <= 1e-12 * max(1.0, span):
        return every, dt
    steps = max(int(round(span / dt)), 1)
    return steps, span / steps


def run_metadata(loop: Any, method: str, backend: str, info: dict[str, Any] | None,
                 **settings: Any) -> dict[str, Any]:
    """The ``Trajectory.info`` of a run: the caller's info, then integrator and proof status."""
    meta = dict(info or {})
    meta.update(method=method, **settings, proof_applies=loop.proof_applies,
                proof_note=loop.proof_note, coupling=loop.coupling_kind, backend=backend,
                terms=[t.describe() for t in loop.terms])
    delays = term_delays(loop.terms)  # each delayed term's channel: {kind: {left, right}}
    if delays:
        meta["term_delays"] = delays
    if backend == "python":
        slow = loop.python_only_terms()
        if slow:
            meta["python_only_terms"] = slow
    return meta


def diverged(t_bad: float, q_last: Vector, v_last: Vector, partial: Any) -> SimulationDiverged:
    """The error of a run that diverged at ``t_bad`` [s], after the finite ``partial``."""
    return SimulationDiverged(
        f"simulation diverged at t = {t_bad:.6g} s (state non-finite or beyond "
        f"{BLOWUP_LIMIT:g}); last finite state at t = {partial.t[-1]:.6g} s: "
        f"q = {np.round(q_last, 6).tolist()}, v = {np.round(v_last, 6).tolist()}; "
        "check the gains (a waived gain condition voids the stability proof) or reduce dt",
        t=t_bad, last_state=(q_last.copy(), v_last.copy()), partial=partial)


def over_budget(message: str, partial: Any) -> BudgetExceeded:
    """The error of a run stopped by its budget, carrying the trajectory up to there."""
    return BudgetExceeded(f"{message}; the partial trajectory up to t = "
                          f"{partial.t[-1]:.6g} s is in .partial", partial=partial)
