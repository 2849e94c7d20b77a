r"""Joint damping of one arm: τ_i = −K_d v_i, dissipating v_iᵀ K_d v_i (000-eq7, 001-eq7)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._checks import Matrix, Vector, check_positive_definite
from .arm_term import ArmTerm, arm_matrix, resolve_side
from .base import LoopState, stacked
from .primitives import LinearJointBlock, arm_block
from .registry import register_term

if TYPE_CHECKING:
    from ..system.dual_arm import DualArm


@register_term
@dataclass(frozen=True, eq=False)
class JointDamping(ArmTerm):
    """τ_side = −K_d v_side; dissipation v_sideᵀ K_d v_side [W].

    Parameters
    ----------
    side : int
        0 left, 1 right.
    Kd : ndarray, shape (n, n)
        Joint damping [N·m·s/rad], symmetric positive definite.
    """

    side: int
    Kd: Matrix
    kind: ClassVar[str] = "joint_damping"

    @classmethod
    def create(cls, system: DualArm, side: Any, Kd: Any) -> JointDamping:
        """Check the shape and definiteness of K_d for arm ``side``."""
        side = resolve_side(side)
        Kd = arm_matrix(system, side, Kd, "Kd (joint damping)")
        check_positive_definite(Kd, "Kd (joint damping)")
        return cls(side, Kd)

    def dissipative(self, s: LoopState) -> Vector:
        """−K_d v_side."""
        return stacked(s.system, self.side, -(self.Kd @ s.v_of(self.side)))

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """τ_side −= K_d v_side."""
        sl = s.system.v_slices[self.side]
        tau[sl] -= self.Kd @ s.v[sl]

    def dissipation(self, s: LoopState) -> float:
        """v_sideᵀ K_d v_side [W]."""
        v = s.v[s.system.v_slices[self.side]]
        return float(v @ (self.Kd @ v))

    def primitives(self, system: DualArm) -> tuple[LinearJointBlock]:
        """B = D = K_d on the arm's block."""
        nv, sl = system.nv, system.v_slices[self.side]
        return (LinearJointBlock(np.zeros((nv, nv)), arm_block(nv, sl, self.Kd), np.zeros(nv),
                                 arm_block(nv, sl, self.Kd)),)

    @classmethod
    def example(cls, system: DualArm) -> JointDamping:
        """Unequal damping on the left arm's joints."""
        return cls.create(system, 0, np.linspace(2.0, 0.5, system.left.nv))
