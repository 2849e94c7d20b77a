"""Joint-limit violations and peak torques of a run, against the URDF's limits."""

from __future__ import annotations

from typing import Any

import numpy as np


def limit_report(system: Any, traj: Any) -> dict[str, Any]:
    """Per arm: the largest joint-limit violation [rad] and peak ``|τ|`` / effort limit.

    Returns
    -------
    dict
        ``joint_limit_violation_{side}_rad`` (0 when the limits hold),
        ``joints_violating_{side}`` (names), ``peak_torque_{side}_Nm`` (per joint list),
        ``effort_limit_{side}_Nm`` and ``peak_torque_ratio_{side}`` (max over joints).
    """
    out: dict[str, Any] = {}
    for side, arm, q, tau in (("left", system.left, traj.q_left, traj.tau_left),
                              ("right", system.right, traj.q_right, traj.tau_right)):
        lo = np.asarray(arm.model.lowerPositionLimit, dtype=float)
        hi = np.asarray(arm.model.upperPositionLimit, dtype=float)
        over = np.maximum(q - hi, 0.0) + np.maximum(lo - q, 0.0)
        worst = over.max(axis=0)
        names = [arm.model.names[j] for j in range(1, arm.model.njoints)]
        peak = np.abs(tau).max(axis=0)
        limit = np.asarray(arm.effort_limit, dtype=float)
        ratio = np.where(limit > 0, peak / np.where(limit > 0, limit, 1.0), np.inf)
        out[f"joint_limit_violation_{side}_rad"] = float(worst.max())
        out[f"joints_violating_{side}"] = [n for n, w in zip(names, worst, strict=True)
                                           if w > 0]
        out[f"peak_torque_{side}_Nm"] = peak.round(4).tolist()
        out[f"effort_limit_{side}_Nm"] = limit.tolist()
        out[f"peak_torque_ratio_{side}"] = float(ratio.max())
    return out
