"""The closed loop of both arms: τ_i = u_i + τ̄_i applied to M a + C v + g = τ.

:class:`ClosedLoop` evaluates the torques, the accelerations (one ABA call on the combined
model), the storage function V = V_L + V_R + V_c (SPEC §3.3) and its dissipation rate.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from ._checks import Vector
from .controllers import JointTracking, Law, TaskSpaceReaching
from .couplings import Coupling
from .dual_arm import DualArm
from .exceptions import DimensionError

LWA = pin.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class StorageParts:
    """The storage function and its parts at one state [J]."""

    left: float
    right: float
    coupling: float

    @property
    def total(self) -> float:
        """V = V_L + V_R + V_c [J]."""
        return self.left + self.right + self.coupling


class ClosedLoop:
    """Two arms, their primary laws and a coupling.

    Parameters
    ----------
    system : DualArm
        The two arms.
    law_left, law_right : TaskSpaceReaching, JointRegulation or JointTracking
        Primary laws, sized to each arm.
    coupling : Coupling
        The coupling (``no_coupling(n)`` for none).

    Notes
    -----
    States are stacked in the combined model's order: q (nq,), v (nv,); see
    :meth:`DualArm.split`.
    """

    def __init__(self, system: DualArm, law_left: Law, law_right: Law, coupling: Coupling
                 ) -> None:
        for side, arm, law in (("left", system.left, law_left), ("right", system.right,
                                                                 law_right)):
            if law.n != arm.nv:
                raise DimensionError(
                    f"the {side} law is sized for {law.n} joints, but the {side} arm has "
                    f"nv = {arm.nv}; build the law with n = {arm.nv}"
                )
            if isinstance(law, TaskSpaceReaching):
                if law.Kp.shape[0] != arm.task_dim:
                    raise DimensionError(
                        f"the {side} law's Kp is {law.Kp.shape}, but the arm has k = "
                        f"{arm.task_dim} task coordinates"
                    )
                law.check_reachable(arm)
        if coupling.n != system.left.nv:
            raise DimensionError(f"the coupling is sized for {coupling.n} joints per arm, "
                                 f"the arms have {system.left.nv}")
        self.system = system
        self.laws = (law_left, law_right)
        self.coupling = coupling
        self._model, self._data = system.model, system.model.createData()
        self._need_J = any(getattr(law, "needs_jacobian", False) for law in self.laws)
        self._need_dyn = any(getattr(law, "needs_dynamics", False) for law in self.laws)
        self._need_g = not system.planar and any(law.gravity_compensation for law in self.laws)
        self._k = system.task_dim
        self._qs, self._vs = system.q_slices, system.v_slices
        self._frames = system.ee_frame_ids
        self.n_evaluations = 0
        self._proof_notes = self._check_tracking_references()

    @property
    def proof_applies(self) -> bool:
        """False if a condition of the stability theorem was waived or does not hold."""
        return self.coupling.proof_applies and not self._proof_notes

    @property
    def proof_note(self) -> str:
        """Why the stability proof does not apply, or ``""``."""
        return "; ".join(n for n in (self.coupling.note, *self._proof_notes) if n)

    def _check_tracking_references(self) -> list[str]:
        """Coupled tracking laws need mirror-consistent references, q_dL(t) = S q_dR(t)."""
        laws = self.laws
        if self.coupling.kind == "none" or not any(isinstance(law, JointTracking)
                                                   for law in laws):
            return []
        if not all(isinstance(law, JointTracking) for law in laws):
            return ["the coupling's storage needs both laws in the same error coordinates "
                    "(a tracking law on one arm only)"]
        for t in (0.0, 0.37, 1.3, 2.9):  # a few incommensurate sample times [s]
            ql, vl, _ = laws[0].reference(t)
            qr, vr, _ = laws[1].reference(t)
            S = self.coupling.S
            if not (np.allclose(ql, S * qr, atol=1e-12) and np.allclose(vl, S * vr, atol=1e-12)):
                return [f"the coupled tracking laws need q_dL(t) = S q_dR(t) (and the same for "
                        f"velocities); at t = {t} s they differ by "
                        f"{float(np.abs(ql - S * qr).max()):.3g} rad"]
        return []

    # ---- the hot path ------------------------------------------------------------------
    def _kinematics(self, q: Vector) -> tuple[list[Vector], list[Any]]:
        model, data, k = self._model, self._data, self._k
        if self._need_J:
            pin.computeJointJacobians(model, data, q)
        else:
            pin.forwardKinematics(model, data, q)
        xs, Js = [], []
        for f, sl in zip(self._frames, self._vs, strict=True):
            xs.append(pin.updateFramePlacement(model, data, f).translation[:k].copy())
            Js.append(pin.getFrameJacobian(model, data, f, LWA)[:k, sl] if self._need_J
                      else None)
        return xs, Js

    def torques(self, t: float, q: Vector, v: Vector) -> Vector:
        """Stacked τ = u + τ̄ (nv,) [N·m] at time t [s] and state (q, v)."""
        xs, Js = self._kinematics(q)
        return self._torques(t, q, v, xs, Js)

    def _torques(self, t: float, q: Vector, v: Vector, xs: list[Vector], Js: list[Any]
                 ) -> Vector:
        model, data = self._model, self._data
        g = pin.computeGeneralizedGravity(model, data, q) if self._need_g else None
        if self._need_dyn:
            M = pin.crba(model, data, q)
            M = np.triu(M) + np.triu(M, 1).T
            C = pin.computeCoriolisMatrix(model, data, q, v)
        tau = np.empty(self.system.nv)
        qs, vs = self._qs, self._vs
        for i, law in enumerate(self.laws):
            qi, vi, sl = q[qs[i]], v[vs[i]], vs[i]
            gi = g[sl] if g is not None else None
            if isinstance(law, JointTracking):
                tau[sl] = law.torque_with_dynamics(t, qi, vi, M[sl, sl], C[sl, sl], gi)
            else:
                tau[sl] = law.torque(t, qi, vi, xs[i], Js[i], gi)
        if self.coupling.kind != "none":
            tl, tr = self.coupling.torques(q[qs[0]], q[qs[1]], v[vs[0]], v[vs[1]])
            tau[vs[0]] += tl
            tau[vs[1]] += tr
        return tau

    def acceleration(self, t: float, q: Vector, v: Vector) -> Vector:
        """a (nv,) [rad/s²] of the closed loop (one ABA call for both arms)."""
        self.n_evaluations += 1
        xs, Js = self._kinematics(q)
        tau = self._torques(t, q, v, xs, Js)
        return pin.aba(self._model, self._data, q, v, tau)

    # ---- storage -----------------------------------------------------------------------
    def storage(self, t: float, q: Vector, v: Vector) -> StorageParts:
        """V_L, V_R (kinetic + law potential) and the coupling storage at (q, v) [J]."""
        model, data = self._model, self._data
        xs, _ = self._kinematics(q)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        parts = []
        for i, law in enumerate(self.laws):
            sl = self._vs[i]
            w = law.kinetic_velocity(t, v[sl])
            parts.append(0.5 * float(w @ M[sl, sl] @ w) + law.potential(t, q[self._qs[i]], xs[i]))
        Vc = self.coupling.storage(q[self._qs[0]], q[self._qs[1]])
        return StorageParts(parts[0], parts[1], Vc)

    def dissipation_rate(self, t: float, q: Vector, v: Vector) -> float:
        """−dV/dt predicted by the theorem: Σ vᵀ K_d v + ėᵀ D_c ė [W]."""
        vl, vr = v[self._vs[0]], v[self._vs[1]]
        return (self.laws[0].dissipation(t, vl) + self.laws[1].dissipation(t, vr)
                + self.coupling.dissipation(vl, vr))

    def end_points(self, q: Vector) -> tuple[Vector, Vector]:
        """(x_L, x_R), each (k,), world frame [m]."""
        xs, _ = self._kinematics(q)
        return xs[0].copy(), xs[1].copy()


def reaching_loop(system: DualArm, x_d: Any, Kp: Any, Kd: Any, *, coupling: str = "spring",
                  lam: Any = 0.5, lam_RL: Any = None, S: Any = -1.0, Lambda: Any = None,
                  Kp_right: Any = None, Kd_right: Any = None, enforce_theorem: bool = True
                  ) -> ClosedLoop:
    """Cooperative reaching: Arimoto's law on both arms plus a coupling.

    Parameters
    ----------
    system : DualArm
        The two arms.
    x_d : array_like, shape (k,)
        Common target, world frame [m].
    Kp : float or array_like, shape (k,) or (k, k)
        Task stiffness [N/m] (left arm, and right arm unless ``Kp_right`` is given).
    Kd : float or array_like, shape (n,) or (n, n)
        Joint damping [N·m·s/rad] (left arm, and right unless ``Kd_right``).
    coupling : str
        ``"none"``, ``"spring"``, ``"velocity"`` or ``"output"``.
    lam, lam_RL : float or array_like
        λ_LR and λ_RL (``lam_RL=None``: equal to ``lam``).
    S : float or array_like, shape (n,)
        Sign map diagonal (−1: mirror; +1: plain synchronisation).
    Lambda : float or array_like, optional
        Λ of the output coupling [1/s].
    enforce_theorem : bool
        See :func:`coopreach.couplings.make_coupling`.
    """
    from .controllers import TaskSpaceReaching
    from .couplings import make_coupling

    k = system.task_dim
    law_l = TaskSpaceReaching.create(Kp, Kd, x_d, system.left.nv, k)
    law_r = TaskSpaceReaching.create(Kp if Kp_right is None else Kp_right,
                                     Kd if Kd_right is None else Kd_right, x_d,
                                     system.right.nv, k)
    cpl = make_coupling(coupling, law_l, law_r, lam, lam_RL, S, Lambda, enforce_theorem)
    return ClosedLoop(system, law_l, law_r, cpl)
