r"""The sampled-data driver: the plant between samples, the controller at each sample.

:func:`simulate_sampled` calls ``controller.step`` at every t_k = k T_s with the encoders'
readings of the true state (the call a robot's control thread makes), holds the returned
torque τ_h and integrates the plant M a + C v + g = τ_h + τ_plant (τ_plant: the loop's plant
terms, joint friction) over [t_k, t_{k+1}) with classical RK4 at a fixed inner step h that
divides T_s (the held torque is constant within each step, so RK4 keeps its fourth order).

Energy audit. The storage V is the continuous loop's (plant kinetic and potential energy
plus every term's storage, at the true state). Along the sampled run, exactly,

.. math::

    V(t) - V(0) + \int_0^t \sum_\text{terms} \text{dissipation}\,ds = E(t), \qquad
    E(t) = \int_0^t w^T \big(\tau_h - \tau_c(s, q, v)\big)\,ds

with τ_c the continuous controller law at the true state and w = v − v_ref the storage's
velocity: E is **the energy the controller injected**, the work of the held torque beyond
what the continuous law would have done. It is integrated with the state (same RK4 stages).
The run reports E at the end and its maximum, the storage's largest rise
max_t (V(t) − min_{s≤t} V(s)), and the residual max ``|V + D − V(0) − E|`` of the identity
(integration accuracy).

Backends. The compiled engine runs the same loop
(:func:`coopreach.sim.compiled.run_sampled_compiled`: the controller's terms and the plant's
compiled apart, the encoders' noise drawn from the same seeded stream): both paths do the
same arithmetic in the same order, so they agree to round-off (the engine sums the linear
terms into one block and runs Pinocchio's C++ rather than its Python bindings; measured
~1e-15 rad, tests/test_sampled_compiled.py checks 1e-10). A loop with a Python-only term
(Coulomb friction) runs on the Python path and says so in ``info["python_only_terms"]``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .._checks import Vector, check_positive_float
from ..budget import FIXED_STAGES, RunBudget, fixed_evaluations_message
from ..closed_loop import ClosedLoop
from ..exceptions import OptionError
from ..sampled.controller import Encoders, SampledController
from ..trajectory import Trajectory
from .common import BLOWUP_LIMIT, check_backend, finite, output_times, run_metadata
from .compiled import compile_sampled, run_sampled_compiled, why_not_sampled
from .pipeline import Cost, Outcome, RunPlan, run, sign_map_of, trajectory_of

INNER_STEP = 1e-4
"""Largest default inner RK4 step [s]: 10 steps a period at 1 kHz. The stiffest built-in
closed loops (a Panda's wrist under K_d) need h ≲ 1e-3 s; 1e-4 s leaves the plant's
integration error (∝ h⁴) far below the sampling effects under study."""
ENGINE_INT_MAX = 2**31 - 1
"""The engine counts steps per period and periods per output sample in C++ ints."""
GRID_RTOL = 1e-9
"""Relative tolerance on "T_s divides dt_out" and "h divides T_s" (round-off of 1/rate)."""


def _ratio(big: float, small: float) -> int | None:
    r = big / small
    n = int(round(r))
    return n if n >= 1 and abs(r - n) <= GRID_RTOL * max(1.0, r) else None


def check_rate(period: float, dt_out: float, t_final: float) -> tuple[int, int]:
    """(samples per output period, samples in the run); :class:`OptionError` if off-grid.

    Raises
    ------
    OptionError
        T_s does not divide ``dt_out``, or ``t_final`` is not a whole number of periods.
    """
    per_out = _ratio(dt_out, period)
    if per_out is None:
        rates = ", ".join(f"{m / dt_out:g}" for m in (1, 2, 5, 10, 20, 50, 100))
        raise OptionError(
            f"rate_hz = {1 / period:g} Hz gives T_s = {period * 1e3:.6g} ms, which does not "
            f"divide the output period dt_out = {dt_out * 1e3:.6g} ms (dt_out / T_s = "
            f"{dt_out / period:.6g}); use a rate whose period divides dt_out, e.g. {rates} Hz, "
            "or change dt_out")
    n = _ratio(t_final, period)
    if n is None:
        raise OptionError(f"t_final = {t_final:g} s is not a whole number of sampling periods "
                          f"T_s = {period:g} s; use a multiple of T_s")
    return per_out, n


def controller_of(loop: ClosedLoop, controller: SampledController | None,
                  rate_hz: float | None, computation_delay: bool = False,
                  velocity_filter_hz: float | None = None,
                  effort_limit: Any = None) -> SampledController:
    """``controller``, or one built from ``loop`` at ``rate_hz`` [Hz] (exactly one given).

    Raises
    ------
    OptionError
        Neither or both of ``controller`` and ``rate_hz``; a rate <= 0.
    """
    if (controller is None) == (rate_hz is None):
        raise OptionError("give a sampled controller or rate_hz (to build one), not both nor "
                          "neither")
    if controller is not None:
        return controller
    rate_hz = check_positive_float(rate_hz, "rate_hz [Hz]")
    return SampledController(loop, 1.0 / rate_hz, computation_delay=computation_delay,
                             velocity_filter_hz=velocity_filter_hz, effort_limit=effort_limit)


def inner_steps(period: float, dt: float | None) -> int:
    """Inner steps per sampling period: T_s / dt, or the fewest with h <= :data:`INNER_STEP`.

    Raises
    ------
    OptionError
        ``dt`` <= 0 or not dividing T_s.
    """
    if dt is None:
        return int(np.ceil(period / INNER_STEP * (1 - GRID_RTOL)))
    inner = _ratio(period, check_positive_float(dt, "dt [s]")) or 0
    if not inner:
        raise OptionError(f"the inner step dt = {dt:g} s must divide T_s = {period:g} s; use "
                          f"T_s / m, e.g. {period / max(1, int(np.ceil(period / dt))):g} s")
    return inner


def simulate_sampled(
    loop: ClosedLoop,
    q0: Any,
    v0: Any,
    t_final: float,
    *,
    controller: SampledController | None = None,
    rate_hz: float | None = None,
    computation_delay: bool = False,
    velocity_filter_hz: float | None = None,
    effort_limit: Any = None,
    encoders: Encoders | None = None,
    dt_out: float = 0.01,
    dt: float | None = None,
    info: dict[str, Any] | None = None,
    sign_map: Any = None,
    progress: Callable[[float], Any] | None = None,
    callback: Callable[[float, Vector, Vector], Any] | None = None,
    backend: str = "auto",
    max_evaluations: int | None = None,
    max_wall_s: float | None = None,
) -> Trajectory:
    """Simulate ``loop`` with its controller terms run by a sampled controller.

    The run goes through the one pipeline (:func:`coopreach.sim.pipeline.run`): its budget
    is checked before any engine is compiled or called.

    Parameters
    ----------
    loop : ClosedLoop
        Plant terms (``plant = True``) act continuously; the others form the controller.
    q0, v0 : array_like, shape (nq,), (nv,)
        Stacked start state [rad, rad/s].
    t_final : float
        Duration [s], a whole number of sampling periods.
    controller : SampledController, optional
        The controller to call (it is reset first); default: one built from ``loop`` with
        ``rate_hz``, ``computation_delay``, ``velocity_filter_hz`` and ``effort_limit``.
    rate_hz : float, optional
        1/T_s [Hz] when ``controller`` is not given.
    computation_delay, velocity_filter_hz, effort_limit :
        As for :class:`SampledController`, when ``controller`` is not given.
    encoders : Encoders, optional
        The sensors (default: exact readings).
    dt_out : float
        Output period [s]; T_s must divide it.
    dt : float, optional
        Inner RK4 step [s], dividing T_s (default: the largest T_s/m <= :data:`INNER_STEP`).
    info, sign_map, progress, callback :
        As for :func:`coopreach.simulate`.
    backend : str
        ``"auto"`` (the compiled engine when the loop compiles and no ``callback`` is given,
        else Python), ``"python"`` or ``"compiled"`` (required; with a ``callback`` it runs
        one output period per call).
    max_evaluations, max_wall_s : optional
        The run's budget (:class:`coopreach.budget.RunBudget`): its plant evaluations (4 per
        inner RK4 step) are counted before it starts, its wall time is checked as it goes.

    Returns
    -------
    Trajectory
        ``info`` holds the audit: ``sampled_injected_work_J``,
        ``sampled_injected_work_max_J``, ``storage_largest_rise_J``,
        ``power_balance_with_injection_max_J`` (see the module's docstring), ``backend``,
        and with effort limits ``clipped_samples``, ``clipped_fraction`` and ``clipped_joints``
        (:meth:`SampledController.clipping`).

    Raises
    ------
    OptionError
        Neither or both of ``controller`` and ``rate_hz``; a period that does not divide
        ``dt_out``; an inner step that does not divide T_s; an unknown backend, or
        ``"compiled"`` for a loop the engine cannot run.
    SimulationDiverged
        A non-finite or exploding state (with the partial trajectory).
    BudgetExceeded
        More evaluations than the budget (before the start), or over the wall-time budget
        (with the partial trajectory).
    """
    system = loop.system
    q, v = system.check_q(q0), system.check_v(v0, "stacked v0")
    t_final = check_positive_float(t_final, "t_final [s]")
    dt_out = check_positive_float(dt_out, "dt_out [s]")
    check_backend(backend)
    controller = controller_of(loop, controller, rate_hz, computation_delay,
                               velocity_filter_hz, effort_limit)
    T_s = controller.period
    per_out, n_samples = check_rate(T_s, dt_out, t_final)
    inner = inner_steps(T_s, dt)
    engine = SampledFreeArms(loop, controller, encoders, q, v, inner, per_out, n_samples,
                             info, sign_map, progress, callback, backend)
    return run(RunPlan("simulate_sampled", t_final, dt_out, engine,
                       sizes=[(system.nq, system.nv)], max_evaluations=max_evaluations,
                       max_wall_s=max_wall_s, cost=sampled_cost(T_s, t_final, n_samples, inner)))


def sampled_cost(period: float, t_final: float, n_samples: int, inner: int) -> Cost:
    """The plant evaluations of a sampled run (4 per inner RK4 step), counted before it starts."""
    what = (f"a sampled run at rate_hz = {1 / period:g} Hz over {t_final:g} s ({n_samples:.3g} "
            f"periods of {inner} RK4 steps)")
    need = float(n_samples) * inner * FIXED_STAGES["rk4"]
    return Cost(need, lambda limit: fixed_evaluations_message(what, need, limit))


class SampledFreeArms:
    """The pipeline's engine of :func:`simulate_sampled`: the sampled loop on the free arms.

    The controller at each sample, the plant by RK4 between samples: in Python
    (:func:`_run_python`) or on the engine (:func:`~coopreach.sim.compiled.run_sampled_compiled`).
    """

    def __init__(self, loop: ClosedLoop, controller: SampledController,
                 encoders: Encoders | None, q: Vector, v: Vector, inner: int, per_out: int,
                 n_samples: int, info: dict[str, Any] | None, sign_map: Any, progress: Any,
                 callback: Any, backend: str) -> None:
        self.loop, self.controller, self.encoders, self.q, self.v = (loop, controller,
                                                                     encoders, q, v)
        self.inner, self.per_out, self.n_samples = inner, per_out, n_samples
        self.info, self.sign_map, self.progress, self.callback = (info, sign_map, progress,
                                                                  callback)
        self.backend = backend

    def prepare(self, plan: RunPlan, budget: RunBudget | None) -> None:
        """The engine's counters' range, the sensors and controller reset, the arrays.

        Raises
        ------
        OptionError
            More periods per sample or steps per period than the engine counts; an engine
            required that cannot run the loop.
        """
        T_s, per_out, inner = self.controller.period, self.per_out, self.inner
        if per_out > ENGINE_INT_MAX or inner > ENGINE_INT_MAX:
            raise OptionError(
                f"rate_hz = {1 / T_s:g} Hz gives {per_out:.3g} controller periods per output "
                f"sample and {inner:.3g} RK4 steps per period; the engine counts at most "
                f"{ENGINE_INT_MAX:,} of either: lower rate_hz or dt_out, or raise dt")
        self.encoders = encoders = self.encoders or Encoders()
        encoders.reset()
        self.controller.reset()
        self.fasts = _compiled(self.loop, self.controller, encoders, self.backend,
                               self.callback)
        system = self.loop.system
        self.t_out = output_times(plan.t_final, plan.dt_out)
        N = len(self.t_out)
        self.Q, self.Vv = np.full((N, system.nq), np.nan), np.full((N, system.nv), np.nan)
        self.DE, self.tau_out = np.zeros((N, 2)), np.full((N, system.nv), np.nan)

    def execute(self, plan: RunPlan, budget: RunBudget | None) -> Outcome:
        """The run, on the engine or in Python."""
        if self.fasts is not None:
            filled, t_bad, why = run_sampled_compiled(
                self.fasts, self.controller, self.encoders, self.q, self.v, self.inner,
                self.per_out, self.n_samples, self.t_out, self.Q, self.Vv, self.DE,
                self.tau_out, self.progress, self.callback, BLOWUP_LIMIT, budget)
        else:
            filled, t_bad, why = _run_python(
                self.loop, self.controller, self.encoders, self.q, self.v,
                self.controller.period, self.inner, self.per_out, self.n_samples, self.Q,
                self.Vv, self.DE, self.tau_out, self.progress, self.callback, budget)
        return Outcome(filled, t_bad, why)

    def assemble(self, plan: RunPlan, outcome: Outcome) -> Trajectory:
        """The trajectory with the controller's settings and the energy audit in its info."""
        controller, encoders, fasts = self.controller, self.encoders, self.fasts
        h = controller.period / self.inner
        meta = run_metadata(self.loop, "rk4", "python" if fasts is None else "compiled",
                            self.info, dt=h)
        meta.update(sampled=True, **controller.describe(),
                    encoder_resolution_rad=encoders.resolution,
                    encoder_noise_rad=encoders.noise, encoder_seed=encoders.seed,
                    controller_steps=controller.n_steps, **controller.clipping())
        traj = trajectory_of(self.loop, self.t_out, self.Q, self.Vv, self.DE[:, 0], outcome,
                             meta, None if fasts is None else fasts[0],
                             sign_map_of(self.sign_map), self.tau_out)
        audit(traj, self.DE[:outcome.filled, 1])
        return traj


def _compiled(loop: ClosedLoop, controller: SampledController, encoders: Encoders,
              backend: str, callback: Any) -> tuple[Any, Any] | None:
    """The engine's (controller, plant) loops for ``backend``, or ``None`` for Python."""
    if backend == "python" or (backend == "auto" and callback is not None):
        return None
    why = why_not_sampled(loop, controller, encoders)
    if why is None:
        return compile_sampled(loop, controller)
    if backend == "compiled":
        raise OptionError(f"the compiled engine cannot run this sampled simulation: {why}; "
                          "use backend='python'")
    return None


def _run_python(loop: ClosedLoop, controller: SampledController, encoders: Encoders,
                q: Vector, v: Vector, T_s: float, inner: int, per_out: int, n_samples: int,
                Q: Vector, Vv: Vector, DE: Vector, tau_out: Vector, progress: Any,
                callback: Any, budget: RunBudget) -> tuple[int, float | None, str | None]:
    """The sampled run in Python: ``(filled, t_bad, why)``, filling the output arrays.

    ``why``: the budget's message when the wall time ran out (checked every period; the
    evaluations were counted before the start).
    """
    system = loop.system
    h = T_s / inner
    plant = ClosedLoop(system, [t for t in loop.terms if t.plant], enforce_theorem=False)
    refs = [(i, t) for t in loop.terms for i in (0, 1) if t.reference_velocity(i, 0.0) is not None]
    run = loop.start_run()  # the loop's rate state, this run's own

    def storage_velocity(t: float, v: Vector) -> Vector:
        w = v.copy()
        for i, term in refs:
            w[system.v_slices[i]] -= term.reference_velocity(i, t)
        return w

    def rates(t: float, q: Vector, v: Vector, tau: Vector) -> tuple[Vector, Vector]:
        a = system.forward_dynamics(q, v, tau + plant.torques(t, q, v))
        inj = float(storage_velocity(t, v) @ (tau - controller.continuous_torque(t, q, v)))
        return a, np.array([loop.dissipation_rate(t, q, v, run=run), inj])

    z = np.zeros(2)
    N = len(Q)
    integ = system.integrate
    filled, t_bad, why = N, None, None
    evaluations = 0
    with np.errstate(all="ignore"):
        for k in range(n_samples + 1):
            t = k * T_s
            if controller.visual is not None and k % controller.frames_every == 0:
                controller.visual.frame(t, *system.end_points(q))  # the true end points
            tau = controller.step(t, *encoders.read(q, v))
            if k % per_out == 0:
                i = k // per_out
                Q[i], Vv[i], DE[i] = q, v, z
                tau_out[i] = tau + plant.torques(t, q, v)
                if callback is not None:
                    callback(t, q, v)
                if progress is not None:
                    progress(t)
            if k == n_samples:
                break
            for j in range(inner):
                ts = t + j * h
                a1, r1 = rates(ts, q, v, tau)
                q2, v2 = integ(q, 0.5 * h * v), v + 0.5 * h * a1
                a2, r2 = rates(ts + 0.5 * h, q2, v2, tau)
                q3, v3 = integ(q, 0.5 * h * v2), v + 0.5 * h * a2
                a3, r3 = rates(ts + 0.5 * h, q3, v3, tau)
                q4, v4 = integ(q, h * v3), v + h * a3
                a4, r4 = rates(ts + h, q4, v4, tau)
                s = h / 6.0
                q = integ(q, s * (v + 2 * v2 + 2 * v3 + v4))
                v = v + s * (a1 + 2 * a2 + 2 * a3 + a4)
                z = z + s * (r1 + 2 * r2 + 2 * r3 + r4)
            if not finite(q, v):
                filled, t_bad = k // per_out + 1, (k + 1) * T_s
                break
            evaluations += 4 * inner
            why = budget.check(evaluations, (k + 1) * T_s)
            if why is not None:
                filled = k // per_out + 1
                break
    return filled, t_bad, why


def audit(traj: Trajectory, injected: Vector) -> None:
    """Add the sampled run's energy audit to ``traj.info`` (see the module's docstring)."""
    with np.errstate(invalid="ignore", over="ignore"):  # a diverged run's last samples
        _audit(traj, injected)


def _audit(traj: Trajectory, injected: Vector) -> None:
    V = traj.storage
    if not len(V):
        return
    traj.info["sampled_injected_work_J"] = float(injected[-1])
    traj.info["sampled_injected_work_max_J"] = float(injected.max())
    traj.info["storage_largest_rise_J"] = float(np.max(V - np.minimum.accumulate(V)))
    traj.info["power_balance_with_injection_max_J"] = float(
        np.abs(V + traj.dissipation - V[0] - injected).max())
