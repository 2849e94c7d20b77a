r"""Running a held object: fixed-step RK4 of the closed chain, and what the run measures.

:func:`simulate_carry` integrates the chain under the cooperative controller with the
Lie-group RK4 of :func:`coopreach.carry.lie_rk4.lie_rk4_step` (RKMK4: fourth order on the
object's planar or free-flyer joint too, q moving with ``pin.integrate``), and records at
every output sample the constraint forces, the drift, the storage

.. math:: V = \underbrace{T(q, v) + P(q)}_{\text{arms and object}} + \sum_\text{terms} V_\text{term}

(the compensations' storages cancel P), the dissipated energy D = ∫ Σ dissipation dt and the
constraint power λᵀ J_c v. :class:`CarryTrajectory` audits itself: the energy balance
V(t) + D(t) − V(0) (zero when the constraint forces do no work), the internal force and the
hand forces against the statics.

When every term compiles the run is the compiled engine's (:mod:`coopreach.carry.compiled`):
the same stages and records in C++, the terms' storages added from the samples here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._checks import Matrix, Vector, check_positive_float
from ..budget import ENV_MAX_EVALUATIONS, RunBudget, check_run_size
from ..closed_loop import ClosedLoop
from ..exceptions import BudgetExceeded, OptionError, SimulationDiverged
from ..sim.common import check_backend, steps_per_sample
from ..terms.base import Samples
from .chain import ClosedChain
from .compiled import compile_chain, run_chain, why_not_chain_compiled
from .control import AbsoluteSpringDamper, Squeeze
from .lie_rk4 import lie_rk4_step

SETTLE_TOLERANCE = 1e-3
"""Object position error [m] for the settling time in the summary."""


@dataclass(frozen=True, eq=False)
class CarryTrajectory:
    """A run of two arms holding one object, sampled every ``dt_out``.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Times [s].
    q, v : ndarray, shape (N, nq), (N, nv)
        Chain configuration and velocity (arms, then object).
    hand_forces : ndarray, shape (N, 2, 6)
        Wrench of each hand (left, right) on the object, world axes at the hand point:
        force [N], moment [N·m].
    x_object : ndarray, shape (N, 3)
        The object's centre of mass, world frame [m].
    x_d : ndarray, shape (3,)
        Its target, world frame [m] (padded with the plane's constant coordinate).
    storage, dissipated : ndarray, shape (N,)
        V [J] and D = ∫ dissipation [J].
    drift_m, drift_rad : ndarray, shape (N,)
        Largest hand-to-grasp-point distance [m] and weld rotation error [rad].
    constraint_power : ndarray, shape (N,)
        λᵀ J_c v [W].
    squeeze : ndarray, shape (N,)
        Measured internal force along the hands' line, ½ (f_L − f_R)·û [N] (> 0: compressed).
    squeeze_command : float
        The commanded squeeze [N].
    info : dict
        Run settings (step, gains, object) for the summary.
    """

    t: Vector
    q: Matrix
    v: Matrix
    hand_forces: Vector
    x_object: Matrix
    x_d: Vector
    storage: Vector
    dissipated: Vector
    drift_m: Vector
    drift_rad: Vector
    constraint_power: Vector
    squeeze: Vector
    squeeze_command: float
    info: dict[str, Any] = field(default_factory=dict)

    def energy_balance_residual(self) -> Vector:
        """V(t) + D(t) − V(0) [J]: zero when the constraint forces do no work."""
        return self.storage + self.dissipated - self.storage[0]

    def object_error(self) -> Vector:
        """‖x_object − x_d‖ over time [m]."""
        return np.linalg.norm(self.x_object - self.x_d, axis=1)

    def settle_time(self, tol: float = SETTLE_TOLERANCE) -> float:
        """First time after which the object error stays below ``tol`` [s] (nan if never)."""
        err = self.object_error()
        above = np.nonzero(err >= tol)[0]
        if len(above) == 0:
            return float(self.t[0])
        return float(self.t[above[-1] + 1]) if above[-1] + 1 < len(self.t) else float("nan")

    def metrics(self) -> dict[str, float]:
        """The run's summary, units in the keys."""
        rise = np.diff(self.storage)
        scale = max(1.0, float(np.abs(self.storage).max()))
        return dict(
            constraint_drift_max_m=float(self.drift_m.max()),
            constraint_drift_max_rad=float(self.drift_rad.max()),
            object_final_error_m=float(self.object_error()[-1]),
            object_settle_time_1mm_s=self.settle_time(),
            energy_balance_residual_J=float(np.abs(self.energy_balance_residual()).max()),
            energy_balance_residual_over_V=float(
                np.abs(self.energy_balance_residual()).max() / scale),
            constraint_power_max_W=float(np.abs(self.constraint_power).max()),
            storage_initial_J=float(self.storage[0]),
            storage_final_J=float(self.storage[-1]),
            storage_max_increase_J=float(max(0.0, rise.max())) if len(rise) else 0.0,
            internal_force_command_N=float(self.squeeze_command),
            internal_force_final_N=float(self.squeeze[-1]),
            internal_force_error_final_N=float(abs(self.squeeze[-1] - self.squeeze_command)),
            hand_force_peak_N=float(np.linalg.norm(self.hand_forces[:, :, :3], axis=2).max()),
            **{k: float(v) for k, v in self.info.items() if isinstance(v, (int, float))},
        )


def _skew(r: Matrix) -> Matrix:
    """[r]× of each row of r (N, 3): (N, 3, 3)."""
    out = np.zeros((len(r), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -r[:, 2], r[:, 1], -r[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = r[:, 2], -r[:, 1], r[:, 0]
    return out


def _grasp_matrices(r_left: Matrix, r_right: Matrix, weld: bool) -> Matrix:
    """W (N, 6, 12 or 6): the hands' wrenches (at the hands) to the object's at its centre.

    For N pairs of hand-to-centre offsets (N, 3) [m].
    """
    N, n = len(r_left), 6 if weld else 3
    W = np.zeros((N, 6, 2 * n))
    for i, r in enumerate((r_left, r_right)):
        W[:, :3, i * n:i * n + 3] = np.eye(3)
        W[:, 3:, i * n:i * n + 3] = _skew(r)
        if weld:
            W[:, 3:, i * n + 3:i * n + 6] = np.eye(3)
    return W


def internal_wrench_samples(hands: Matrix, x_hands: Matrix, centre: Matrix, weld: bool
                            ) -> Matrix:
    r""":func:`internal_wrench` at N samples at once.

    ``hands`` (N, 2, 6) are the wrenches of each hand on the object, ``x_hands`` (N, 2, 3)
    the hand points and ``centre`` (N, 3) the object's centre [m]; returns (N, 12) for
    welds, (N, 6) for pins.
    """
    hands, x_hands = np.asarray(hands, dtype=float), np.asarray(x_hands, dtype=float)
    centre = np.asarray(centre, dtype=float)
    W = _grasp_matrices(x_hands[:, 0] - centre, x_hands[:, 1] - centre, weld)
    h = hands.reshape(len(hands), 12) if weld else hands[:, :, :3].reshape(len(hands), 6)
    return h - np.einsum("nij,nj->ni", np.linalg.pinv(W), np.einsum("nij,nj->ni", W, h))


def internal_wrench(hands: tuple[Vector, Vector], x_hands: tuple[Vector, Vector],
                    centre: Vector, weld: bool) -> Vector:
    r"""h_int = (I − W⁺W) h: the part of the hands' wrenches that leaves the object at rest.

    ``hands`` are the wrenches (6,) of each hand on the object (world axes, at the hand);
    returns (12,) for welds, (6,) (forces only) for pins. W⁺W projects in the Euclidean
    metric of the stacked N and N·m entries (Caccavale et al. 2008, SPEC §6.4).
    """
    return internal_wrench_samples(np.asarray(hands, dtype=float)[None],
                                   np.asarray(x_hands, dtype=float)[None],
                                   np.asarray(centre, dtype=float)[None], weld)[0]


def squeeze_samples(hands: Matrix, x_hands: Matrix, centre: Matrix, weld: bool) -> Vector:
    """½ (f_L,int − f_R,int)·û [N] at N samples (shapes as :func:`internal_wrench_samples`)."""
    h_int = internal_wrench_samples(hands, x_hands, centre, weld)
    n = 6 if weld else 3
    r = np.asarray(x_hands, dtype=float)[:, 1] - np.asarray(x_hands, dtype=float)[:, 0]
    u = r / np.linalg.norm(r, axis=1, keepdims=True)
    return 0.5 * np.einsum("ni,ni->n", h_int[:, :3] - h_int[:, n:n + 3], u)


def squeeze_of(hands: tuple[Vector, Vector], x_hands: tuple[Vector, Vector],
               centre: Vector, weld: bool) -> float:
    """½ (f_L,int − f_R,int)·û [N]: the internal force along the hands' line (> 0 squeezes)."""
    return float(squeeze_samples(np.asarray(hands, dtype=float)[None],
                                 np.asarray(x_hands, dtype=float)[None],
                                 np.asarray(centre, dtype=float)[None], weld)[0])


def static_hand_forces(mass: float, gravity: Vector, u: Vector, squeeze: float
                       ) -> tuple[Vector, Vector]:
    """The statics of a symmetric hold: f_L = −½ m g + s û, f_R = −½ m g − s û [N].

    With grasp points symmetric about the centre of mass, the weight splits equally and the
    moments balance with no hand moment; the split along û is the commanded squeeze s.
    """
    half = -0.5 * mass * np.asarray(gravity, dtype=float)
    return half + squeeze * u, half - squeeze * u


def statics_error(chain: ClosedChain, q: Vector, hand_forces: tuple[Vector, Vector],
                  squeeze: float) -> float:
    """Largest deviation of the hands' wrenches from the statics of a symmetric hold.

    The expected forces are :func:`static_hand_forces` with û the object's grasp axis at q
    (world frame), the expected moments zero; ``hand_forces`` are the (6,) wrenches of each
    hand on the object (:meth:`ClosedChain.hand_forces_world`). Returns the largest entry of
    the difference [N for forces, N·m for moments].
    """
    obj = chain.object
    axis = chain.object_placement(q).rotation @ (obj.grasp_right - obj.grasp_left)
    expected = static_hand_forces(obj.mass, chain.gravity, axis / np.linalg.norm(axis),
                                  squeeze)
    return max(max(float(np.abs(np.asarray(f[:3]) - e).max()),
                   float(np.abs(np.asarray(f[3:])).max()))
               for f, e in zip(hand_forces, expected, strict=True))


class _Evaluator:
    """(t, q, v) -> a and the dissipation rate, one controller state per evaluation."""

    def __init__(self, chain: ClosedChain, loop: ClosedLoop) -> None:
        self.chain, self.loop = chain, loop
        self._dissipative = [t for t in loop.terms if hasattr(t, "dissipation")]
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
        return self.chain.acceleration(q, v, tau)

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

    The run is the compiled engine's (:mod:`coopreach.carry.compiled`) when every term of
    ``loop`` compiles, else the Python loop below; both take the same RK4 stages and record
    the same quantities, and agree to round-off (``tests/test_carry_compiled.py``).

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
    check_run_size(t_final, every * dt, chain.nq, chain.nv)
    budget = RunBudget.create(max_evaluations, max_wall_s)
    n_out = int(round(t_final / (every * dt))) + 1
    evals = 4 * every * (n_out - 1)
    if evals > budget.max_evaluations:
        raise BudgetExceeded(
            f"RK4 at dt = {dt:g} s over {t_final:g} s needs {evals} evaluations of the closed "
            f"chain, over the budget of {budget.max_evaluations}; raise max_evaluations= (or "
            f"${ENV_MAX_EVALUATIONS}), shorten the run or lengthen dt")
    why = None if check_backend(backend) == "python" else why_not_chain_compiled(chain, loop)
    if backend == "compiled" and why is not None:
        raise OptionError(f"the compiled engine cannot run this closed chain: {why}; use "
                          "backend='python'")
    if why is None and backend != "python":
        def guarded(t: float) -> None:  # between the engine's chunks: the wall-time budget
            if progress is not None:
                progress(t)
            if (why_stop := budget.check(0, t)) is not None:
                raise BudgetExceeded(why_stop)

        return _simulate_compiled(chain, loop, q, v, dt, every, n_out, guarded, info)
    ev = _Evaluator(chain, loop)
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
                n_evaluations=chain.n_evaluations, backend="python")
    if why is not None:
        meta["compiled_fallback"] = why
    meta.update(info or {})
    arr = {k: np.array(val) for k, val in cols.items()}
    return CarryTrajectory(arr["t"], arr["q"], arr["v"], arr["F"], arr["x"], x_d3.copy(),
                           arr["V"], arr["D"], arr["dm"], arr["dr"], arr["P"], arr["s"],
                           float(squeeze_cmd), meta)


def _simulate_compiled(chain: ClosedChain, loop: ClosedLoop, q: Vector, v: Vector, dt: float,
                       every: int, n_out: int, progress: Callable[[float], Any] | None,
                       info: dict[str, Any] | None) -> CarryTrajectory:
    """:func:`simulate_carry` on the compiled engine (same stages, same records)."""
    fast = compile_chain(chain, loop)
    run = run_chain(fast, q, v, dt, every, n_out, progress)
    chain.n_evaluations += int(fast.evaluations)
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
                baumgarte_Kd_per_s=chain.gains.Kd, n_evaluations=chain.n_evaluations,
                backend="compiled")
    meta.update(info or {})
    return CarryTrajectory(t, Q.copy(), Vv.copy(), F.copy(), run["Xo"].copy(), x_d3, V,
                           run["D"].copy(), run["drift"][:, 0].copy(),
                           run["drift"][:, 1].copy(), run["power"].copy(), squeeze,
                           float(squeeze_cmd), meta)
