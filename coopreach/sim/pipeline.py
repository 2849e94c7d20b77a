"""The one run pipeline: checks, budget, run, assemble, for every driver of :mod:`coopreach.sim`.

Each public driver (:func:`~coopreach.sim.simulate.simulate`,
:func:`~coopreach.sim.sampled.simulate_sampled`, :func:`~coopreach.sim.carry.simulate_carry`,
:func:`~coopreach.sim.mujoco_plant.simulate_mujoco`, :func:`~coopreach.sim.batch.simulate_batch`)
checks its own arguments, describes the run as a :class:`RunPlan` (its duration, the arrays it
will hold, the evaluations it will need when they are known before it starts, and the
:class:`Engine` that runs it) and hands it to :func:`run`, which does, in this order and in
this one place:

1. :func:`check_budget`: the samples and memory of every trajectory
   (:func:`coopreach.budget.check_run_size`), the evaluation and wall-time limits
   (:class:`~coopreach.budget.RunBudget`) and, for fixed-step and sampled runs, the
   evaluations counted before the start (:class:`Cost`), all before any engine is compiled
   or called;
2. ``engine.prepare``: the checks that belong to the engine, compiling it, the arrays;
3. ``engine.execute``: the run itself, its wall time checked as it goes. A signal (SIGTERM,
   Ctrl-C) reaches the Python loops between steps, the closed chain's engine between its
   chunks, and the engine's adaptive and sampled runs inside their calls (they poll it); a
   compiled fixed-step run, one C++ call bounded by its counted evaluations, does not poll;
4. ``engine.assemble``: the trajectory and its diagnostics (:func:`trajectory_of` for the
   free arms, whatever the plant);
5. :func:`finish`: a diverged run raises :class:`~coopreach.exceptions.SimulationDiverged`,
   a run stopped by its budget :class:`~coopreach.exceptions.BudgetExceeded`, both carrying
   the trajectory up to there (:func:`outcome_error`, which a batch returns instead).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from .._checks import Vector
from ..budget import RunBudget, check_run_size
from ..exceptions import BudgetExceeded, CoopreachError
from ..trajectory import Trajectory
from .assemble import assemble
from .common import diverged, over_budget


@dataclass(frozen=True)
class Cost:
    """The right-hand-side evaluations of a run, counted before it starts.

    Attributes
    ----------
    need : float
        Evaluations the run will make (a float: absurd requests are counted, not overflowed).
    refusal : callable
        ``refusal(limit) -> str``: the message of a run over ``limit`` evaluations (each
        driver words it for its own run).
    """

    need: float
    refusal: Callable[[int], str]


@dataclass
class Outcome:
    """How a run ended: the samples filled, and why it stopped early (if it did).

    Attributes
    ----------
    filled : int
        Output samples holding the run's states.
    t_bad : float or None
        Time of a divergence [s].
    why : str or None
        The budget's message, when the budget stopped the run.
    last_state : (ndarray, ndarray) or None
        The last finite (q, v) (for the divergence's message).
    """

    filled: int
    t_bad: float | None = None
    why: str | None = None
    last_state: tuple[Vector, Vector] | None = None


class Engine(Protocol):
    """What runs a plan: the plant and the engine (Python or compiled) of one driver."""

    def prepare(self, plan: RunPlan, budget: RunBudget | None) -> None:
        """Engine checks, compiling, arrays (after the budget, before the run)."""

    def execute(self, plan: RunPlan, budget: RunBudget | None) -> Outcome:
        """The run: fill the arrays, return how it ended."""

    def assemble(self, plan: RunPlan, outcome: Outcome) -> Any:
        """The result (a trajectory) of the samples filled."""


@dataclass
class RunPlan:
    """One run, its inputs checked, as :func:`run` takes it.

    Attributes
    ----------
    driver : str
        The public function the run came from (``"simulate"``, ``"simulate_sampled"``,
        ``"simulate_carry"``, ``"simulate_mujoco"``, ``"simulate_batch"``).
    t_final, dt_out : float
        Duration and output period [s], already checked > 0.
    engine : Engine
        What runs it.
    sizes : sequence of (int, int)
        (nq, nv) of each trajectory the run holds (one; a batch's, one per run or the largest).
    max_samples, max_bytes : int, optional
        The size budget (:func:`coopreach.budget.check_run_size`).
    max_evaluations, max_wall_s : optional
        The run's limits (:meth:`coopreach.budget.RunBudget.create`).
    budgeted : bool
        Whether the run has evaluation and wall-time limits (a compiled fixed-step batch has
        none: its runs are one C++ call each).
    cost : Cost or callable, optional
        The evaluations counted before the start (fixed-step and sampled runs); a callable
        ``cost() -> Cost`` is called after the size check (whose counts it may need: a run of
        1e308 s has more steps than an integer holds).
    """

    driver: str
    t_final: float
    dt_out: float
    engine: Engine
    sizes: Sequence[tuple[int, int]] = ()
    max_samples: int | None = None
    max_bytes: int | None = None
    max_evaluations: int | None = None
    max_wall_s: float | None = None
    budgeted: bool = True
    cost: Cost | Callable[[], Cost] | None = None


def check_budget(plan: RunPlan) -> RunBudget | None:
    """The run's budget, or :class:`BudgetExceeded` before anything starts.

    Checks the samples and memory of each trajectory, makes the :class:`RunBudget` (limits
    from the plan, else the environment, else the defaults) and refuses a :class:`Cost` over
    its evaluations.

    Raises
    ------
    BudgetExceeded
        Too many samples, bytes or evaluations.
    OptionError
        A limit that is not valid.
    """
    for nq, nv in plan.sizes:
        check_run_size(plan.t_final, plan.dt_out, nq, nv, max_samples=plan.max_samples,
                       max_bytes=plan.max_bytes)
    if not plan.budgeted:
        return None
    budget = RunBudget.create(plan.max_evaluations, plan.max_wall_s)
    cost = plan.cost() if callable(plan.cost) else plan.cost
    if cost is not None and cost.need > budget.max_evaluations:
        raise BudgetExceeded(cost.refusal(budget.max_evaluations))
    return budget


def run(plan: RunPlan) -> Any:
    """Run ``plan``: budget, prepare, execute, assemble, finish (see the module's docstring)."""
    budget = check_budget(plan)
    plan.engine.prepare(plan, budget)
    outcome = plan.engine.execute(plan, budget)
    return finish(outcome, plan.engine.assemble(plan, outcome))


def outcome_error(outcome: Outcome, result: Any) -> CoopreachError | None:
    """The error of a run that ended early (carrying ``result``), or ``None``."""
    if outcome.t_bad is not None:
        q, v = outcome.last_state  # type: ignore[misc]
        return diverged(outcome.t_bad, q, v, result)
    if outcome.why is not None:
        return over_budget(outcome.why, result)
    return None


def finish(outcome: Outcome, result: Any) -> Any:
    """``result``, or raise the error of a run that ended early (:func:`outcome_error`)."""
    error = outcome_error(outcome, result)
    if error is not None:
        raise error
    return result


def trajectory_of(loop: Any, t_out: Vector, Q: Vector, Vv: Vector, D: Vector,
                  outcome: Outcome, meta: dict[str, Any], fast: Any = None,
                  sign_map: Any = None, tau: Vector | None = None, run: Any = None
                  ) -> Trajectory:
    """The free arms' trajectory of the samples the run filled (any plant, any engine).

    Sets ``outcome.last_state`` to the last finite sample (for :func:`finish`).
    """
    n = outcome.filled
    outcome.last_state = (Q[n - 1], Vv[n - 1])
    return assemble(loop, t_out[:n], Q[:n], Vv[:n], D[:n], meta, fast, sign_map,
                    None if tau is None else tau[:n], run)


def sign_map_of(sign_map: Any) -> Vector | None:
    """A sign map as floats, or ``None`` (each run's own coupling's)."""
    return None if sign_map is None else np.asarray(sign_map, dtype=float)


__all__ = ["Cost", "Engine", "Outcome", "RunPlan", "check_budget", "finish", "outcome_error",
           "run", "sign_map_of", "trajectory_of"]
