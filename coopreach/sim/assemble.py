"""Turning sampled states into a :class:`~coopreach.trajectory.Trajectory`.

End points, torques and storage along the samples come from the compiled engine's
diagnostics when it ran, else from the Python loop. The storage always comes from the terms.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.integrate import cumulative_simpson

from .._checks import Vector
from ..trajectory import Trajectory


def assemble(loop: Any, t: Vector, Q: Vector, Vv: Vector, D: Vector, meta: dict[str, Any],
             fast: Any = None, sign_map: Vector | None = None, tau_run: Vector | None = None,
             run: Any = None) -> Trajectory:
    """The trajectory of ``loop`` at samples (t, Q, V) with dissipation integral D.

    Parameters
    ----------
    sign_map : ndarray, shape (n,), optional
        S of the synchronisation error the trajectory reports (default: the loop's).
    tau_run : ndarray, shape (N, nv), optional
        Torques at the samples, computed during the run (a delayed loop's need the past).
    run : RunState, optional
        The run's state (its past and live storages; a fresh one when ``None``).
    """
    run = loop.start_run() if run is None else run
    system = loop.system
    N, k = len(t), system.task_dim
    tau = np.empty((N, system.nv))
    kinetic = potential = None
    if fast is not None and N:
        X, tau, kinetic, potential, Xdot = fast.diagnostics(np.ascontiguousarray(Q),
                                                            np.ascontiguousarray(Vv))
        xl, xr = column_copy(X[:, :k]), column_copy(X[:, k:])
    else:
        xl, xr = np.empty((N, k)), np.empty((N, k))
        for j in range(N):
            xl[j], xr[j] = loop.end_points(Q[j])
            if tau_run is None:
                tau[j] = loop.torques(float(t[j]), Q[j], Vv[j], run=run)
    if tau_run is not None:
        tau = tau_run
    supply_work = None
    if N and (loop.has_delays or loop.has_supply):
        supply_work = cumulative_work(t, loop.supply_samples(t, Q, Vv, (xl, xr), run=run))
    parts = (loop.storage_samples(t, Q, Vv, (xl, xr), kinetic, potential, run=run) if N
             else np.empty((0, 3)))
    ql, qr = system.split(Q, "q")
    vl, vr = system.split(Vv, "v")
    taul, taur = system.split(tau, "v")
    S = loop.sign_map if sign_map is None else sign_map
    if supply_work is not None:
        # V(t) + ∫ dissipation − V(0) = ∫ supply: what the delays' cross terms (or a
        # miscalibrated camera's skew stiffness) put in
        V = parts.sum(axis=1)
        meta["supply_work_J"] = float(supply_work[-1])
        meta["supply_work_max_abs_J"] = float(np.abs(supply_work).max())
        with np.errstate(invalid="ignore", over="ignore"):  # a diverged run's last samples
            meta["power_balance_with_supply_max_J"] = float(
                np.abs(V + D - V[0] - supply_work).max())
    traj = Trajectory(
        t=t.copy(), q_left=column_copy(ql), q_right=column_copy(qr), v_left=column_copy(vl),
        v_right=column_copy(vr), tau_left=column_copy(taul), tau_right=column_copy(taur),
        x_left=xl, x_right=xr,
        x_d=_target(loop, k), storage=parts.sum(axis=1), storage_left=parts[:, 0].copy(),
        storage_right=parts[:, 1].copy(), storage_coupling=parts[:, 2].copy(),
        dissipation=D.copy(), sign_map=np.asarray(S, dtype=float).copy(), q=Q.copy(),
        info=meta)
    if fast is not None and N:  # J(q) v at the samples, for the natural-motion measures
        traj.remember_end_point_velocities(system, column_copy(Xdot[:, :k]),
                                           column_copy(Xdot[:, k:]))
    return traj


def column_copy(block: Vector) -> Vector:
    """A new C-ordered array of the numbers of ``block``, a block of columns (N, w).

    Bytes for bytes ``block.copy()``. For float rows whose w numbers are adjacent (a slice
    of columns of a C-ordered array) each row moves as one w-double item: numpy's copy of
    an (N, 2) slice of an (N, 4) array steps through N rows of 2 (17 us for N = 6001, 3 us
    this way), and a trajectory takes ten such slices.
    """
    if (block.ndim == 2 and block.dtype == np.float64 and block.shape[0] > 1
            and block.shape[1] > 0 and block.strides[1] == block.itemsize):
        return block.view(np.dtype((np.void, block.itemsize * block.shape[1]))).copy().view(
            np.float64)
    return block.copy()


def cumulative_work(t: Vector, power: Vector) -> Vector:
    """∫₀ᵗ power (N,) [J] by Simpson's rule on the samples."""
    if len(t) < 3:
        return np.zeros(len(t))
    return cumulative_simpson(power, x=t, initial=0.0)


def _target(loop: Any, k: int) -> Vector:
    """The left arm's target x_d (k,) [m], NaN when it has none.

    Its task spring's, else the end point of its joint spring's q_d (a joint law's target).
    """
    targets = [tg for tg in (term.target() for term in loop.terms) if tg and tg[0] == 0]
    for _, name, x_d in targets:
        if name == "x_d":
            return x_d.copy()
    system = loop.system
    for _, name, q_d in targets:
        if name == "q_d" and system.euclidean:
            q = np.zeros(system.nq)
            q[system.q_slices[0]] = q_d
            return np.asarray(system.end_points(q)[0], dtype=float).copy()
    return np.full(k, np.nan)
