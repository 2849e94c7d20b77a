"""Per-arm primary laws u_i (SPEC §3.1): task-space reaching and joint-space laws.

Each law is a frozen dataclass of gains with three methods used by the closed loop:
``torque`` (the law itself), ``potential`` (its part of the storage function, besides the
kinetic energy) and ``dissipation`` (the power its damping removes). Laws speak numpy only:
the kinematic quantities are passed in.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._checks import Matrix, Vector, check_matrix, check_positive_definite, check_vector
from .exceptions import GainError, UnreachableTargetError

Reference = Callable[[float], tuple[Vector, Vector, Vector]]
"""A joint-space reference t -> (q_d, v_d, a_d), each shape (n,) [rad, rad/s, rad/s²]."""


@dataclass(frozen=True, eq=False)
class TaskSpaceReaching:
    r"""Arimoto's task-space reaching law with joint damping (000-eq7, 001-eq7).

    .. math:: u = g(q) - K_d v - J(q)^T K_p (x(q) - x_d)

    No inverse kinematics and no Jacobian inverse: it also serves redundant arms.

    Parameters
    ----------
    Kp : ndarray, shape (k, k)
        Task stiffness [N/m], symmetric positive definite (a scalar or diagonal is accepted
        by :meth:`create`).
    Kd : ndarray, shape (n, n)
        Joint damping [N·m·s/rad], symmetric positive definite.
    x_d : ndarray, shape (k,)
        Target of the end point, world frame [m].
    gravity_compensation : bool
        Add g(q). For planar arms g ≡ 0 and this changes nothing.
    """

    Kp: Matrix
    Kd: Matrix
    x_d: Vector
    gravity_compensation: bool = True
    needs_jacobian: bool = field(default=True, init=False)
    needs_dynamics: bool = field(default=False, init=False)

    @classmethod
    def create(cls, Kp: Any, Kd: Any, x_d: Any, n: int, k: int,
               gravity_compensation: bool = True) -> TaskSpaceReaching:
        """Check shapes and definiteness, then build the law for an arm with n joints."""
        Kp = check_matrix(Kp, (k, k), "Kp (task stiffness)")
        Kd = check_matrix(Kd, (n, n), "Kd (joint damping)")
        check_positive_definite(Kp, "Kp (task stiffness)")
        check_positive_definite(Kd, "Kd (joint damping)")
        x_d = check_vector(x_d, k, "x_d (target)", "task dimension k")
        for a in (Kp, Kd, x_d):
            a.setflags(write=False)
        return cls(Kp, Kd, x_d, gravity_compensation)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.Kd.shape[0]

    def torque(self, t: float, q: Vector, v: Vector, x: Vector, J: Matrix, g: Vector | None
               ) -> Vector:
        """u (n,) [N·m] at end point ``x`` (k,) [m] with Jacobian ``J`` (k, n) [m/rad]."""
        u = -(self.Kd @ v) - J.T @ (self.Kp @ (x - self.x_d))
        if self.gravity_compensation and g is not None:
            u += g
        return u

    def potential(self, t: float, q: Vector, x: Vector) -> float:
        """½ Δxᵀ K_p Δx [J]."""
        dx = x - self.x_d
        return 0.5 * float(dx @ self.Kp @ dx)

    def dissipation(self, t: float, v: Vector) -> float:
        """vᵀ K_d v [W]."""
        return float(v @ self.Kd @ v)

    def kinetic_velocity(self, t: float, v: Vector) -> Vector:
        """The velocity whose kinetic energy enters the storage: v [rad/s]."""
        return v

    def coupling_stiffness(self, lam: Matrix) -> Matrix:
        """K_p λ as a joint stiffness (n, n) [N·m/rad] (SPEC §3.2).

        A matrix product when n = k (seed 000); k_p λ when K_p = k_p I is isotropic.
        """
        n, k = self.n, self.Kp.shape[0]
        if n == k:
            return self.Kp @ lam
        kp = self.Kp[0, 0]
        if np.allclose(self.Kp, kp * np.eye(k), rtol=1e-12, atol=0.0):
            return kp * lam
        raise GainError(
            f"K_p λ is undefined for K_p of shape {self.Kp.shape} and λ of shape {lam.shape}: "
            f"with n = {n} joints and k = {k} task coordinates K_p must be isotropic (k_p I); "
            "pass an isotropic K_p or give the coupling stiffness K_c directly"
        )

    def check_reachable(self, arm: Any, x_d: Vector | None = None) -> None:
        """Raise :class:`UnreachableTargetError` if the target is beyond the arm's reach."""
        check_reachable(arm, self.x_d if x_d is None else x_d)


@dataclass(frozen=True, eq=False)
class JointRegulation:
    r"""Joint-space PD regulation with gravity compensation (000-eq2, the review slide).

    .. math:: u = g(q) - K_d v - K_p (q - q_d)

    Parameters
    ----------
    Kp, Kd : ndarray, shape (n, n)
        Joint stiffness [N·m/rad] and damping [N·m·s/rad], symmetric positive definite.
    q_d : ndarray, shape (n,)
        Desired configuration [rad].
    """

    Kp: Matrix
    Kd: Matrix
    q_d: Vector
    gravity_compensation: bool = True
    needs_jacobian: bool = field(default=False, init=False)
    needs_dynamics: bool = field(default=False, init=False)

    @classmethod
    def create(cls, Kp: Any, Kd: Any, q_d: Any, n: int, gravity_compensation: bool = True
               ) -> JointRegulation:
        """Check shapes and definiteness, then build the law."""
        Kp = check_matrix(Kp, (n, n), "Kp (joint stiffness)")
        Kd = check_matrix(Kd, (n, n), "Kd (joint damping)")
        check_positive_definite(Kp, "Kp (joint stiffness)")
        check_positive_definite(Kd, "Kd (joint damping)")
        q_d = check_vector(q_d, n, "q_d (desired configuration)", "n joints")
        return cls(Kp, Kd, q_d, gravity_compensation)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.Kd.shape[0]

    def torque(self, t: float, q: Vector, v: Vector, x: Vector, J: Matrix, g: Vector | None
               ) -> Vector:
        """u (n,) [N·m]."""
        u = -(self.Kd @ v) - self.Kp @ (q - self.q_d)
        if self.gravity_compensation and g is not None:
            u += g
        return u

    def potential(self, t: float, q: Vector, x: Vector) -> float:
        """½ (q − q_d)ᵀ K_p (q − q_d) [J]."""
        e = q - self.q_d
        return 0.5 * float(e @ self.Kp @ e)

    def dissipation(self, t: float, v: Vector) -> float:
        """vᵀ K_d v [W]."""
        return float(v @ self.Kd @ v)

    def kinetic_velocity(self, t: float, v: Vector) -> Vector:
        """v [rad/s]."""
        return v

    def coupling_stiffness(self, lam: Matrix) -> Matrix:
        """K_p λ (n, n) [N·m/rad]."""
        return self.Kp @ lam


@dataclass(frozen=True, eq=False)
class JointTracking:
    r"""Joint-space tracking (001-eq2).

    .. math:: u = M \ddot q_d + C(q, v) \dot q_d + g - K_d \dot e - K_p e, \quad e = q - q_d

    Its storage is ½ ėᵀ M ė + ½ eᵀ K_p e, dissipating ėᵀ K_d ė (Ṁ − 2C skew).

    Parameters
    ----------
    Kp, Kd : ndarray, shape (n, n)
        Joint stiffness [N·m/rad] and damping [N·m·s/rad].
    reference : callable
        t -> (q_d, v_d, a_d), each shape (n,).
    """

    Kp: Matrix
    Kd: Matrix
    reference: Reference
    gravity_compensation: bool = True
    needs_jacobian: bool = field(default=False, init=False)
    needs_dynamics: bool = field(default=True, init=False)

    @classmethod
    def create(cls, Kp: Any, Kd: Any, reference: Reference, n: int,
               gravity_compensation: bool = True) -> JointTracking:
        """Check shapes and definiteness, then build the law."""
        Kp = check_matrix(Kp, (n, n), "Kp (joint stiffness)")
        Kd = check_matrix(Kd, (n, n), "Kd (joint damping)")
        check_positive_definite(Kp, "Kp (joint stiffness)")
        check_positive_definite(Kd, "Kd (joint damping)")
        for arr, what in zip(reference(0.0), ("q_d", "v_d", "a_d"), strict=True):
            check_vector(arr, n, f"reference {what}(0)", "n joints")
        return cls(Kp, Kd, reference, gravity_compensation)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.Kd.shape[0]

    def torque_with_dynamics(self, t: float, q: Vector, v: Vector, M: Matrix, C: Matrix,
                             g: Vector | None) -> Vector:
        """u (n,) [N·m] given M (n, n) and C (n, n) at (q, v)."""
        q_d, v_d, a_d = self.reference(t)
        u = M @ a_d + C @ v_d - self.Kd @ (v - v_d) - self.Kp @ (q - q_d)
        if self.gravity_compensation and g is not None:
            u += g
        return u

    def potential(self, t: float, q: Vector, x: Vector) -> float:
        """½ eᵀ K_p e [J]."""
        e = q - self.reference(t)[0]
        return 0.5 * float(e @ self.Kp @ e)

    def dissipation(self, t: float, v: Vector) -> float:
        """ėᵀ K_d ė [W]."""
        de = v - self.reference(t)[1]
        return float(de @ self.Kd @ de)

    def kinetic_velocity(self, t: float, v: Vector) -> Vector:
        """ė = v − v_d [rad/s]: the storage uses ½ ėᵀ M ė."""
        return v - self.reference(t)[1]

    def coupling_stiffness(self, lam: Matrix) -> Matrix:
        """K_p λ (n, n) [N·m/rad]."""
        return self.Kp @ lam


Law = TaskSpaceReaching | JointRegulation | JointTracking


def reach_bound(arm: Any) -> tuple[Vector, float]:
    """Origin of the first joint (world, first k axes) and an upper bound of the reach [m].

    The bound sums the distances between successive joint origins and the end-point offset
    along the chain from the first joint to the end-point frame.
    """
    import pinocchio as pin

    model = arm.model
    frame = model.frames[arm.ee_frame_id]
    chain = []
    j = frame.parentJoint
    while j > 0:
        chain.append(j)
        j = model.parents[j]
    chain.reverse()
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    origin = data.oMi[chain[0]].translation[: arm.task_dim].copy() if chain else \
        np.zeros(arm.task_dim)
    reach = sum(float(np.linalg.norm(model.jointPlacements[c].translation)) for c in chain[1:])
    reach += float(np.linalg.norm(frame.placement.translation))
    return origin, reach


def check_reachable(arm: Any, x_d: Vector) -> None:
    """Raise :class:`UnreachableTargetError` if ‖x_d − first joint‖ exceeds the reach bound."""
    origin, reach = reach_bound(arm)
    dist = float(np.linalg.norm(np.asarray(x_d) - origin))
    if dist > reach * (1 + 1e-9):
        raise UnreachableTargetError(
            f"target x_d = {np.round(x_d, 4).tolist()} m is {dist:.4f} m from the first joint "
            f"of arm {arm.name!r} at {np.round(origin, 4).tolist()} m, but the arm reaches at "
            f"most {reach:.4f} m; move the target closer"
        )
