r"""Joint-space spring of one arm (000-eq2): τ_i = −K_p (q_i − q_d), storage ½ eᵀ K_p e."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._checks import Matrix, Vector, check_positive_definite
from .arm_term import ArmTerm, arm_matrix, arm_vector, resolve_side
from .base import LoopState, Samples, quadratic_samples, stacked
from .primitives import LinearJointBlock, arm_block
from .registry import register_term

if TYPE_CHECKING:
    from ..system.dual_arm import DualArm


@register_term
@dataclass(frozen=True, eq=False)
class JointSpring(ArmTerm):
    """τ_side = −K_p (q_side − q_d); storage ½ (q − q_d)ᵀ K_p (q − q_d) [J].

    Parameters
    ----------
    side : int
        0 left, 1 right.
    Kp : ndarray, shape (n, n)
        Joint stiffness [N·m/rad], symmetric positive definite.
    q_d : ndarray, shape (n,)
        Rest configuration [rad].
    """

    side: int
    Kp: Matrix
    q_d: Vector
    kind: ClassVar[str] = "joint_spring"

    @classmethod
    def create(cls, system: DualArm, side: Any, Kp: Any, q_d: Any) -> JointSpring:
        """Check shapes and definiteness."""
        side = resolve_side(side)
        Kp = arm_matrix(system, side, Kp, "Kp (joint stiffness)")
        check_positive_definite(Kp, "Kp (joint stiffness)")
        return cls(side, Kp, arm_vector(system, side, q_d, "q_d (desired configuration)"))

    def conservative(self, s: LoopState) -> Vector:
        """−K_p (q − q_d) on the arm."""
        return stacked(s.system, self.side, -(self.Kp @ (s.q_of(self.side) - self.q_d)))

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """τ_side −= K_p (q − q_d)."""
        tau[s.system.v_slices[self.side]] -= self.Kp @ (s.q_of(self.side) - self.q_d)

    def storage(self, s: LoopState) -> float:
        """½ eᵀ K_p e [J]."""
        e = s.q_of(self.side) - self.q_d
        return 0.5 * float(e @ self.Kp @ e)

    def storage_samples(self, samples: Samples) -> Vector:
        """½ eᵀ K_p e at every sample [J]."""
        return quadratic_samples(samples.q_of(self.side) - self.q_d, self.Kp)

    def primitives(self, system: DualArm) -> tuple[LinearJointBlock]:
        """A = K_p on the arm's block, c = K_p q_d."""
        nv, sl = system.nv, system.v_slices[self.side]
        c = np.zeros(nv)
        c[sl] = self.Kp @ self.q_d
        return (LinearJointBlock(arm_block(nv, sl, self.Kp), np.zeros((nv, nv)), c,
                                 np.zeros((nv, nv))),)

    @classmethod
    def example(cls, system: DualArm) -> JointSpring:
        """A stiff-then-soft spring on the right arm about a bent posture."""
        n = system.right.nv
        return cls.create(system, 1, np.linspace(5.0, 1.0, n), np.linspace(0.3, -0.2, n))
