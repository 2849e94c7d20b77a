r"""The samples of a team's run, its audit and its measures.

:class:`TeamTrajectory` holds the stacked arrays and each arm's view of them (``q_arm0`` …
``q_arm{N−1}``, the same for v and x, shape (samples, n_i)), the storage V by part (each
arm, then the coupling), the dissipation integral, the Krasovskii functional of the delayed
springs (:mod:`coopreach.team.conditions`) and the delays' supply. Its measures:

- the **disagreement**: max over the edges of ‖q_i − S_ij q_j‖ at each sample [rad];
- each arm's **reach error** ‖x_i − x_d,i‖ [m] (NaN for an arm without a task target);
- the audit: the largest rise of W = V + Σ W_ij (0 when the graph's condition holds, to
  integration accuracy) and the power balance V(t) + ∫ dissipation − V(0) − ∫ supply.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._checks import Vector
from .conditions import largest_rise


@dataclass(eq=False)
class TeamTrajectory:
    """A team's run at its output samples.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times [s].
    q, v, tau : ndarray, shape (N, nq), (N, nv), (N, nv)
        Stacked state [rad, rad/s] and torques [N·m], arm order.
    x : tuple of ndarray, shape (N, k)
        Each arm's end point, world frame [m].
    x_d : tuple of ndarray, shape (k,)
        Each arm's task target [m] (NaN: none).
    storage_parts : ndarray, shape (N, n_arms + 1)
        V of each arm (kinetic, gravity, its own terms) and of the coupling [J].
    dissipation : ndarray, shape (N,)
        ∫₀ᵗ of the terms' dissipation [J].
    krasovskii : ndarray, shape (N,)
        Σ W_ij of the delayed springs [J].
    supply_work : ndarray, shape (N,)
        ∫₀ᵗ of the delays' cross terms [J].
    edges : list of (i, j, S_ij)
    info : dict
        Run metadata.
    """

    t: Vector
    q: Vector
    v: Vector
    tau: Vector
    x: tuple[Vector, ...]
    x_d: tuple[Vector, ...]
    storage_parts: Vector
    dissipation: Vector
    krasovskii: Vector
    supply_work: Vector
    q_slices: tuple[slice, ...]
    v_slices: tuple[slice, ...]
    edges: list[tuple[int, int, Vector]]
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_arms(self) -> int:
        """N."""
        return len(self.q_slices)

    def q_arm(self, i: int) -> Vector:
        """(N, n_i) configurations of arm i [rad]."""
        return self.q[:, self.q_slices[i]]

    def v_arm(self, i: int) -> Vector:
        """(N, n_i) velocities of arm i [rad/s]."""
        return self.v[:, self.v_slices[i]]

    @property
    def storage(self) -> Vector:
        """V (N,) [J]: every part."""
        return self.storage_parts.sum(axis=1)

    @property
    def lyapunov_krasovskii(self) -> Vector:
        """W = V + Σ W_ij (N,) [J]: non-increasing when the graph's condition holds."""
        return self.storage + self.krasovskii

    def disagreement(self) -> Vector:
        """max over edges of ‖q_i − S_ij q_j‖ at each sample (N,) [rad]."""
        out = np.zeros(len(self.t))
        for i, j, S in self.edges:
            out = np.maximum(out, np.linalg.norm(self.q_arm(i) - S * self.q_arm(j), axis=1))
        return out

    def reach_errors(self) -> Vector:
        """‖x_i − x_d,i‖ (N, n_arms) [m]; NaN for arms without a task target."""
        return np.stack([np.linalg.norm(x - xd, axis=1) for x, xd in
                         zip(self.x, self.x_d, strict=True)], axis=1)

    def summary(self) -> dict[str, Any]:
        """What ``summary.json`` records: disagreement, reach errors, the audit [SI]."""
        dis = self.disagreement()
        reach = self.reach_errors()
        W = self.lyapunov_krasovskii
        return {
            "n_arms": self.n_arms,
            "t_final_s": float(self.t[-1]),
            "disagreement_max_rad": float(dis.max()),
            "disagreement_final_rad": float(dis[-1]),
            "reach_error_final_m": [None if np.isnan(e) else float(e) for e in reach[-1]],
            "storage_initial_J": float(self.storage[0]),
            "storage_final_J": float(self.storage[-1]),
            "storage_largest_rise_J": largest_rise(self.storage),
            "lyapunov_krasovskii_largest_rise_J": largest_rise(W),
            "power_balance_with_supply_max_J": self.info.get("power_balance_with_supply_max_J"),
            "supply_work_J": self.info.get("supply_work_J"),
            "q_max_abs_rad": float(np.abs(self.q).max()),
            "oracle": self.info.get("oracle", {}),
            "proof_applies": bool(self.info.get("proof_applies", True)),
            "proof_note": self.info.get("proof_note", ""),
        }

    def metrics(self) -> dict[str, float]:
        """One sweep row's figures (numbers only, the same columns for every N) [SI].

        :meth:`summary`'s numbers, each arm's final reach error reduced to its largest and
        mean (NaN for a team without task targets), and the largest final ‖q_i‖ [rad]. The
        columns do not depend on N, so one sweep table holds runs of different ``n_arms``.
        """
        s = self.summary()
        reach = self.reach_errors()[-1]
        has = ~np.isnan(reach)
        final = max(float(np.linalg.norm(self.q_arm(i)[-1])) for i in range(self.n_arms))

        def number(value: Any) -> float:
            return float("nan") if value is None else float(value)

        return {
            "disagreement_max_rad": s["disagreement_max_rad"],
            "disagreement_final_rad": s["disagreement_final_rad"],
            "reach_error_final_max_m": float(reach[has].max()) if has.any() else float("nan"),
            "reach_error_final_mean_m": float(reach[has].mean()) if has.any()
            else float("nan"),
            "q_arm_final_max_norm_rad": final,
            "q_max_abs_rad": s["q_max_abs_rad"],
            "storage_initial_J": s["storage_initial_J"],
            "storage_final_J": s["storage_final_J"],
            "storage_largest_rise_J": s["storage_largest_rise_J"],
            "lyapunov_krasovskii_largest_rise_J": s["lyapunov_krasovskii_largest_rise_J"],
            "power_balance_with_supply_max_J": number(s["power_balance_with_supply_max_J"]),
            "supply_work_J": number(s["supply_work_J"]),
            "proof_applies": float(s["proof_applies"]),
        }

    def arrays(self) -> dict[str, Vector]:
        """The arrays of ``trajectory.npz``: stacked, per arm, and the pair's names for N = 2."""
        out: dict[str, Vector] = {"t": self.t, "q": self.q, "v": self.v, "tau": self.tau,
                                  "storage": self.storage, "storage_parts": self.storage_parts,
                                  "dissipation": self.dissipation,
                                  "krasovskii": self.krasovskii,
                                  "disagreement": self.disagreement()}
        for i in range(self.n_arms):
            out[f"q_arm{i}"] = self.q_arm(i)
            out[f"v_arm{i}"] = self.v_arm(i)
            out[f"x_arm{i}"] = self.x[i]
            out[f"tau_arm{i}"] = self.tau[:, self.v_slices[i]]
        if self.n_arms == 2:
            for side, i in (("left", 0), ("right", 1)):
                out[f"q_{side}"] = self.q_arm(i)
                out[f"v_{side}"] = self.v_arm(i)
                out[f"x_{side}"] = self.x[i]
        return out
