"""Closing the loop in time: :func:`simulate` integrates a :class:`ClosedLoop`.

Two families of integrators:

- adaptive (default ``"DOP853"``, any explicit method of :mod:`scipy.integrate`): the state
  (q, v, D) is integrated in coordinates; needs joints that integrate by addition
  (revolute, prismatic). Output samples come from the method's dense output.
- fixed-step ``"rk4"`` and ``"euler"`` (semi-implicit), moving q with ``pin.integrate``.

Either way the trajectory is stored at the output rate ``dt_out`` only, never at every
internal step. A non-finite or exploding state stops the run with
:class:`~coopreach.exceptions.SimulationDiverged`, which names the time and the last finite
state and carries the trajectory computed up to there.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from scipy import integrate as sci

from ._checks import Vector, check_positive_float
from .closed_loop import ClosedLoop
from .exceptions import DimensionError, SimulationDiverged
from .integrators import FIXED_STEP_METHODS
from .trajectory import Trajectory

DEFAULT_METHOD = "DOP853"
DEFAULT_RTOL = 1e-10
DEFAULT_ATOL = 1e-12
"""Defaults measured on seed 000's 60 s run: end points within 1e-6 m of a reference run at
rtol 1e-13 (see tests/test_simulation.py and the README's accuracy table)."""
BLOWUP_LIMIT = 1e4
"""|q| [rad] or |v| [rad/s] above this is a blow-up: real arm joints stay below ~100 rad/s
and a stable closed loop stays within a few turns of its start. A higher limit only makes an
adaptive integrator resolve thousands of useless turns before it reports."""

ADAPTIVE_METHODS = {"DOP853": sci.DOP853, "RK45": sci.RK45, "RK23": sci.RK23,
                    "Radau": sci.Radau, "BDF": sci.BDF, "LSODA": sci.LSODA}
Callback = Callable[[float, Vector, Vector], Any]


def _output_times(t_final: float, dt_out: float) -> Vector:
    """Sample times 0, dt_out, ..., and t_final itself [s]."""
    n_out = int(np.floor(t_final / dt_out + 1e-9)) + 1
    t_out = np.arange(n_out) * dt_out
    if t_out[-1] < t_final - 1e-12:
        t_out = np.append(t_out, t_final)
    return t_out


def _finite(q: Vector, v: Vector) -> bool:
    return bool(np.all(np.isfinite(q)) and np.all(np.isfinite(v))
                and np.max(np.abs(q)) < BLOWUP_LIMIT and np.max(np.abs(v)) < BLOWUP_LIMIT)


def simulate(
    loop: ClosedLoop,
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
) -> Trajectory:
    """Simulate the closed loop from (q0, v0) for ``t_final`` seconds.

    Parameters
    ----------
    loop : ClosedLoop
        Arms, laws and coupling.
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
        ``"auto"`` (the compiled loop of :mod:`coopreach.fast` when it applies, else
        Python), ``"python"`` (the reference implementation) or ``"compiled"`` (required).

    Returns
    -------
    Trajectory

    Raises
    ------
    SimulationDiverged
        With ``.t``, ``.last_state`` and ``.partial`` (the trajectory up to there).
    """
    system = loop.system
    q0 = system.check_q(q0)
    v0 = system.check_v(v0, "stacked v0")
    t_final = check_positive_float(t_final, "t_final [s]")
    dt_out = check_positive_float(dt_out, "dt_out [s]")
    t_out = _output_times(t_final, dt_out)
    Q = np.full((len(t_out), system.nq), np.nan)
    Vv = np.full((len(t_out), system.nv), np.nan)
    D = np.zeros(len(t_out))
    meta = dict(info or {})
    meta.update(method=method, proof_applies=loop.proof_applies,
                proof_note=loop.proof_note, coupling=loop.coupling.kind)
    evals0 = loop.n_evaluations
    fast = _compiled(loop, backend, callback)
    meta.update(backend="compiled" if fast is not None else "python")
    if method in FIXED_STEP_METHODS:
        dt = check_positive_float(dt, "dt [s]")
        every = steps_per_sample(dt_out, dt)
        meta.update(dt=dt)
        if fast is not None:
            filled, t_bad = _run_fixed_compiled(fast, loop, q0, v0, t_out, every, dt, method,
                                                Q, Vv, D, progress)
        else:
            filled, t_bad = _run_fixed(loop, q0, v0, t_out, every, dt, method, Q, Vv, D,
                                       callback, progress)
    else:
        if not system.euclidean:
            raise DimensionError(
                f"method {method!r} integrates q in coordinates and needs revolute or prismatic "
                "joints (nq = nv); use method='rk4', which moves q with pin.integrate"
            )
        meta.update(rtol=rtol, atol=atol)
        filled, t_bad = _run_adaptive(loop, q0, v0, t_out, method, rtol, atol, Q, Vv, D, callback,
                               progress, fast)
    meta["n_evaluations"] = loop.n_evaluations - evals0
    traj = _assemble(loop, t_out[:filled], Q[:filled], Vv[:filled], D[:filled], meta, fast)
    if t_bad is not None:
        raise diverged(t_bad, Q[filled - 1], Vv[filled - 1], traj)
    return traj


def steps_per_sample(dt_out: float, dt: float) -> int:
    """Fixed steps per output sample; ``dt_out`` must be a multiple of ``dt``."""
    ratio = dt_out / dt
    if abs(ratio - round(ratio)) > 1e-9:
        raise DimensionError(f"dt_out = {dt_out} s must be a multiple of dt = {dt} s")
    return int(round(ratio))


def diverged(t_bad: float, q_last: Vector, v_last: Vector, partial: Trajectory
             ) -> SimulationDiverged:
    """The error of a run that diverged at ``t_bad`` [s], after the finite ``partial``."""
    return SimulationDiverged(
        f"simulation diverged at t = {t_bad:.6g} s (state non-finite or beyond "
        f"{BLOWUP_LIMIT:g}); last finite state at t = {partial.t[-1]:.6g} s: "
        f"q = {np.round(q_last, 6).tolist()}, v = {np.round(v_last, 6).tolist()}; "
        "check the gains (a waived gain condition voids the stability proof) or reduce dt",
        t=t_bad, last_state=(q_last.copy(), v_last.copy()), partial=partial)


def _run_fixed(loop: ClosedLoop, q: Vector, v: Vector, t_out: Vector, every: int, dt: float,
               method: str, Q: Vector, Vv: Vector, D: Vector, callback: Callback | None,
               progress: Callable[[float], Any] | None) -> tuple[int, float | None]:
    step = FIXED_STEP_METHODS[method]
    f, rate, integ = loop.acceleration, loop.dissipation_rate, loop.system.integrate
    Q[0], Vv[0] = q, v
    if callback is not None:
        callback(0.0, q, v)
    d, t = 0.0, 0.0
    last_steps, last_dt = _last_interval(t_out, every, dt)
    for i in range(1, len(t_out)):
        n_steps, h = (every, dt) if i < len(t_out) - 1 else (last_steps, last_dt)
        try:
            with np.errstate(all="ignore"):
                for _ in range(n_steps):
                    q, v, d = step(f, rate, integ, t, q, v, d, h)
                    t += h
        except DimensionError:  # the state turned non-finite inside a step
            return i, t
        t = float(t_out[i])
        if not _finite(q, v):
            return i, t
        Q[i], Vv[i], D[i] = q, v, d
        if callback is not None:
            callback(t, q, v)
        if progress is not None:
            progress(t)
    return len(t_out), None


def _last_interval(t_out: Vector, every: int, dt: float) -> tuple[int, float]:
    """Steps and step size of the last output interval (shorter when t_final is off-grid)."""
    if len(t_out) < 2:
        return every, dt
    span = float(t_out[-1] - t_out[-2])
    if abs(span - every * dt) <= 1e-12 * max(1.0, span):
        return every, dt
    steps = max(int(round(span / dt)), 1)
    return steps, span / steps


def _run_fixed_compiled(fast: Any, loop: ClosedLoop, q: Vector, v: Vector, t_out: Vector,
                        every: int, dt: float, method: str, Q: Vector, Vv: Vector, D: Vector,
                        progress: Callable[[float], Any] | None) -> tuple[int, float | None]:
    """The fixed-step run in C++ (coopreach._fastloop), in chunks for progress reports."""
    last_steps, last_dt = _last_interval(t_out, every, dt)
    n_out = len(t_out)
    chunk = max(1, (n_out - 1) // 50) if progress is not None else n_out - 1
    i0, d0 = 0, 0.0
    Q[0], Vv[0], D[0] = q, v, 0.0
    while i0 < n_out - 1:
        i1 = min(i0 + chunk, n_out - 1)
        final = i1 == n_out - 1
        filled, Qc, Vc, Dc = fast.run_fixed(
            q, v, dt, every, i1 - i0 + 1, last_dt if final else dt,
            last_steps if final else every, method == "rk4", BLOWUP_LIMIT)
        loop.n_evaluations += (4 if method == "rk4" else 1) * every * (filled - 1)
        Q[i0 + 1: i0 + filled], Vv[i0 + 1: i0 + filled] = Qc[1:filled], Vc[1:filled]
        D[i0 + 1: i0 + filled] = d0 + Dc[1:filled]
        if filled < i1 - i0 + 1:
            return i0 + filled, float(t_out[i0 + filled])
        q, v, d0 = Qc[-1].copy(), Vc[-1].copy(), d0 + float(Dc[-1])
        i0 = i1
        if progress is not None:
            progress(float(t_out[i0]))
    return n_out, None


def _run_adaptive(loop: ClosedLoop, q0: Vector, v0: Vector, t_out: Vector, method: str,
                  rtol: float, atol: float, Q: Vector, Vv: Vector, D: Vector,
                  callback: Callback | None, progress: Callable[[float], Any] | None,
                  fast: Any = None) -> tuple[int, float | None]:
    nq, nv = loop.system.nq, loop.system.nv
    f, rate = loop.acceleration, loop.dissipation_rate
    dy = np.empty(nq + nv + 1)

    if fast is not None:
        fast_rhs = fast.rhs

        def rhs(t: float, y: Vector) -> Vector:
            loop.n_evaluations += 1
            return fast_rhs(t, y)
    else:
        def rhs(t: float, y: Vector) -> Vector:
            q, v = y[:nq], y[nq: nq + nv]
            dy[:nq] = v
            dy[nq: nq + nv] = f(t, q, v)
            dy[-1] = rate(t, q, v)
            return dy.copy()

    y0 = np.concatenate([q0, v0, [0.0]])
    solver_cls = ADAPTIVE_METHODS.get(method)
    if solver_cls is None:
        raise DimensionError(f"unknown integration method {method!r}; use 'DOP853', 'RK45', "
                             f"'Radau', 'BDF', 'LSODA', 'rk4' or 'euler'")
    solver = solver_cls(rhs, 0.0, y0, t_out[-1], rtol=rtol, atol=atol)
    Q[0], Vv[0], D[0] = q0, v0, 0.0
    if callback is not None:
        callback(0.0, q0, v0)
    i = 1
    while i < len(t_out):
        t_prev = solver.t
        try:
            with np.errstate(all="ignore"):
                msg = solver.step()
        except (FloatingPointError, ValueError, OverflowError):
            msg = "failed"
        y_now = solver.y
        ok = msg is None and _finite(y_now[:nq], y_now[nq: nq + nv])
        if not ok:
            return i, float(solver.t if np.isfinite(solver.t) else t_prev)
        interp = solver.dense_output()
        while i < len(t_out) and t_out[i] <= solver.t + 1e-12:
            y = interp(t_out[i]) if t_out[i] < solver.t else y_now
            if not _finite(y[:nq], y[nq: nq + nv]):
                return i, float(t_out[i])
            Q[i], Vv[i], D[i] = y[:nq], y[nq: nq + nv], y[-1]
            if callback is not None:
                callback(float(t_out[i]), Q[i], Vv[i])
            i += 1
        if progress is not None:
            progress(float(solver.t))
        if solver.status == "finished" and i < len(t_out):
            Q[i:], Vv[i:], D[i:] = y_now[:nq], y_now[nq: nq + nv], y_now[-1]
            i = len(t_out)
    return i, None


def _compiled(loop: ClosedLoop, backend: str, callback: Callback | None) -> Any:
    """The compiled loop for ``backend``, or ``None`` for the Python path."""
    if backend not in ("auto", "python", "compiled"):
        raise DimensionError(f"backend must be 'auto', 'python' or 'compiled'; got {backend!r}")
    if backend == "python" or (backend == "auto" and callback is not None):
        return None
    from .fast import available, compile_loop

    fast = compile_loop(loop)
    if fast is None and backend == "compiled":
        why = "it was not built (no C++ compiler at install)" if not available() else \
            "this loop uses a law or joint it does not support (joint tracking)"
        raise DimensionError(f"the compiled loop cannot run this simulation: {why}; "
                             "use backend='python'")
    return fast


def _potential(law: Any, q: Vector, x: Vector) -> Vector:
    """The law's potential along samples (vectorised ``law.potential``) [J]."""
    if hasattr(law, "x_d"):
        dx = x - law.x_d
        return 0.5 * np.einsum("ni,ij,nj->n", dx, law.Kp, dx)
    e = q - law.q_d
    return 0.5 * np.einsum("ni,ij,nj->n", e, law.Kp, e)


def _coupling_storage(cpl: Any, q_left: Vector, q_right: Vector) -> Vector:
    """``Coupling.storage`` along samples [J]."""
    if cpl.kind not in ("spring", "output"):
        return np.zeros(len(q_left))
    e = q_left - cpl.S * q_right
    K = cpl.K_c if cpl.kind == "spring" else cpl.K_c @ cpl.Lambda
    return 0.5 * np.einsum("ni,ij,nj->n", e, K, e)


def _assemble(loop: ClosedLoop, t: Vector, Q: Vector, Vv: Vector, D: Vector,
              meta: dict[str, Any], fast: Any = None) -> Trajectory:
    system = loop.system
    N, k = len(t), system.task_dim
    ql, qr = system.split(Q, "q")
    vl, vr = system.split(Vv, "v")
    xl, xr = np.empty((N, k)), np.empty((N, k))
    tau = np.empty((N, system.nv))
    parts = np.empty((N, 3))
    if fast is not None and N:
        X, tau, K = fast.diagnostics(np.ascontiguousarray(Q), np.ascontiguousarray(Vv))
        xl, xr = X[:, :k].copy(), X[:, k:].copy()
        for i, (law, qi, xi) in enumerate(zip(loop.laws, (ql, qr), (xl, xr), strict=True)):
            parts[:, i] = K[:, i] + _potential(law, qi, xi)
        parts[:, 2] = _coupling_storage(loop.coupling, ql, qr)
    else:
        for j in range(N):
            xl[j], xr[j] = loop.end_points(Q[j])
            tau[j] = loop.torques(float(t[j]), Q[j], Vv[j])
            s = loop.storage(float(t[j]), Q[j], Vv[j])
            parts[j] = (s.left, s.right, s.coupling)
    taul, taur = system.split(tau, "v")
    law = loop.laws[0]
    x_d = np.asarray(getattr(law, "x_d", np.full(k, np.nan)), dtype=float).copy()
    S = meta.get("sync_sign_map")
    if S is None:
        S = loop.coupling.S if loop.coupling.kind != "none" else np.ones(system.left.nv)
    return Trajectory(
        t=t.copy(), q_left=ql.copy(), q_right=qr.copy(), v_left=vl.copy(), v_right=vr.copy(),
        tau_left=taul.copy(), tau_right=taur.copy(), x_left=xl, x_right=xr, x_d=x_d,
        storage=parts.sum(axis=1), storage_left=parts[:, 0].copy(),
        storage_right=parts[:, 1].copy(), storage_coupling=parts[:, 2].copy(),
        dissipation=D.copy(), sign_map=np.asarray(S, dtype=float).copy(), q=Q.copy(),
        info={k_: v_ for k_, v_ in meta.items() if k_ != "sync_sign_map"},
    )
