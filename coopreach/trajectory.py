"""The result of a simulation: a sampled trajectory that audits itself (SPEC §5).

A :class:`Trajectory` holds t, q, v, τ of both arms, the end points, the target, the
storage function and the dissipation integral, sampled at the output rate the user chose.
:meth:`Trajectory.metrics` gives final errors, settling times, synchronisation errors, the
largest storage increase and the power-balance residual. :meth:`save` writes an ``.npz``
atomically (fsynced); :func:`load_trajectory` reads it back after checking it
(:func:`coopreach.files.trajectory_file.read_trajectory_file`: keys, dtypes, shapes, sizes,
finite values, increasing t).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ._checks import Vector, row_norms
from .exceptions import WrongTypeError
from .files import strict_json
from .files.atomic import atomic_write
from .files.trajectory_file import (  # noqa: F401  (re-exported: the file format's checks)
    ARRAY_FIELDS,
    REQUIRED_FIELDS,
    TrajectoryFile,
    check_finite,
    check_sample_times,
    read_trajectory_file,
)

SETTLING_TOLERANCES_M = (1e-3, 1e-4)
"""Settling thresholds of SPEC §5: 1 mm and 0.1 mm."""


@dataclass(eq=False)
class Trajectory:
    """A sampled closed-loop trajectory of two arms.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times [s].
    q_left, q_right : ndarray, shape (N, n)
        Joint positions [rad].
    v_left, v_right : ndarray, shape (N, n)
        Joint velocities [rad/s].
    tau_left, tau_right : ndarray, shape (N, n)
        Applied joint torques τ = u + τ̄ [N·m].
    x_left, x_right : ndarray, shape (N, k)
        End points, world frame [m].
    x_d : ndarray, shape (k,)
        Common target, world frame [m] (NaN for joint-space laws).
    storage : ndarray, shape (N,)
        Total storage V = V_L + V_R + V_c [J].
    storage_left, storage_right, storage_coupling : ndarray, shape (N,)
        Its parts [J].
    dissipation : ndarray, shape (N,)
        ∫₀ᵗ (Σ vᵀK_d v + ėᵀD_cė) dt [J].
    sign_map : ndarray, shape (n,)
        S used for the synchronisation error e = q_L − S q_R.
    info : dict
        Scenario, coupling, integrator, tolerances, number of evaluations, proof status.
    """

    t: Vector
    q_left: Vector
    q_right: Vector
    v_left: Vector
    v_right: Vector
    tau_left: Vector
    tau_right: Vector
    x_left: Vector
    x_right: Vector
    x_d: Vector
    storage: Vector
    storage_left: Vector
    storage_right: Vector
    storage_coupling: Vector
    dissipation: Vector
    sign_map: Vector
    q: Vector = field(default_factory=lambda: np.zeros((0, 0)))
    info: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    # ---- the end-point velocities the engine computed with the samples -------------------
    _XDOT_CACHE = "_end_point_velocities_of"

    def remember_end_point_velocities(self, system: Any, xdot_left: Vector,
                                      xdot_right: Vector) -> None:
        """Keep J(q) v of both end points at the samples, computed by ``system``'s engine.

        :func:`coopreach.analysis.natural_motion.end_point_velocities` returns them (copies) for
        this same ``system`` instead of recomputing them sample by sample; a pickle or a copy of
        the trajectory leaves them out (they are recomputed there).
        """
        self.__dict__[self._XDOT_CACHE] = (system, xdot_left, xdot_right)

    def remembered_end_point_velocities(self, system: Any) -> tuple[Vector, Vector] | None:
        """The velocities :meth:`remember_end_point_velocities` kept for ``system``, or None."""
        kept = self.__dict__.get(self._XDOT_CACHE)
        if kept is None or kept[0] is not system or len(kept[1]) != len(self.t):
            return None
        return kept[1].copy(), kept[2].copy()

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state.pop(self._XDOT_CACHE, None)
        return state

    def __repr__(self) -> str:
        return (f"Trajectory(N={len(self)}, t=[{self.t[0]:.3g}, {self.t[-1]:.3g}] s, "
                f"n={self.q_left.shape[1]}, k={self.x_left.shape[1]})")

    # ---- derived signals -----------------------------------------------------------------
    def reach_error(self, side: str) -> Vector:
        """‖x_i − x_d‖ over time, shape (N,) [m]."""
        x = self.x_left if side == "left" else self.x_right
        return row_norms(x - self.x_d)

    def sync_error(self) -> Vector:
        """‖q_L − S q_R‖ over time, shape (N,) [rad]."""
        return row_norms(self.q_left - self.sign_map * self.q_right)

    def sync_velocity_error(self) -> Vector:
        """‖v_L − S v_R‖ over time, shape (N,) [rad/s]."""
        return row_norms(self.v_left - self.sign_map * self.v_right)

    def power_balance_residual(self) -> Vector:
        """V(t) + ∫dissipation − V(0), shape (N,) [J]; zero along exact trajectories."""
        return self.storage + self.dissipation - self.storage[0]

    def settling_time(self, side: str, tol: float) -> float:
        """First time after which ‖x_i − x_d‖ stays below ``tol`` [s]; inf if never."""
        return self._settling(self.reach_error(side), tol)

    def _settling(self, err: Vector, tol: float) -> float:
        """First time after which ``err`` (N,) stays below ``tol``; inf if never."""
        above = np.flatnonzero(err >= tol)
        if above.size == 0:
            return float(self.t[0])
        if above[-1] == len(err) - 1:
            return float("inf")
        return float(self.t[above[-1] + 1])

    def final_reach_error(self, side: str) -> float:
        """‖x_i(T) − x_d‖ [m]."""
        return float(self.reach_error(side)[-1])

    def metrics(self) -> dict[str, float]:
        """The figures of SPEC §5, with units in the keys."""
        out: dict[str, float] = {}
        for side in ("left", "right"):
            err = self.reach_error(side)
            out[f"final_error_{side}_m"] = float(err[-1])
            for tol in SETTLING_TOLERANCES_M:
                label = f"{tol * 1e3:g}mm".replace(".", "p")
                out[f"settle_time_{label}_{side}_s"] = self._settling(err, tol)
        e, de = self.sync_error(), self.sync_velocity_error()
        out["sync_error_max_rad"] = float(e.max())
        out["sync_error_integral_rad_s"] = float(np.trapezoid(e, self.t))
        out["sync_error_final_rad"] = float(e[-1])
        out["sync_velocity_error_max_rad_per_s"] = float(de.max())
        out["sync_velocity_error_integral_rad"] = float(np.trapezoid(de, self.t))
        dV = np.diff(self.storage)
        out["storage_initial_J"] = float(self.storage[0])
        out["storage_final_J"] = float(self.storage[-1])
        out["storage_max_increase_J"] = float(max(dV.max(initial=0.0), 0.0))
        out["power_balance_residual_max_J"] = float(np.abs(self.power_balance_residual()).max())
        out["peak_torque_left_Nm"] = float(np.abs(self.tau_left).max())
        out["peak_torque_right_Nm"] = float(np.abs(self.tau_right).max())
        out["t_final_s"] = float(self.t[-1])
        return out

    # ---- files -------------------------------------------------------------------------
    def arrays(self) -> dict[str, np.ndarray]:
        """Every array field by name (``info`` excluded)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "info"}

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the trajectory to ``path`` (.npz) atomically; return the path.

        The file holds every array field (``t``, ``q_left``, ``x_d``, ``storage``, ...) and
        ``info`` as a strict JSON string (NaN and ±inf written as ``null``,
        :mod:`coopreach.files.strict_json`); the scenario name is also stored as ``scenario``.
        """
        path = Path(path)
        payload = dict(self.arrays())
        payload["info_json"] = np.array(strict_json.dumps(self.info, default=_jsonable))
        payload["scenario"] = np.array(str(self.info.get("scenario", "")))
        atomic_write(path, lambda fh: np.savez_compressed(fh, **payload))
        return path


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return str(obj)


def load_trajectory(path: str | os.PathLike[str], *, max_samples: int | None = None,
                    max_bytes: int | None = None) -> Trajectory:
    """Read a trajectory written by :meth:`Trajectory.save`, checked first.

    See :func:`read_trajectory_file` for the checks and the budgets.

    Raises
    ------
    DataFileError
        If the file is unreadable or its arrays are missing, misshapen or not finite.
    BudgetExceeded
        If it holds more samples or bytes than the budgets.
    WrongTypeError
        If ``path`` is not a str or path.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise WrongTypeError(f"load_trajectory takes the path of a .npz file (str or "
                             f"pathlib.Path); received {repr(path)[:60]} ({type(path).__name__})")
    found = read_trajectory_file(path, max_samples=max_samples, max_bytes=max_bytes)
    return Trajectory(**found.arrays, info=found.info)
