"""Running a team: :func:`simulate_team` integrates a :class:`TeamLoop`.

The drivers are the pair's. On the compiled engine (:mod:`coopreach.sim.compiled`: the
combined model of every arm, each arm's end frame, the summed linear joint block of every
edge and arm law over the stacked state, one task spring per reaching arm) an undelayed team
runs in C++ (DOP853 and RK45 stepped as scipy steps them, RK4 and Euler fixed-step). A
delayed team, or one with a term without a compiled form, takes the Python path
(:mod:`coopreach.sim.reference`: scipy's adaptive methods with the delays' breakpoints and
step bound, or fixed-step RK4/Euler, the past in a
:class:`~coopreach.delays.history.History`), and its info says why (``compiled_note``).
On the engine the arms' kinematics, gravity and ABA are the generated dynamics of the
combined model (:mod:`coopreach.codegen`: every arm's end frame) or native Pinocchio, as
``dynamics`` chooses.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .._checks import check_positive_float
from ..budget import (
    BLOWUP_LIMIT,
    FIXED_STAGES,
    RunBudget,
    check_fixed_evaluations,
    check_run_size,
    check_tolerances,
)
from ..codegen.generated import check_dynamics
from ..delays.profiles import BREAKPOINT_DEPTH, breakpoints, check_run
from ..exceptions import DimensionError, OptionError, WrongTypeError
from ..sim.assemble import cumulative_work
from ..sim.common import (
    DEFAULT_ATOL,
    DEFAULT_METHOD,
    DEFAULT_RTOL,
    check_backend,
    check_method,
    diverged,
    output_times,
    over_budget,
    steps_per_sample,
)
from ..sim.compiled import (
    compile_loop,
    dynamics_of,
    run_adaptive_compiled,
    run_fixed_compiled,
    runs_adaptive,
    why_not_compiled,
)
from ..sim.integrators import FIXED_STEP_METHODS
from ..sim.reference import run_adaptive, run_fixed
from ..sim.simulate import DELAY_METHODS
from .conditions import krasovskii_samples
from .loop import TeamLoop
from .trajectory import TeamTrajectory


def simulate_team(loop: TeamLoop, q0: Any, v0: Any, t_final: float, *, dt_out: float = 0.01,
                  method: str = DEFAULT_METHOD, rtol: float = DEFAULT_RTOL,
                  atol: float = DEFAULT_ATOL, dt: float = 1e-3, backend: str = "auto",
                  info: dict[str, Any] | None = None, max_evaluations: int | None = None,
                  max_wall_s: float | None = None,
                  progress: Callable[[float], Any] | None = None,
                  dynamics: str | None = None) -> TeamTrajectory:
    """Simulate the team from (q0, v0) (stacked, arm order) for ``t_final`` seconds.

    Parameters are those of :func:`coopreach.simulate` (``progress`` is called with the
    simulated time reached [s]). ``backend``: ``"auto"`` (the compiled engine when
    :func:`why_not_compiled_team` allows it, else the Python path), ``"python"`` or
    ``"compiled"`` (required). The run's info gives ``backend``, on the engine its
    ``dynamics``, on the Python path ``compiled_note`` (why not compiled) when the engine
    was not refused by ``backend="python"``. ``dynamics``: the engine's arm dynamics,
    ``"generated"`` or ``"pinocchio"`` (``None``: :func:`coopreach.codegen.current_dynamics`),
    as for :func:`coopreach.simulate`.

    Raises
    ------
    WrongTypeError
        ``loop`` is not a :class:`TeamLoop`.
    OptionError
        An unknown backend, ``backend="compiled"`` for a team the engine cannot run, a
        method that cannot integrate a delay, a fixed step longer than the smallest delay.
    SimulationDiverged, BudgetExceeded
        As :func:`coopreach.simulate`, with the trajectory up to there in ``.partial``.
    """
    if not isinstance(loop, TeamLoop):
        raise WrongTypeError(f"simulate_team needs a TeamLoop (coopreach.team.team_loop(...)); "
                             f"received {repr(loop)[:60]} ({type(loop).__name__})")
    check_backend(backend)
    if dynamics is not None:
        check_dynamics(dynamics)
    team = loop.system
    q0, v0 = team.check_q(q0), team.check_v(v0, "stacked v0")
    t_final = check_positive_float(t_final, "t_final [s]")
    dt_out = check_positive_float(dt_out, "dt_out [s]")
    check_run_size(t_final, dt_out, team.nq, team.nv)
    check_method(method)
    budget = RunBudget.create(max_evaluations, max_wall_s)
    t_out = output_times(t_final, dt_out)
    delayed = loop.has_delays
    if delayed:
        check_run(loop.delays, t_final)
    n = len(t_out)
    Q, Vv = np.full((n, team.nq), np.nan), np.full((n, team.nv), np.nan)
    D, tau = np.zeros(n), np.full((n, team.nv), np.nan)
    run = loop.start_run()
    fixed = method in FIXED_STEP_METHODS
    settings: dict[str, Any]
    fast, note = _team_engine(loop, backend, method, dynamics)
    if delayed:
        loop.start_history(q0, v0, order=1 if method == "euler" else 3, run=run)
    on_sample = loop.sample_hook(tau, n, run=run)
    if fixed:
        dt = check_positive_float(dt, "dt [s]")
        if delayed and dt > loop.smallest_delay * (1 + 1e-12):
            raise OptionError(f"dt = {dt:g} s is longer than the smallest delay "
                              f"{loop.smallest_delay:g} s; use dt <= {loop.smallest_delay:g} s")
        settings = dict(dt=dt)
        # refused before it starts: the budget is checked at the output samples only, and a
        # tiny dt puts billions of steps between two of them
        check_fixed_evaluations(f"{method} at dt = {dt:g} s over {float(t_out[-1]):g} s",
                                float(t_out[-1]) / dt, FIXED_STAGES[method],
                                budget.max_evaluations)
        every = steps_per_sample(dt_out, dt)
        if fast is not None:
            filled, t_bad, why = run_fixed_compiled(fast, loop, q0, v0, t_out, every, dt,
                                                    method, Q, Vv, D, progress, BLOWUP_LIMIT,
                                                    run=run)
        else:
            filled, t_bad, why = run_fixed(loop, q0, v0, t_out, every, dt, method, Q, Vv, D,
                                           None, progress, budget, on_sample, run)
    else:
        if not team.euclidean:
            raise DimensionError(f"method {method!r} integrates q in coordinates and needs "
                                 "revolute or prismatic joints; use method='rk4'")
        rtol, atol = check_tolerances(rtol, atol)
        settings = dict(rtol=rtol, atol=atol)
        if delayed and method not in DELAY_METHODS:
            raise OptionError(f"method {method!r} cannot integrate a delayed coupling; use one "
                              f"of {', '.join(DELAY_METHODS)}, 'rk4' or 'euler'")
        breaks = breakpoints(loop.delays, t_final, BREAKPOINT_DEPTH) if delayed else ()
        if fast is not None:
            filled, t_bad, why = run_adaptive_compiled(
                fast, loop, q0, v0, t_out, method, rtol, atol, Q, Vv, D, progress, budget,
                BLOWUP_LIMIT, run=run)
        else:
            filled, t_bad, why = run_adaptive(
                loop, q0, v0, t_out, method, rtol, atol, Q, Vv, D, None, progress, budget,
                None, on_sample, breaks, loop.smallest_delay if delayed else np.inf, run)
    if fast is not None:  # the torques at the samples, as the Python path's hook fills them
        for i in range(filled):
            on_sample(i, float(t_out[i]), Q[i], Vv[i])
    meta = dict(info or {})
    meta.update(backend="python" if fast is None else "compiled")
    if fast is not None:
        meta["dynamics"] = dynamics_of(fast)
    elif note is not None:
        meta["compiled_note"] = note
    meta.update(method=method, **settings, proof_applies=loop.proof_applies,
                proof_note=loop.proof_note, coupling=loop.coupling_kind,
                graph=loop.graph.name, n_arms=team.n_arms,
                terms=[t.describe() for t in loop.terms], n_evaluations=run.n_evaluations)
    traj = assemble_team(loop, t_out[:filled], Q[:filled], Vv[:filled], D[:filled],
                         tau[:filled], meta, run)
    if t_bad is not None:
        raise diverged(t_bad, Q[filled - 1], Vv[filled - 1], traj)
    if why is not None:
        raise over_budget(why, traj)
    return traj


def why_not_compiled_team(loop: TeamLoop) -> str | None:
    """Why the team ``loop`` cannot run on the compiled engine, or ``None`` if it can.

    The pair's reasons (:func:`coopreach.sim.why_not_compiled`: the engine not built, a term
    without a compiled form, …), and a delayed edge: the engine's delayed blocks read two
    arms' past and teams' delays run on the Python path.
    """
    if loop.has_delays:
        return (f"the edges' delays ({len(loop.delays)} delayed channels) run on the Python "
                "path for teams (the engine's delayed runs are the pair's)")
    return why_not_compiled(loop)


def _team_engine(loop: TeamLoop, backend: str, method: str, dynamics: str | None = None
                 ) -> tuple[Any, str | None]:
    """The engine for the run (or ``None``) and, on the Python path, why not compiled.

    Raises
    ------
    OptionError
        ``backend="compiled"`` and the team cannot run on the engine.
    """
    if backend == "python":
        return None, None
    why = why_not_compiled_team(loop)
    if why is None:
        fast = compile_loop(loop, dynamics)
        if fast is not None and (method in FIXED_STEP_METHODS or runs_adaptive(fast, method)):
            return fast, None
        why = f"the engine does not run the method {method!r} itself"
    if backend == "compiled":
        raise OptionError(f"the compiled engine cannot run this team: {why}; use "
                          "backend='python' (or 'auto')")
    return None, why


def assemble_team(loop: TeamLoop, t: Any, Q: Any, Vv: Any, D: Any, tau: Any,
                  meta: dict[str, Any], run: Any = None) -> TeamTrajectory:
    """The :class:`TeamTrajectory` of ``loop`` at samples (t, Q, V), dissipation integral D."""
    team = loop.system
    N = len(t)
    X = np.empty((team.n_arms, N, team.task_dim))
    for j in range(N):
        X[:, j] = team.end_points(Q[j])
    xs = tuple(X[i] for i in range(team.n_arms))
    samples = loop.samples(t, Q, Vv, xs, run)
    parts = loop.storage_samples(samples) if N else np.zeros((0, team.n_arms + 1))
    supply = np.zeros(N)
    if N and loop.has_delays:
        supply = cumulative_work(t, loop.supply_samples(samples))
    kras = krasovskii_samples(loop.terms, t, Vv)
    V = parts.sum(axis=1)
    if N:
        with np.errstate(invalid="ignore", over="ignore"):
            meta["power_balance_with_supply_max_J"] = float(np.abs(V + D - V[0] - supply).max())
        meta["supply_work_J"] = float(supply[-1])
    targets = [np.full(team.task_dim, np.nan) for _ in range(team.n_arms)]
    for term in loop.terms:
        tg = term.inner.target() if term.edge is None else None
        if tg is not None and tg[1] == "x_d":
            targets[term.arm] = np.asarray(tg[2], dtype=float)
    edges = [(e.i, e.j, e.signs(team.arms[e.i].nv)) for e in loop.graph.edges]
    return TeamTrajectory(t=np.asarray(t).copy(), q=Q.copy(), v=Vv.copy(), tau=tau.copy(),
                          x=xs, x_d=tuple(targets), storage_parts=parts, dissipation=D.copy(),
                          krasovskii=kras, supply_work=supply, q_slices=team.q_slices,
                          v_slices=team.v_slices, edges=edges, info=meta)
