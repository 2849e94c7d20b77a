r"""Running a held object: fixed-step RK4 of the closed chain, and what the run measures.

:func:`simulate_carry` integrates the chain under the cooperative controller with the
Lie-group RK4 of :func:`coopreach.carry.lie_rk4.lie_rk4_step` (RKMK4: fourth order on the
object's planar or free-flyer joint too, q moving with ``pin.integrate``), and records at
every output sample the constraint forces, the drift, the storage

.. math:: V = \underbrace{T(q, v) + P(q)}_{\text{arms and object}} + \sum_\text{terms} V_\text{term}

(the compensations' storages cancel P), the dissipated energy D = ∫ Σ dissipation dt and the
constraint power λᵀ J_c v. :class:`~coopreach.carry.trajectory.CarryTrajectory` audits
itself: the energy balance V(t) + D(t) − V(0) (zero when the constraint forces do no work),
the internal force and the hand forces against the statics.

When every term compiles the run is the compiled engine's (:mod:`coopreach.sim.carry_engine`):
the same stages and records in C++, the terms' storages added from the samples here.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from .._checks import Vector, check_positive_float
from ..budget import ENV_MAX_EVALUATIONS, RunBudget
from ..carry.chain import ChainRun, ClosedChain
from ..carry.control import AbsoluteSpringDamper, Squeeze
from ..carry.lie_rk4 import lie_rk4_step
from ..carry.trajectory import (  # noqa: F401  (coopreach.carry.simulate's names, kept)
    SETTLE_TOLERANCE,
    CarryTrajectory,
    internal_wrench,
    internal_wrench_samples,
    squeeze_of,
    squeeze_samples,
    static_hand_forces,
    statics_error,
)
from ..closed_loop import ClosedLoop
from ..exceptions import BudgetExceeded, OptionError, SimulationDiverged
from ..terms.base import Samples, Term
from .carry_engine import compile_chain, run_chain, why_not_chain_compiled
from .common import check_backend, steps_per_sample
from .pipeline import Cost, Outcome, RunPlan, run


class _Evaluator:
    """(t, q, v) -> a and the dissipation rate, one controller state per evaluation."""

    def __init__(self, chain: ClosedChain, loop: ClosedLoop, run: ChainRun | None = None
                 ) -> None:
        self.chain, self.loop = chain, loop
        self.run = chain.start_run() if run is None else run
        self._dissipative = [t for t in loop.terms if type(t).dissipation is not Term.dissipation]
        self._last: tuple[float, int] | None = None
        self._rate = 0.0

    def acceleration(self, t: float, q: Vector, v: Vector) -> Vector:
        qa, va = q[: self.chain.nq_arms], v[: self.chain.nv_arms]
        s = self.loop.state(t, qa, va)
        tau = np.zeros(self.chain.nv_arms)
        for term in self.loop.terms:
            term.add_torque(s, tau)
        self._rate = float(sum(term.dissipation(s) for term in self._dissipative))
        self._last = (t, id(v))
        return self.chain.acceleration(q, v, tau, run=self.run)

    def rate(self, t: float, q: Vector, v: Vector) -> float:
        if self._last != (t, id(v)):
            self.acceleration(t, q, v)
        return self._rate

    def storage(self, t: float, q: Vector, v: Vector) -> float:
        qa, va = q[: self.chain.nq_arms], v[: self.chain.nv_arms]
        s = self.loop.state(t, qa, va, everything=True)
        return self.chain.mechanical_energy(q, v) + sum(term.storage(s)
                                                        for term in self.loop.terms)


def simulate_carry(chain: ClosedChain, loop: ClosedLoop, q0: Any, v0: Any, t_final: float, *,
                   dt: float = 1e-3, dt_out: float = 0.01,
                   progress: Callable[[float], Any] | None = None,
                   info: dict[str, Any] | None = None, backend: str = "auto",
                   max_evaluations: int | None = None, max_wall_s: float | None = None
                   ) -> CarryTrajectory:
    """Simulate the held object for ``t_final`` seconds with fixed-step Lie-group RK4.

    The run is the compiled engine's (:mod:`coopreach.sim.carry_engine`) when every term of
    ``loop`` compiles, else the Python loop below; both take the same RK4 stages and record
    the same quantities, and agree to round-off (``tests/test_carry_compiled.py``). The run goes
    through the one pipeline (:func:`coopreach.sim.pipeline.run`): its budget is checked
    before any engine is compiled or called.

    Parameters
    ----------
    chain : ClosedChain
        Arms, object and constraints.
    loop : ClosedLoop
        The controller on the arms (:func:`~coopreach.carry.control.carry_loop`).
    q0, v0 : array_like, shape (nq,), (nv,)
        Chain state (from :meth:`ClosedChain.grasp`); v0 must satisfy J_c v0 = 0.
    t_final, dt, dt_out : float
        Duration, RK4 step and output period [s]; ``dt_out`` a multiple of ``dt``.
    backend : str
        ``"auto"`` (compiled when every term compiles, else Python: ``info`` says why),
        ``"compiled"`` or ``"python"``.
    max_evaluations, max_wall_s : optional
        The run's budget (:class:`~coopreach.budget.RunBudget`: the arguments, else the
        environment, else the defaults): the RK4 evaluations are counted before the run
        starts, and its wall time is checked at every sample (Python) or between the
        engine's 50 chunks (compiled).

    Raises
    ------
    BudgetExceeded
        A run longer than its budget of samples, evaluations or (Python loop) wall time.
    SimulationDiverged
        A non-finite state.
    OptionError
        An unknown ``backend``, or ``"compiled"`` for a loop that does not compile.
    """
    q = chain.check_q(q0).copy()
    v = chain.check_v(v0).copy()
    t_final = check_positive_float(t_final, "t_final [s]")
    dt = check_positive_float(dt, "dt [s]")
    every = steps_per_sample(check_positive_float(dt_out, "dt_out [s]"), dt)
    engine = ChainEngine(chain, loop, q, v, dt, every, progress, info, backend)
    return run(RunPlan("simulate_carry", t_final, every * dt, engine,
                       sizes=[(chain.nq, chain.nv)], max_evaluations=max_evaluations,
                       max_wall_s=max_wall_s, cost=partial(_chain_cost, dt, t_final, every)))


def _samples(t_final: float, every: int, dt: float) -> int:
    """Output samples of a chain run of ``t_final`` s sampled every ``every`` steps of dt."""
    return int(round(t_final / (every * dt))) + 1


def _chain_cost(dt: float, t_final: float, every: int) -> Cost:
    """The RK4 evaluations of the closed chain, with the message refusing them."""
    evals = 4 * every * (_samples(t_final, every, dt) - 1)

    def refusal(limit: int) -> str:
        return (f"RK4 at dt = {dt:g} s over {t_final:g} s needs {evals} evaluations of the "
                f"closed chain, over the budget of {limit}; raise max_evaluations= (or "
                f"${ENV_MAX_EVALUATIONS}), shorten the run or lengthen dt")

    return Cost(evals, refusal)


class ChainEngine:
    """The pipeline's engine of :func:`simulate_carry`: the closed chain, Python or compiled.

    Its errors are its own (a divergence without a partial trajectory, the wall-time budget
    raised between samples), raised as the run goes; :meth:`execute` returns the finished
    trajectory.
    """

    def __init__(self, chain: ClosedChain, loop: ClosedLoop, q: Vector, v: Vector, dt: float,
                 every: int, progress: Callable[[float], Any] | None,
                 info: dict[str, Any] | None, backend: str) -> None:
        self.chain, self.loop, self.q, self.v = chain, loop, q, v
        self.dt, self.every = dt, every
        self.progress, self.info, self.backend = progress, info, backend

    def prepare(self, plan: RunPlan, budget: RunBudget | None) -> None:
        """Which engine runs the chain, and the run's state.

        Raises
        ------
        OptionError
            An unknown ``backend``, or ``"compiled"`` for a loop that does not compile.
        """
        backend = self.backend
        why = None if check_backend(backend) == "python" else why_not_chain_compiled(
            self.chain, self.loop)
        if backend == "compiled" and why is not None:
            raise OptionError(f"the compiled engine cannot run this closed chain: {why}; use "
                              "backend='python'")
        self.why, self.compiled = why, why is None and backend != "python"
        self.run = self.chain.start_run()
        self.n_out = _samples(plan.t_final, self.every, self.dt)

    def execute(self, plan: RunPlan, budget: RunBudget | None) -> Outcome:
        """The run (its trajectory kept for :meth:`assemble`)."""
        assert budget is not None
        progress = self.progress
        if self.compiled:
            def guarded(t: float) -> None:  # between the engine's chunks: the wall budget
                if progress is not None:
                    progress(t)
                if (why_stop := budget.check(0, t)) is not None:
                    raise BudgetExceeded(why_stop)

            self.traj = _simulate_compiled(self.chain, self.loop, self.q, self.v, self.dt,
                                           self.every, self.n_out, guarded, self.info,
                                           self.run)
        else:
            self.traj = _simulate_python(self.chain, self.loop, self.q, self.v, self.dt,
                                         self.every, self.n_out, progress, self.info, budget,
                                         self.why, self.run)
        return Outcome(self.n_out)

    def assemble(self, plan: RunPlan, outcome: Outcome) -> CarryTrajectory:
        """The trajectory the run recorded."""
        return self.traj


def _simulate_python(chain: ClosedChain, loop: ClosedLoop, q: Vector, v: Vector, dt: float,
                     every: int, n_out: int, progress: Callable[[float], Any] | None,
                     info: dict[str, Any] | None, budget: RunBudget, why: str | None,
                     run: ChainRun) -> CarryTrajectory:
    """:func:`simulate_carry` in Python: Lie-group RK4 steps, the records at each sample."""
    ev = _Evaluator(chain, loop, run)
    x_d3 = np.zeros(3)
    target = next((t for t in loop.terms if isinstance(t, AbsoluteSpringDamper)), None)
    squeeze_cmd = sum(t.force for t in loop.terms if isinstance(t, Squeeze))
    if target is not None:
        x_d3[: len(target.x_d)] = target.x_d
    cols = {k: [] for k in ("t", "q", "v", "F", "x", "V", "D", "dm", "dr", "P", "s")}
    weld = not chain.planar
    D = 0.0
    t = 0.0
    for j in range(n_out):
        if j:
            for _ in range(every):
                q, v, D = lie_rk4_step(ev.acceleration, ev.rate, chain.model, t, q, v, D, dt)
                t += dt
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
                raise SimulationDiverged(f"the closed chain diverged at t = {t:.3f} s; "
                                         "lower dt or the gains", t=t,
                                         last_state=(cols["q"][-1], cols["v"][-1]))
        if progress is not None:
            progress(t)
        if (why_stop := budget.check(0, t)) is not None:
            raise BudgetExceeded(why_stop)
        ev.acceleration(t, q, v)  # λ at this sample
        forces = chain.hand_forces_world(q)
        pin_data = chain.data
        x_hands = tuple(np.array((pin_data.oMi[cm.joint1_id] * cm.joint1_placement).translation)
                        for cm in chain.constraint_models)
        centre = chain.object_placement(q).translation.copy()
        power = chain.constraint_power(v)
        dm, dr = chain.drift(q)
        if target is not None and target.x_d.shape[0] == 2:
            x_d3[2] = centre[2]
        cols["t"].append(t)
        cols["q"].append(q.copy())
        cols["v"].append(v.copy())
        cols["F"].append(np.array(forces))
        cols["x"].append(centre)
        cols["V"].append(ev.storage(t, q, v))
        cols["D"].append(D)
        cols["dm"].append(dm)
        cols["dr"].append(dr)
        cols["P"].append(power)
        cols["s"].append(squeeze_of(forces, x_hands, centre, weld))  # type: ignore[arg-type]
    meta = dict(dt_s=dt, dt_out_s=every * dt, t_final_s=t, object_mass_kg=chain.object.mass,
                baumgarte_Kp_per_s2=chain.gains.Kp, baumgarte_Kd_per_s=chain.gains.Kd,
                n_evaluations=run.n_evaluations, backend="python")
    if why is not None:
        meta["compiled_fallback"] = why
    meta.update(info or {})
    arr = {k: np.array(val) for k, val in cols.items()}
    return CarryTrajectory(arr["t"], arr["q"], arr["v"], arr["F"], arr["x"], x_d3.copy(),
                           arr["V"], arr["D"], arr["dm"], arr["dr"], arr["P"], arr["s"],
                           float(squeeze_cmd), meta)


def _simulate_compiled(chain: ClosedChain, loop: ClosedLoop, q: Vector, v: Vector, dt: float,
                       every: int, n_out: int, progress: Callable[[float], Any] | None,
                       info: dict[str, Any] | None, state: ChainRun) -> CarryTrajectory:
    """:func:`simulate_carry` on the compiled engine (same stages, same records)."""
    fast = compile_chain(chain, loop)
    run = run_chain(fast, q, v, dt, every, n_out, progress)
    state.n_evaluations += int(fast.evaluations)
    N = run["filled"]
    # the sample times as the Python loop accumulates them (t += dt per step)
    t = np.concatenate([[0.0], np.cumsum(np.full((n_out - 1) * every, dt))[every - 1::every]])
    if N < n_out:
        raise SimulationDiverged(f"the closed chain diverged at t = {t[N]:.3f} s; lower dt or "
                                 "the gains", t=float(t[N]),
                                 last_state=(run["Q"][N - 1].copy(), run["V"][N - 1].copy()))
    t = t[:N]
    Q, Vv = run["Q"], run["V"]
    k, system = loop.system.task_dim, loop.system
    X = run["X"]
    xl, xr = X[:, :k].copy(), X[:, 3:3 + k].copy()
    potential = np.zeros((N, 2)) if system.planar else run["potential"]
    Qa, Va = Q[:, : chain.nq_arms], Vv[:, : chain.nv_arms]
    samples = Samples(t, Qa, Va, (xl, xr), system,
                      lambda j: loop.state(float(t[j]), Qa[j], Va[j], everything=True),
                      potential)
    V = run["E"] + sum((term.storage_samples(samples) for term in loop.terms), np.zeros(N))
    F = run["F"].reshape(N, 2, 6)
    weld = not chain.planar
    squeeze = squeeze_samples(F, X.reshape(N, 2, 3), run["Xo"], weld)
    x_d3 = np.zeros(3)
    target = next((t for t in loop.terms if isinstance(t, AbsoluteSpringDamper)), None)
    if target is not None:
        x_d3[: len(target.x_d)] = target.x_d
        if target.x_d.shape[0] == 2:
            x_d3[2] = run["Xo"][-1, 2]
    squeeze_cmd = sum(t.force for t in loop.terms if isinstance(t, Squeeze))
    meta = dict(dt_s=dt, dt_out_s=every * dt, t_final_s=float(t[-1]),
                object_mass_kg=chain.object.mass, baumgarte_Kp_per_s2=chain.gains.Kp,
                baumgarte_Kd_per_s=chain.gains.Kd, n_evaluations=state.n_evaluations,
                backend="compiled")
    meta.update(info or {})
    return CarryTrajectory(t, Q.copy(), Vv.copy(), F.copy(), run["Xo"].copy(), x_d3, V,
                           run["D"].copy(), run["drift"][:, 0].copy(),
                           run["drift"][:, 1].copy(), run["power"].copy(), squeeze,
                           float(squeeze_cmd), meta)
