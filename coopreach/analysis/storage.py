r"""Storage functions evaluated along a trajectory, beyond the V stored with it.

Redundant arms (001-eq9..12): with K_p = k_p I and J⁺ the pseudo-inverse of the end-point
Jacobian,

.. math:: W_i = V_i + \alpha \sqrt{k_p}\, \Delta x_i^T (J_i^+)^T M_i \dot q_i .

The deck claims W ≥ 0 for small α and dW/dt ≤ −γ(α) W. These are claims to measure:
:func:`redundant_storage` computes W along a run and :func:`decay_rate` fits γ.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._checks import Vector
from ..exceptions import GainError


def redundant_storage(system: Any, traj: Any, kp: float, alpha: float
                      ) -> tuple[Vector, Vector]:
    """W_L(t) and W_R(t) along ``traj`` [J], each shape (N,).

    Parameters
    ----------
    system : DualArm
        The arms of the run.
    traj : Trajectory
        The run (``storage_left`` / ``storage_right`` hold V_i).
    kp : float
        Isotropic task stiffness k_p [N/m].
    alpha : float
        The deck's small positive constant α.
    """
    if kp <= 0 or alpha < 0:
        raise GainError(f"need k_p > 0 and alpha >= 0; received k_p = {kp}, alpha = {alpha}")
    out = []
    for arm, q, v, x, V in ((system.left, traj.q_left, traj.v_left, traj.x_left,
                             traj.storage_left),
                            (system.right, traj.q_right, traj.v_right, traj.x_right,
                             traj.storage_right)):
        cross = np.empty(len(traj.t))
        for j in range(len(traj.t)):
            J = arm.jacobian(q[j])
            M = arm.mass_matrix(q[j])
            cross[j] = (x[j] - traj.x_d) @ np.linalg.pinv(J).T @ M @ v[j]
        out.append(V + alpha * np.sqrt(kp) * cross)
    return out[0], out[1]


def decay_rate(t: Vector, W: Vector, floor: float = 1e-12) -> float:
    """Least-squares γ of W(t) ≈ W(0) e^{−γ t} over the samples where W > ``floor`` [1/s]."""
    mask = W > floor
    if mask.sum() < 3:
        return float("nan")
    slope = np.polyfit(t[mask], np.log(W[mask]), 1)[0]
    return float(-slope)
