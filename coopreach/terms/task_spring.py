r"""Arimoto's task-space spring on one arm's end point: τ_i = −J_iᵀ K_p (x_i − x_d).

No inverse kinematics and no Jacobian inverse (000-eq7, 001-eq7): it also serves redundant
arms. Its storage is ½ Δxᵀ K_p Δx, Δx = x(q) − x_d, world frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._checks import Matrix, Vector, check_positive_definite
from ..system.arm import check_reachable
from .arm_term import ArmTerm, arm_matrix, arm_vector, resolve_side
from .base import LoopState, Samples, quadratic_samples, stacked
from .primitives import TaskSpringBlock
from .registry import register_term

if TYPE_CHECKING:
    from ..system.dual_arm import DualArm


@register_term
@dataclass(frozen=True, eq=False)
class TaskSpring(ArmTerm):
    """τ_side = −J_sideᵀ K_p (x_side − x_d); storage ½ Δxᵀ K_p Δx [J].

    Parameters
    ----------
    side : int
        0 left, 1 right.
    Kp : ndarray, shape (k, k)
        Task stiffness [N/m], symmetric positive definite.
    x_d : ndarray, shape (k,)
        Target of the end point, world frame [m].
    """

    side: int
    Kp: Matrix
    x_d: Vector
    kind: ClassVar[str] = "task_spring"
    needs: ClassVar[frozenset[str]] = frozenset({"x", "J"})

    @classmethod
    def create(cls, system: DualArm, side: Any, Kp: Any, x_d: Any,
               check_reach: bool = True) -> TaskSpring:
        """Check shapes, definiteness and (optionally) that the target is within reach."""
        side = resolve_side(side)
        Kp = arm_matrix(system, side, Kp, "Kp (task stiffness)", rows="k")
        check_positive_definite(Kp, "Kp (task stiffness)")
        x_d = arm_vector(system, side, x_d, "x_d (target)", rows="k")
        if check_reach:
            check_reachable((system.left, system.right)[side], x_d)
        return cls(side, Kp, x_d)

    def conservative(self, s: LoopState) -> Vector:
        """−Jᵀ K_p Δx on the arm."""
        J = s.J[self.side]
        return stacked(s.system, self.side, -(J.T @ (self.Kp @ (s.x[self.side] - self.x_d))))

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """τ_side −= Jᵀ K_p Δx."""
        J = s.J[self.side]
        tau[s.system.v_slices[self.side]] -= J.T @ (self.Kp @ (s.x[self.side] - self.x_d))

    def storage(self, s: LoopState) -> float:
        """½ Δxᵀ K_p Δx [J]."""
        dx = s.x[self.side] - self.x_d
        return 0.5 * float(dx @ self.Kp @ dx)

    def storage_samples(self, samples: Samples) -> Vector:
        """½ Δxᵀ K_p Δx at every sample [J]."""
        return quadratic_samples(samples.x[self.side] - self.x_d, self.Kp)

    def primitives(self, system: DualArm) -> tuple[TaskSpringBlock]:
        """The engine's task spring on this arm's end frame."""
        return (TaskSpringBlock(self.side, self.Kp, self.x_d),)

    @classmethod
    def example(cls, system: DualArm) -> TaskSpring:
        """An anisotropic spring on the left arm towards a point it can reach."""
        x0 = system.end_points(np.zeros(system.nq))[0]
        Kp = np.diag(np.linspace(30.0, 50.0, system.task_dim))
        return cls.create(system, 0, Kp, 0.9 * x0)
