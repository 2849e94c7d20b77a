"""Many closed loops at once: compiled fixed-step loops run side by side in C++ threads.

:func:`simulate_batch` takes closed loops that may differ in anything (gains, couplings,
start states, mass ratios, arms) and returns one result per loop, equal to running
:func:`coopreach.simulate` on each with the same integrator (tests check 1e-12). Fixed-step
methods (``"rk4"``, ``"euler"``) run in the engine's ``run_many`` (or, for one model's
generated dynamics, its SIMD lanes), the engine's adaptive
methods (``"DOP853"``, ``"RK45"``) in its ``run_many_adaptive`` (each run its own
``run_adaptive``, with its own evaluation and wall-time budget; the runs of one model's
generated dynamics four per call in SIMD lanes, :mod:`coopreach.codegen.lanes`, with the same
results bit for bit), in C++ threads with the GIL released; other methods, delayed loops and
loops that cannot be compiled run one at a time.
:func:`run_batch` does the same for scenarios, which is what sweeps call.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .._checks import check_positive_float
from ..budget import RunBudget, check_tolerances
from ..exceptions import CoopreachError, DimensionError
from ..trajectory import Trajectory
from .common import (
    BLOWUP_LIMIT,
    DEFAULT_ATOL,
    DEFAULT_METHOD,
    DEFAULT_RTOL,
    check_method,
    last_interval,
    output_times,
    run_metadata,
    steps_per_sample,
)
from .compiled import (
    COMPILED_ADAPTIVE_METHODS,
    Status,
    compile_loop,
    dynamics_of,
    run_many_adaptive,
    run_many_adaptive_lanes,
    run_many_lanes,
    why_not_compiled,
)
from .integrators import FIXED_STEP_METHODS
from .pipeline import Outcome, RunPlan, outcome_error, run, sign_map_of, trajectory_of
from .simulate import simulate

Result = Trajectory | CoopreachError


def simulate_batch(loops: Sequence[Any], q0s: Sequence[Any], v0s: Sequence[Any],
                   t_final: float, *, dt_out: float = 0.01, method: str = DEFAULT_METHOD,
                   dt: float = 1e-3, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL,
                   threads: int | None = None, infos: Sequence[dict[str, Any]] | None = None,
                   sign_maps: Sequence[Any] | None = None, max_evaluations: int | None = None,
                   max_wall_s: float | None = None) -> list[Result]:
    """Simulate every loop from its start state; return a Trajectory or the error per loop.

    The run goes through the one pipeline (:func:`coopreach.sim.pipeline.run`): its budget
    is checked before any engine is compiled or called.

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
    batched = [((fixed and not loop.has_delays) or (adaptive and _batches_adaptive(loop)))
               and why_not_compiled(loop) is None for loop in loops]
    kwargs = dict(dt_out=dt_out, method=method, dt=dt, rtol=rtol, atol=atol,
                  max_evaluations=max_evaluations, max_wall_s=max_wall_s)
    for i, loop in enumerate(loops):
        if not batched[i]:
            results[i] = _one(loop, q0s[i], v0s[i], t_final, infos[i], signs[i], kwargs)
    todo = [i for i in range(n) if batched[i]]
    if not todo:
        return results  # type: ignore[return-value]
    t_final = check_positive_float(t_final, "t_final [s]")
    dt_out = check_positive_float(dt_out, "dt_out [s]")
    members = [loops[i] for i in todo]
    if fixed:
        dt = check_positive_float(dt, "dt [s]")
        sizes = [(max(m.system.nq for m in members), max(m.system.nv for m in members))]
        settings: dict[str, Any] = dict(dt=dt)
    else:
        rtol, atol = check_tolerances(rtol, atol)
        sizes = [(m.system.nq, m.system.nv) for m in members]
        settings = dict(rtol=rtol, atol=atol)
    engine = Batch(members, [q0s[i] for i in todo], [v0s[i] for i in todo], method, settings,
                   threads, [infos[i] for i in todo], [signs[i] for i in todo])
    for i, result in zip(todo, run(RunPlan("simulate_batch", t_final, dt_out, engine,
                                           sizes=sizes, max_evaluations=max_evaluations,
                                           max_wall_s=max_wall_s, budgeted=not fixed)),
                         strict=True):
        results[i] = result
    return results  # type: ignore[return-value]


def _batches_adaptive(loop: Any) -> bool:
    """Whether ``loop`` runs an engine adaptive method in a batch: undelayed, joints that add."""
    return not loop.has_delays and loop.system.euclidean


class Batch:
    """The pipeline's engine of :func:`simulate_batch`: compiled loops side by side in C++.

    Fixed-step methods run in the engine's ``run_many``, its adaptive methods in
    ``run_many_adaptive`` (each run its own ``run_adaptive``, with its own budget); each
    result is assembled as :func:`simulate` assembles it, and its error returned, not raised.
    """

    def __init__(self, loops: Sequence[Any], q0s: Sequence[Any], v0s: Sequence[Any],
                 method: str, settings: dict[str, Any], threads: int | None,
                 infos: list[dict[str, Any]], signs: list[Any]) -> None:
        self.loops, self.q0s, self.v0s, self.method = loops, q0s, v0s, method
        self.settings, self.infos, self.signs = settings, infos, signs
        self.threads = threads or os.cpu_count() or 1
        self.fixed = method in FIXED_STEP_METHODS

    def prepare(self, plan: RunPlan, budget: RunBudget | None) -> None:
        """The engines, the sample times and the start states (checked)."""
        # simulate_batch batched only loops that why_not_compiled passed
        self.fasts = [compile_loop(loop, checked=True) for loop in self.loops]
        if self.fixed:
            self.every = steps_per_sample(plan.dt_out, self.settings["dt"])
        self.t_out = output_times(plan.t_final, plan.dt_out)
        check_v = ((lambda s, v: s.check_v(v)) if self.fixed
                   else (lambda s, v: s.check_v(v, "stacked v0")))
        self.starts = [(loop.system.check_q(q), check_v(loop.system, v))
                       for loop, q, v in zip(self.loops, self.q0s, self.v0s, strict=True)]

    def execute(self, plan: RunPlan, budget: RunBudget | None) -> Outcome:
        """Every run, in C++ threads (the GIL released)."""
        t_out, method, settings = self.t_out, self.method, self.settings
        q0s, v0s = [s[0] for s in self.starts], [s[1] for s in self.starts]
        if self.fixed:
            dt = settings["dt"]
            last_steps, last_dt = last_interval(t_out, self.every, dt)
            self.runs = run_many_lanes(self.fasts, q0s, v0s, dt, self.every, len(t_out),
                                       last_dt, last_steps, method == "rk4", BLOWUP_LIMIT,
                                       self.threads)
        else:
            assert budget is not None
            # the runs of one model's generated dynamics in SIMD lanes (coopreach.codegen.lanes)
            self.runs = run_many_adaptive_lanes(
                self.fasts, q0s, v0s, t_out, method, settings["rtol"], settings["atol"],
                BLOWUP_LIMIT, [budget.max_evaluations] * len(self.loops),
                [budget.max_wall_s] * len(self.loops), self.threads)
        self.budget = budget
        return Outcome(len(self.runs))

    def assemble(self, plan: RunPlan, outcome: Outcome) -> list[Result]:
        """Per run, its trajectory, or the error (with the trajectory) of a run cut short."""
        return [self._result(k, r) for k, r in enumerate(self.runs)]

    def _result(self, k: int, run: Any) -> Result:
        loop, filled, t_out = self.loops[k], run.filled, self.t_out
        meta = run_metadata(loop, self.method, "compiled", self.infos[k], **self.settings)
        if self.fixed:
            per_step = 4 if self.method == "rk4" else 1
            meta["n_evaluations"] = per_step * self.every * (filled - 1)
            t_bad = float(t_out[filled]) if filled != len(t_out) else None
            status = Status.ok if t_bad is None else Status.diverged
        else:
            meta["n_evaluations"] = run.evaluations
            status = run.status
            t_bad = float(run.t_bad) if status is Status.diverged else None
        meta["dynamics"] = dynamics_of(self.fasts[k])
        mine = Outcome(filled, t_bad)
        traj = trajectory_of(loop, t_out, run.Q, run.V, run.D, mine, meta,
                             self.fasts[k], sign_map_of(self.signs[k]), run=loop.start_run())
        if status is Status.over_evaluations:
            assert self.budget is not None
            mine.why = (self.budget.check(run.evaluations, float(run.t_reached))
                        or "over the evaluation budget")
        elif status is Status.over_wall_time:
            assert self.budget is not None
            mine.why = (f"the run went over its wall-time budget of "
                        f"{self.budget.max_wall_s:g} s by t = {run.t_reached:.6g} s")
        return outcome_error(mine, traj) or traj


def _one(loop: Any, q0: Any, v0: Any, t_final: float, info: dict[str, Any], sign_map: Any,
         kwargs: dict[str, Any]) -> Result:
    try:
        return simulate(loop, q0, v0, t_final, info=info, sign_map=sign_map, **kwargs)
    except CoopreachError as exc:
        return exc


def run_batch(scenarios: Sequence[Any], couplings: Sequence[str | None], t_final: float | None,
              dt_out: float = 0.01, method: str = DEFAULT_METHOD, dt: float = 1e-3,
              threads: int | None = None, rtol: float = DEFAULT_RTOL,
              atol: float = DEFAULT_ATOL,
              build_loop: Callable[[Any, str | None], tuple[Any, Any]] | None = None
              ) -> list[Result]:
    """Run scenarios (each with its coupling label) as one batch; errors are returned.

    Equal to ``[sc.simulate(c, t_final, method=..., dt_out=..., rtol=..., atol=...) for sc,
    c in ...]``.
    ``t_final=None`` uses each scenario's own duration (they must then agree).
    ``build_loop(sc, label)`` gives a scenario's ``(closed loop, sign map)`` (default
    ``sc.closed_loop(label)``, ``sc.checked_sign_map``); a sweep passes the loops it reuses
    (:class:`coopreach.sweep.reuse.LoopCache`).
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
            if build_loop is None:
                loop = sc.closed_loop(label)
                signs.append(sc.checked_sign_map)
            else:
                loop, sign = build_loop(sc, label)
                signs.append(sign)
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
