"""Many closed loops at once: compiled fixed-step loops run side by side in C++ threads.

:func:`simulate_batch` takes closed loops that may differ in anything (gains, couplings,
start states, mass ratios, arms) and returns one result per loop, equal to running
:func:`coopreach.simulate` on each with the same integrator (tests check 1e-12). Fixed-step
methods (``"rk4"``, ``"euler"``) run in the engine's ``run_many``, the engine's adaptive
methods (``"DOP853"``, ``"RK45"``) in its ``run_many_adaptive`` (each run its own
``run_adaptive``, with its own evaluation and wall-time budget), in C++ threads with the GIL
released; other methods, delayed loops and loops that cannot be compiled run one at a time.
:func:`run_batch` does the same for scenarios, which is what sweeps call.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from .._checks import check_positive_float
from ..budget import RunBudget, check_run_size, check_tolerances
from ..exceptions import CoopreachError, DimensionError
from ..trajectory import Trajectory
from .assemble import assemble
from .common import (
    BLOWUP_LIMIT,
    DEFAULT_ATOL,
    DEFAULT_METHOD,
    DEFAULT_RTOL,
    check_method,
    diverged,
    last_interval,
    output_times,
    over_budget,
    run_metadata,
    steps_per_sample,
)
from .compiled import (
    COMPILED_ADAPTIVE_METHODS,
    Status,
    compile_loop,
    run_many,
    run_many_adaptive,
)
from .integrators import FIXED_STEP_METHODS
from .simulate import simulate

Result = Trajectory | CoopreachError


def simulate_batch(loops: Sequence[Any], q0s: Sequence[Any], v0s: Sequence[Any],
                   t_final: float, *, dt_out: float = 0.01, method: str = DEFAULT_METHOD,
                   dt: float = 1e-3, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                   threads: int | None = None, infos: Sequence[dict[str, Any]] | None = None,
                   sign_maps: Sequence[Any] | None = None, max_evaluations: int | None = None,
                   max_wall_s: float | None = None) -> list[Result]:
    """Simulate every loop from its start state; return a Trajectory or the error per loop.

    Parameters
    ----------
    loops : sequence of ClosedLoop
        The closed loops (each with its own system, gains and coupling).
    q0s, v0s : sequence of array_like
        Stacked start states, one per loop [rad, rad/s].
    t_final, dt_out, method, dt, rtol, atol :
        As for :func:`coopreach.simulate`; the same for every loop.
    threads : int, optional
        C++ threads (default: the number of CPUs).
    infos : sequence of dict, optional
        Metadata per loop, stored in each ``Trajectory.info``.
    sign_maps : sequence of array_like, optional
        S of each run's reported synchronisation error (default: each loop's coupling's).
    max_evaluations, max_wall_s : optional
        Each run's budget, as for :func:`coopreach.simulate` (every run has its own: its
        wall time counts from its own start).

    Returns
    -------
    list
        Per loop, a :class:`Trajectory`, or the :class:`CoopreachError` it raised (for
        divergence, a :class:`SimulationDiverged` whose ``partial`` holds the samples up to
        the last finite state; over its budget, a :class:`BudgetExceeded` with its
        ``partial``). A failing loop never stops the others.
    """
    n = len(loops)
    if len(q0s) != n or len(v0s) != n:
        raise DimensionError(f"need one start state per loop: {n} loops, {len(q0s)} q0, "
                             f"{len(v0s)} v0")
    check_method(method)
    infos = list(infos) if infos is not None else [{} for _ in range(n)]
    signs = list(sign_maps) if sign_maps is not None else [None] * n
    results: list[Result | None] = [None] * n
    fixed = method in FIXED_STEP_METHODS
    adaptive = method in COMPILED_ADAPTIVE_METHODS and run_many_adaptive is not None
    # a delayed loop runs alone (coopreach.simulate, still compiled): its engine must start
    # and record its past, which run_many does not
    compiled = [compile_loop(loop) if (fixed and not loop.has_delays)
                or (adaptive and _batches_adaptive(loop)) else None for loop in loops]
    kwargs = dict(dt_out=dt_out, method=method, dt=dt, rtol=rtol, atol=atol,
                  max_evaluations=max_evaluations, max_wall_s=max_wall_s)
    for i, loop in enumerate(loops):
        if compiled[i] is None:
            results[i] = _one(loop, q0s[i], v0s[i], t_final, infos[i], signs[i], kwargs)
    todo = [i for i in range(n) if compiled[i] is not None]
    if todo and not fixed:
        _adaptive_batch(loops, q0s, v0s, t_final, dt_out, method, rtol, atol, threads,
                        infos, signs, max_evaluations, max_wall_s, compiled, todo, results)
    elif todo:
        t_final = check_positive_float(t_final, "t_final [s]")
        dt_out = check_positive_float(dt_out, "dt_out [s]")
        dt = check_positive_float(dt, "dt [s]")
        nq, nv = max(loops[i].system.nq for i in todo), max(loops[i].system.nv for i in todo)
        check_run_size(t_final, dt_out, nq, nv)
        every = steps_per_sample(dt_out, dt)
        t_out = output_times(t_final, dt_out)
        last_steps, last_dt = last_interval(t_out, every, dt)
        starts = [(loops[i].system.check_q(q0s[i]), loops[i].system.check_v(v0s[i]))
                  for i in todo]
        runs = run_many([compiled[i] for i in todo], [s[0] for s in starts],
                        [s[1] for s in starts], dt, every, len(t_out), last_dt, last_steps,
                        method == "rk4", BLOWUP_LIMIT, threads or os.cpu_count() or 1)
        per_step = 4 if method == "rk4" else 1
        for i, r in zip(todo, runs, strict=True):
            filled, Q, V, D = r.filled, r.Q, r.V, r.D
            meta = run_metadata(loops[i], method, "compiled", infos[i], dt=dt)
            meta["n_evaluations"] = per_step * every * (filled - 1)
            S = None if signs[i] is None else np.asarray(signs[i], dtype=float)
            traj = assemble(loops[i], t_out[:filled], Q[:filled], V[:filled], D[:filled],
                            meta, compiled[i], S, run=loops[i].start_run())
            results[i] = traj if filled == len(t_out) else diverged(
                float(t_out[filled]), Q[filled - 1], V[filled - 1], traj)
    return results  # type: ignore[return-value]


def _batches_adaptive(loop: Any) -> bool:
    """Whether ``loop`` runs an engine adaptive method in a batch: undelayed, joints that add."""
    return not loop.has_delays and loop.system.euclidean


def _adaptive_batch(loops: Sequence[Any], q0s: Sequence[Any], v0s: Sequence[Any],
                    t_final: float, dt_out: float, method: str, rtol: float, atol: float,
                    threads: int | None, infos: list[dict[str, Any]], signs: list[Any],
                    max_evaluations: int | None, max_wall_s: float | None,
                    compiled: list[Any], todo: list[int], results: list[Result | None]
                    ) -> None:
    """The runs ``todo`` by the engine's ``run_many_adaptive``, as :func:`simulate` runs each.

    The checks, the budget, the metadata and the trajectory are :func:`simulate`'s; the run
    itself is the engine's ``run_adaptive`` (called once per loop in C++), so each result
    equals the single compiled run's.
    """
    t_final = check_positive_float(t_final, "t_final [s]")
    dt_out = check_positive_float(dt_out, "dt_out [s]")
    rtol, atol = check_tolerances(rtol, atol)
    starts = []
    for i in todo:
        system = loops[i].system
        check_run_size(t_final, dt_out, system.nq, system.nv)
        starts.append((system.check_q(q0s[i]), system.check_v(v0s[i], "stacked v0")))
    budget = RunBudget.create(max_evaluations, max_wall_s)
    t_out = output_times(t_final, dt_out)
    runs = run_many_adaptive([compiled[i] for i in todo], [s[0] for s in starts],
                             [s[1] for s in starts], t_out, method, rtol, atol, BLOWUP_LIMIT,
                             [budget.max_evaluations] * len(todo),
                             [budget.max_wall_s] * len(todo), threads or os.cpu_count() or 1)
    for i, run in zip(todo, runs, strict=True):
        loop, filled = loops[i], run.filled
        meta = run_metadata(loop, method, "compiled", infos[i], rtol=rtol, atol=atol)
        meta["n_evaluations"] = run.evaluations
        S = None if signs[i] is None else np.asarray(signs[i], dtype=float)
        traj = assemble(loop, t_out[:filled], run.Q[:filled], run.V[:filled],
                        run.D[:filled], meta, compiled[i], S, run=loop.start_run())
        if run.status is Status.diverged:
            results[i] = diverged(float(run.t_bad), run.Q[filled - 1], run.V[filled - 1], traj)
        elif run.status is Status.over_evaluations:
            results[i] = over_budget(budget.check(run.evaluations, float(run.t_reached))
                                     or "over the evaluation budget", traj)
        elif run.status is Status.over_wall_time:
            results[i] = over_budget(f"the run went over its wall-time budget of "
                                     f"{budget.max_wall_s:g} s by t = {run.t_reached:.6g} s",
                                     traj)
        else:
            results[i] = traj


def _one(loop: Any, q0: Any, v0: Any, t_final: float, info: dict[str, Any], sign_map: Any,
         kwargs: dict[str, Any]) -> Result:
    try:
        return simulate(loop, q0, v0, t_final, info=info, sign_map=sign_map, **kwargs)
    except CoopreachError as exc:
        return exc


def run_batch(scenarios: Sequence[Any], couplings: Sequence[str | None], t_final: float | None,
              dt_out: float = 0.01, method: str = DEFAULT_METHOD, dt: float = 1e-3,
              threads: int | None = None, rtol: float = DEFAULT_RTOL,
              atol: float = DEFAULT_ATOL) -> list[Result]:
    """Run scenarios (each with its coupling label) as one batch; errors are returned.

    Equal to ``[sc.simulate(c, t_final, method=..., dt_out=..., rtol=..., atol=...) for sc,
    c in ...]``.
    ``t_final=None`` uses each scenario's own duration (they must then agree).
    """
    loops, q0s, v0s, infos, signs, results = [], [], [], [], [], {}
    slots = []
    for idx, (sc, label) in enumerate(zip(scenarios, couplings, strict=True)):
        if getattr(sc, "rate_hz", 0):  # a digital controller: the sampled driver, one by one
            try:
                results[idx] = sc.simulate(label, t_final, dt_out=dt_out)
            except CoopreachError as exc:
                results[idx] = exc
            continue
        try:
            loop = sc.closed_loop(label)
            signs.append(sc.checked_sign_map)
        except CoopreachError as exc:
            results[idx] = exc
            continue
        slots.append(idx)
        loops.append(loop)
        q0s.append(sc.q0())
        v0s.append(np.zeros(sc.system.nv))
        infos.append(sc.run_info(label))
    durations = {sc.t_final for sc in scenarios} if t_final is None else {t_final}
    if len(durations) > 1:
        raise DimensionError(f"scenarios of one batch need one duration; got {sorted(durations)}")
    t = durations.pop() if durations else 1.0
    for idx, res in zip(slots, simulate_batch(loops, q0s, v0s, t, dt_out=dt_out, method=method,
                                              dt=dt, rtol=rtol, atol=atol,
                                              threads=threads, infos=infos,
                                              sign_maps=signs), strict=True):
        results[idx] = res
    return [results[i] for i in range(len(scenarios))]
