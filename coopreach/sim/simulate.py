"""Closing the loop in time: :func:`simulate` integrates a :class:`ClosedLoop`.

Two families of integrators:

- adaptive (default ``"DOP853"``, any explicit method of :mod:`scipy.integrate`): the state
  (q, v, D) is integrated in coordinates; needs joints that integrate by addition
  (revolute, prismatic). Output samples come from the method's dense output. On the
  compiled engine, DOP853 and RK45 run in C++ in one call (stepped as scipy steps them);
  other methods are stepped by scipy with the engine's right-hand side.
- fixed-step ``"rk4"`` and ``"euler"`` (semi-implicit), moving q with ``pin.integrate``.

Either way the trajectory is stored at the output rate ``dt_out`` only, never at every
internal step. A non-finite or exploding state stops the run with
:class:`~coopreach.exceptions.SimulationDiverged`; a run over its evaluation or wall-time
budget stops with :class:`~coopreach.exceptions.BudgetExceeded`. Both carry the trajectory
computed up to there.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from .._checks import Vector, check_positive_float
from ..budget import RunBudget, check_tolerances
from ..codegen.generated import check_dynamics
from ..delays.profiles import BREAKPOINT_DEPTH, UNSMOOTHED_DEPTH, breakpoints, check_run
from ..exceptions import DimensionError, OptionError, WrongTypeError
from ..trajectory import Trajectory
from .common import (
    BLOWUP_LIMIT,
    DEFAULT_ATOL,
    DEFAULT_METHOD,
    DEFAULT_RTOL,
    check_backend,
    check_method,
    output_times,
    run_metadata,
    steps_per_sample,
)
from .compiled import (
    compile_loop,
    dynamics_of,
    run_adaptive_compiled,
    run_fixed_compiled,
    runs_adaptive,
    why_not_compiled,
)
from .integrators import FIXED_STEP_METHODS
from .pipeline import Cost, Outcome, RunPlan, run, trajectory_of
from .reference import Callback, run_adaptive, run_fixed


def simulate(
    loop: Any,
    q0: Any,
    v0: Any,
    t_final: float,
    *,
    dt_out: float = 0.01,
    method: str = DEFAULT_METHOD,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    dt: float = 1e-3,
    callback: Callback | None = None,
    progress: Callable[[float], Any] | None = None,
    info: dict[str, Any] | None = None,
    backend: str = "auto",
    sign_map: Any = None,
    max_evaluations: int | None = None,
    max_wall_s: float | None = None,
    max_samples: int | None = None,
    max_bytes: int | None = None,
    dynamics: str | None = None,
) -> Trajectory:
    """Simulate the closed loop from (q0, v0) for ``t_final`` seconds.

    The run goes through the one pipeline (:func:`coopreach.sim.pipeline.run`): its budget
    is checked before any engine is compiled or called.

    Parameters
    ----------
    loop : ClosedLoop
        Arms and the terms of their controller.
    q0, v0 : array_like, shape (nq,), (nv,)
        Stacked initial state in the combined model's order [rad, rad/s]
        (``system.join(q_left, q_right, "q")``).
    t_final : float
        Duration [s], > 0.
    dt_out : float
        Output sampling period [s].
    method : str
        ``"DOP853"`` (default), another scipy method (``"RK45"``, ``"Radau"``, ...), or a
        fixed-step method ``"rk4"`` / ``"euler"``.
    rtol, atol : float
        Tolerances of adaptive methods.
    dt : float
        Step of fixed-step methods [s]; ``dt_out`` must be a multiple of it.
    callback : callable, optional
        Called as ``callback(t, q, v)`` at each output sample (e.g. a live viewer).
    progress : callable, optional
        Called with the simulated time reached [s] as the run advances.
    info : dict, optional
        Extra metadata stored in ``Trajectory.info``.
    backend : str
        ``"auto"`` (the compiled engine when every term compiles, else Python),
        ``"python"`` (the reference implementation) or ``"compiled"`` (required).
    sign_map : array_like, shape (n,), optional
        S of the synchronisation error the trajectory reports (default: the coupling's).
    max_evaluations, max_wall_s : optional
        The run's budget of right-hand-side evaluations and wall time [s] (see
        :class:`coopreach.budget.RunBudget`).
    max_samples, max_bytes : optional
        The budget of output samples and of the trajectory's memory [bytes], checked before
        the run starts (see :func:`coopreach.budget.check_run_size`).
    dynamics : str, optional
        The compiled engine's arm dynamics: ``"generated"`` (generated C,
        :mod:`coopreach.codegen`) or ``"pinocchio"`` (native Pinocchio); ``None``:
        :func:`coopreach.codegen.current_dynamics`. ``info["dynamics"]`` says which ran.

    Returns
    -------
    Trajectory

    Raises
    ------
    WrongTypeError
        ``loop`` is not a closed loop, ``callback`` or ``progress`` not callable, ``info``
        not a mapping.
    SimulationDiverged
        With ``.t``, ``.last_state`` and ``.partial`` (the trajectory up to there).
    BudgetExceeded
        Over the sample or memory budget (before it starts), or over the evaluation or
        wall-time budget, with ``.partial``.
    """
    sign_map = _check_arguments(loop, callback, progress, info, sign_map)
    system = loop.system
    q0 = system.check_q(q0)
    v0 = system.check_v(v0, "stacked v0")
    t_final = check_positive_float(t_final, "t_final [s]")
    dt_out = check_positive_float(dt_out, "dt_out [s]")
    check_method(method)
    check_backend(backend)
    if dynamics is not None:
        check_dynamics(dynamics)
    delayed = loop.has_delays
    if delayed:
        check_run(loop.delays, t_final)
    fixed = method in FIXED_STEP_METHODS
    every, cost = 0, None
    if fixed:
        dt = check_positive_float(dt, "dt [s]")
        every = steps_per_sample(dt_out, dt)
        settings: dict[str, Any] = dict(dt=dt)
        if delayed and dt > loop.smallest_delay * (1 + 1e-12):
            raise OptionError(
                f"dt = {dt:g} s is longer than the smallest delay T_min = "
                f"{loop.smallest_delay:g} s: a step would need the past it has not computed "
                f"yet; use dt <= {loop.smallest_delay:g} s")
        cost = partial(_fixed_cost, method, dt, t_final)
    else:
        if not system.euclidean:
            raise DimensionError(
                f"method {method!r} integrates q in coordinates and needs revolute or prismatic "
                "joints (nq = nv); use method='rk4', which moves q with pin.integrate")
        rtol, atol = check_tolerances(rtol, atol)
        settings = dict(rtol=rtol, atol=atol)
        if delayed and any(t.signals_size for t in loop.terms):
            raise OptionError(
                f"method {method!r}: a wave-variable channel runs with the fixed-step methods "
                "'rk4' or 'euler' (its waves are recorded signals whose interpolation is only "
                "C¹, which stalls an eighth-order error control); use method='rk4', dt <= "
                f"{loop.smallest_delay:g} s")
        if delayed and method not in DELAY_METHODS:
            raise OptionError(
                f"method {method!r} cannot integrate a delayed coupling; use one of "
                f"{', '.join(DELAY_METHODS)} (explicit Runge-Kutta with dense output), 'rk4' "
                "or 'euler'")
    engine = FreeArms(loop, q0, v0, method, every, settings, callback, progress, info,
                      backend, sign_map, dynamics)
    return run(RunPlan("simulate", t_final, dt_out, engine, sizes=[(system.nq, system.nv)],
                       max_samples=max_samples, max_bytes=max_bytes,
                       max_evaluations=max_evaluations, max_wall_s=max_wall_s, cost=cost))


def _fixed_cost(method: str, dt: float, t_final: float) -> Cost:
    """The evaluations of a fixed-step run, with the message refusing them."""
    evals = (4 if method == "rk4" else 1) * int(np.ceil(t_final / dt))

    def refusal(limit: int) -> str:
        return (f"{method} at dt = {dt:g} s over {t_final:g} s needs {evals} evaluations, over "
                f"the budget of {limit}; raise max_evaluations= (or "
                "$COOPREACH_MAX_EVALUATIONS), shorten the run or lengthen dt")

    return Cost(evals, refusal)


class FreeArms:
    """The pipeline's engine of :func:`simulate`: the free arms, Python or compiled.

    Fixed-step or adaptive, delayed or not: :mod:`coopreach.sim.reference` on the Python
    loop, :mod:`coopreach.sim.compiled` on the engine.
    """

    def __init__(self, loop: Any, q0: Vector, v0: Vector, method: str, every: int,
                 settings: dict[str, Any], callback: Callback | None,
                 progress: Callable[[float], Any] | None, info: dict[str, Any] | None,
                 backend: str, sign_map: Vector | None, dynamics: str | None = None) -> None:
        self.loop, self.q0, self.v0, self.method, self.every = loop, q0, v0, method, every
        self.settings, self.callback, self.progress, self.info = settings, callback, progress, info
        self.backend, self.sign_map, self.dynamics = backend, sign_map, dynamics
        self.fixed = method in FIXED_STEP_METHODS

    def prepare(self, plan: RunPlan, budget: RunBudget | None) -> None:
        """Compile (for ``backend``), the sample arrays, the run's state and past."""
        loop, system, method = self.loop, self.loop.system, self.method
        self.fast = fast = _compiled(loop, self.backend, self.callback, self.dynamics)
        self.t_out = t_out = output_times(plan.t_final, plan.dt_out)
        delayed = loop.has_delays
        self.Q = np.full((len(t_out), system.nq), np.nan)
        self.Vv = np.full((len(t_out), system.nv), np.nan)
        self.D = np.zeros(len(t_out))
        self.tau = np.full((len(t_out), system.nv), np.nan) if delayed else None
        self.breaks: Any = ()
        self.on_sample = None
        self.run = state = loop.start_run()  # this run's counters, past and live storages
        if delayed:
            loop.start_history(self.q0, self.v0, order=1 if method == "euler" else 3,
                               run=state)
            if fast is not None:
                fast.start_history(self.q0, self.v0, 1 if method == "euler" else 3)
            if not self.fixed:
                unsmoothed = any(t.signals_size for t in loop.terms)
                self.breaks = breakpoints(loop.delays, plan.t_final,
                                          UNSMOOTHED_DEPTH if unsmoothed else BREAKPOINT_DEPTH)
                self.settings["breakpoints"] = len(self.breaks)
            self.on_sample = loop.sample_hook(self.tau, len(t_out), fast, run=state)

    def execute(self, plan: RunPlan, budget: RunBudget | None) -> Outcome:
        """The run on the path its method and engine take."""
        loop, fast, method, settings = self.loop, self.fast, self.method, self.settings
        q0, v0, t_out, Q, Vv, D = self.q0, self.v0, self.t_out, self.Q, self.Vv, self.D
        max_step = loop.smallest_delay if loop.has_delays else np.inf
        if self.fixed and fast is not None:
            filled, t_bad, why = run_fixed_compiled(
                fast, loop, q0, v0, t_out, self.every, settings["dt"], method, Q, Vv, D,
                self.progress, BLOWUP_LIMIT, self.tau, self.run)
        elif self.fixed:
            filled, t_bad, why = run_fixed(loop, q0, v0, t_out, self.every, settings["dt"],
                                           method, Q, Vv, D, self.callback, self.progress,
                                           budget, self.on_sample, self.run)
        elif fast is not None and self.callback is None and runs_adaptive(fast, method):
            filled, t_bad, why = run_adaptive_compiled(
                fast, loop, q0, v0, t_out, method, settings["rtol"], settings["atol"], Q, Vv,
                D, self.progress, budget, BLOWUP_LIMIT, self.breaks, max_step, self.tau,
                self.run)
        else:
            filled, t_bad, why = run_adaptive(
                loop, q0, v0, t_out, method, settings["rtol"], settings["atol"], Q, Vv, D,
                self.callback, self.progress, budget, fast, self.on_sample, self.breaks,
                max_step, self.run)
        return Outcome(filled, t_bad, why)

    def assemble(self, plan: RunPlan, outcome: Outcome) -> Trajectory:
        """The trajectory, its info the run's settings, proof status and evaluations."""
        settings = self.settings
        meta = run_metadata(self.loop, self.method, "python" if self.fast is None else
                            "compiled", self.info,
                            **{k: v for k, v in settings.items() if k != "breakpoints"})
        if "breakpoints" in settings:
            meta["delay_breakpoints"] = settings["breakpoints"]
        meta["n_evaluations"] = self.run.n_evaluations
        if self.fast is not None:
            meta["dynamics"] = dynamics_of(self.fast)
        return trajectory_of(self.loop, self.t_out, self.Q, self.Vv, self.D, outcome, meta,
                             self.fast, self.sign_map, self.tau, self.run)


def _kind(value: Any) -> str:
    """``value`` and its type, for a message (its repr cut to 60 characters)."""
    text = repr(value)
    return f"{text[:60] + '...' if len(text) > 60 else text} ({type(value).__name__})"


def _check_arguments(loop: Any, callback: Any, progress: Any, info: Any, sign_map: Any
                     ) -> Any:
    """Refuse arguments of :func:`simulate` of the wrong type; ``sign_map`` as floats.

    Raises
    ------
    WrongTypeError
        ``loop`` is not a closed loop (a DualArm, None, ...); ``callback`` or ``progress``
        is not callable; ``info`` is not a mapping.
    DimensionError
        ``sign_map`` is not numbers.
    """
    from collections.abc import Mapping

    from ..closed_loop import ClosedLoop
    from ..system.dual_arm import DualArm

    if not isinstance(loop, ClosedLoop):
        hint = (" (the arms alone): build the loop with coopreach.reaching_loop(system, x_d, "
                "Kp, Kd) or Scenario.closed_loop()" if isinstance(loop, DualArm) else "")
        raise WrongTypeError(f"simulate needs a ClosedLoop (the arms and their controller's "
                             f"terms) as its first argument; received {_kind(loop)}{hint}")
    for name, fn in (("callback", callback), ("progress", progress)):
        if fn is not None and not callable(fn):
            raise WrongTypeError(f"{name} must be a function or None; received {_kind(fn)}")
    if info is not None and not isinstance(info, Mapping):
        raise WrongTypeError(f"info must be a dict of metadata or None; received {_kind(info)}")
    if sign_map is None:
        return None
    try:
        S = np.asarray(sign_map, dtype=float)
    except (TypeError, ValueError):
        raise DimensionError(f"sign_map must be numbers (the diagonal of S, e.g. -1.0 or "
                             f"[-1, 1]); received {_kind(sign_map)}") from None
    if not np.all(np.isfinite(S)):
        raise DimensionError(f"sign_map must be finite numbers; received {_kind(sign_map)}")
    return S


DELAY_METHODS = ("DOP853", "RK45", "RK23")
"""Adaptive methods that can integrate a delayed coupling (explicit, with the derivative at
each accepted step, which the past's Hermite interpolation uses)."""


def _compiled(loop: Any, backend: str, callback: Callback | None,
              dynamics: str | None = None) -> Any:
    """The compiled engine for ``backend`` (on ``dynamics``), or ``None`` for the Python path."""
    if backend == "python" or (backend == "auto" and callback is not None):
        return None
    fast = compile_loop(loop, dynamics)
    if fast is None and backend == "compiled":
        raise OptionError(f"the compiled engine cannot run this simulation: "
                          f"{why_not_compiled(loop)}; use backend='python'")
    return fast
