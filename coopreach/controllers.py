"""Per-arm primary laws u_i (SPEC §3.1), as named compositions of terms.

A law is a frozen record of gains; :meth:`terms` turns it into the terms of
:mod:`coopreach.terms` for one arm of a system. The loop never asks which law it holds.

=====================  ==========================================================
law                    terms
=====================  ==========================================================
TaskSpaceReaching      gravity compensation, joint damping, task spring (Arimoto)
JointRegulation        gravity compensation, joint damping, joint spring
JointTracking          gravity compensation, joint tracking (001-eq2)
=====================  ==========================================================

Gravity compensation is left out on planar arms, where g ≡ 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from . import terms as T
from ._checks import Matrix, Vector, check_matrix, check_positive_definite, check_vector
from .exceptions import DimensionError, GainError
from .system.arm import check_reachable
from .terms.tracking import Reference

if TYPE_CHECKING:
    from .system.dual_arm import DualArm


def _gravity(system: DualArm, side: int, on: bool) -> list[T.Term]:
    return [T.GravityCompensation(side)] if on and not system.planar else []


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

    @classmethod
    def create(cls, Kp: Any, Kd: Any, x_d: Any, n: int, k: int,
               gravity_compensation: bool = True, Kd_semidefinite: bool = False
               ) -> TaskSpaceReaching:
        """Check shapes and definiteness, then build the law for an arm with n joints.

        ``Kd_semidefinite``: K_d ⪰ 0 suffices (the plant has physical damping, SPEC §6.2).
        """
        Kp = check_matrix(Kp, (k, k), "Kp (task stiffness)")
        Kd = check_matrix(Kd, (n, n), "Kd (joint damping)")
        check_positive_definite(Kp, "Kp (task stiffness)")
        check_positive_definite(Kd, "Kd (joint damping)", semi=Kd_semidefinite)
        x_d = check_vector(x_d, k, "x_d (target)", "task dimension k")
        for a in (Kp, Kd, x_d):
            a.setflags(write=False)
        return cls(Kp, Kd, x_d, gravity_compensation)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.Kd.shape[0]

    def terms(self, system: DualArm, side: int) -> list[T.Term]:
        """[gravity compensation], joint damping, task spring, for arm ``side``."""
        return [*_gravity(system, side, self.gravity_compensation),
                T.JointDamping(side, self.Kd), T.TaskSpring(side, self.Kp, self.x_d)]

    def check_arm(self, arm: Any, side: str) -> None:
        """Raise if the task dimension differs from the arm's, or the target is out of reach."""
        if self.Kp.shape[0] != arm.task_dim:
            raise DimensionError(f"the {side} law's Kp is {self.Kp.shape}, but the arm has "
                                 f"k = {arm.task_dim} task coordinates")
        self.check_reachable(arm)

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

    @classmethod
    def create(cls, Kp: Any, Kd: Any, q_d: Any, n: int, gravity_compensation: bool = True,
               Kd_semidefinite: bool = False) -> JointRegulation:
        """Check shapes and definiteness, then build the law.

        ``Kd_semidefinite``: K_d ⪰ 0 suffices (the plant has physical damping, SPEC §6.2).
        """
        Kp = check_matrix(Kp, (n, n), "Kp (joint stiffness)")
        Kd = check_matrix(Kd, (n, n), "Kd (joint damping)")
        check_positive_definite(Kp, "Kp (joint stiffness)")
        check_positive_definite(Kd, "Kd (joint damping)", semi=Kd_semidefinite)
        q_d = check_vector(q_d, n, "q_d (desired configuration)", "n joints")
        return cls(Kp, Kd, q_d, gravity_compensation)

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.Kd.shape[0]

    def terms(self, system: DualArm, side: int) -> list[T.Term]:
        """[gravity compensation], joint damping, joint spring, for arm ``side``."""
        return [*_gravity(system, side, self.gravity_compensation),
                T.JointDamping(side, self.Kd), T.JointSpring(side, self.Kp, self.q_d)]

    def check_arm(self, arm: Any, side: str) -> None:
        """Nothing beyond the joint count (checked by the loop)."""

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

    def terms(self, system: DualArm, side: int) -> list[T.Term]:
        """[gravity compensation], joint tracking, for arm ``side``."""
        return [*_gravity(system, side, self.gravity_compensation),
                T.JointTracking(side, self.Kp, self.Kd, self.reference)]

    def check_arm(self, arm: Any, side: str) -> None:
        """Nothing beyond the joint count (checked by the loop)."""

    def coupling_stiffness(self, lam: Matrix) -> Matrix:
        """K_p λ (n, n) [N·m/rad]."""
        return self.Kp @ lam


Law = TaskSpaceReaching | JointRegulation | JointTracking
