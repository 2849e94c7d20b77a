r"""Arimoto's task spring with a saturated force (SPEC §6.2 (b)): τ_i = −J_iᵀ σ(Δx).

Drives have torque limits; clipping the command (:mod:`coopreach.sampled`) breaks the
storage argument, a saturated spring keeps it. The force is K_p Δx inside an ellipsoid and
keeps its direction but stops growing outside:

.. math::

    r = \sqrt{\Delta x^T K_p \Delta x}, \qquad
    \sigma(\Delta x) = \min\!\big(1, r_0 / r\big)\, K_p \Delta x, \qquad
    r_0 = F_\max / \sqrt{\lambda_\max(K_p)}

It is the gradient of the storage

.. math::

    P(\Delta x) = \begin{cases} \tfrac12 r^2 & r \le r_0 \\ r_0 r - \tfrac12 r_0^2 & r > r_0
    \end{cases}

(quadratic inside, linear outside, C¹ at r = r₀), so with gravity compensation and joint
damping the storage ½ vᵀ M v + P(Δx) never increases, exactly as for the unsaturated spring,
and the target stays the only equilibrium of the arm's task. The force never exceeds
F_max: ``|K_p Δx|`` ≤ √λ_max r, so ``|σ|`` ≤ r₀ √λ_max = F_max.

For an isotropic K_p = k I this is the norm saturation of SPEC §6.2, σ = K_p Δx · min(1,
F_max/``|K_p Δx|``). For an anisotropic K_p the norm saturation is **not** a gradient field
(its Jacobian (F/``|f|``)(I − f̂ f̂ᵀ) K_p is not symmetric), so it has no storage at all; the
saturation is therefore taken in the K_p metric, which is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._checks import Matrix, Vector, check_positive_definite, check_positive_float
from .arm_term import ArmTerm, arm_matrix, arm_vector, resolve_side
from .base import LoopState, Samples, stacked
from .primitives import TaskSpringBlock
from .registry import register_term

if TYPE_CHECKING:
    from ..system.dual_arm import DualArm
    from .task_spring import TaskSpring


@register_term
@dataclass(frozen=True, eq=False)
class SaturatedTaskSpring(ArmTerm):
    """τ_side = −J_sideᵀ σ(x_side − x_d) with ``|σ| ≤ F_max``; storage P(Δx) [J].

    Parameters
    ----------
    side : int
        0 left, 1 right.
    Kp : ndarray, shape (k, k)
        Task stiffness inside the saturation [N/m], symmetric positive definite.
    x_d : ndarray, shape (k,)
        Target of the end point, world frame [m].
    F_max : float
        Largest force of the spring [N], > 0.

    Notes
    -----
    Compiles as a :class:`~.primitives.TaskSpringBlock` with the saturation radius r₀.
    """

    side: int
    Kp: Matrix
    x_d: Vector
    F_max: float
    kind: ClassVar[str] = "saturated_task_spring"
    needs: ClassVar[frozenset[str]] = frozenset({"x", "J"})

    @classmethod
    def create(cls, system: DualArm, side: Any, Kp: Any, x_d: Any, F_max: Any
               ) -> SaturatedTaskSpring:
        """Check shapes, definiteness and F_max > 0 [N]."""
        side = resolve_side(side)
        Kp = arm_matrix(system, side, Kp, "Kp (task stiffness)", rows="k")
        check_positive_definite(Kp, "Kp (task stiffness)")
        x_d = arm_vector(system, side, x_d, "x_d (target)", rows="k")
        F_max = check_positive_float(F_max, "task_force_max F_max [N]")
        return cls(side, Kp, x_d, F_max)

    @classmethod
    def from_spring(cls, spring: TaskSpring, F_max: Any, system: DualArm) -> SaturatedTaskSpring:
        """The spring ``spring`` (a :class:`~.task_spring.TaskSpring`) saturated at F_max [N]."""
        return cls.create(system, spring.side, spring.Kp, spring.x_d, F_max)

    @property
    def r0(self) -> float:
        """r₀ = F_max / √λ_max(K_p) [√J]: the K_p-radius where the saturation starts."""
        return self.F_max / float(np.sqrt(np.linalg.eigvalsh(self.Kp)[-1]))

    def force(self, dx: Vector) -> Vector:
        """σ(Δx) (k,) [N], world frame."""
        f = self.Kp @ dx
        r = float(np.sqrt(max(dx @ f, 0.0)))
        return f if r <= self.r0 else (self.r0 / r) * f

    def conservative(self, s: LoopState) -> Vector:
        """−Jᵀ σ(Δx) on the arm."""
        J = s.J[self.side]
        return stacked(s.system, self.side, -(J.T @ self.force(s.x[self.side] - self.x_d)))

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """τ_side −= Jᵀ σ(Δx)."""
        J = s.J[self.side]
        tau[s.system.v_slices[self.side]] -= J.T @ self.force(s.x[self.side] - self.x_d)

    def potential(self, dx: Vector) -> Vector:
        """P at each row of ``dx`` (N, k) or at one (k,) [J]."""
        dx = np.asarray(dx, dtype=float)
        r = np.sqrt(np.maximum(np.einsum("...i,ij,...j->...", dx, self.Kp, dx), 0.0))
        r0 = self.r0
        return np.where(r <= r0, 0.5 * r * r, r0 * r - 0.5 * r0 * r0)

    def storage(self, s: LoopState) -> float:
        """P(Δx) [J]."""
        return float(self.potential(s.x[self.side] - self.x_d))

    def storage_samples(self, samples: Samples) -> Vector:
        """P(Δx) at every sample [J]."""
        return self.potential(samples.x[self.side] - self.x_d)

    def primitives(self, system: DualArm) -> tuple[TaskSpringBlock]:
        """The engine's task spring with its saturation radius r₀."""
        return (TaskSpringBlock(self.side, self.Kp, self.x_d, self.r0),)

    @classmethod
    def example(cls, system: DualArm) -> SaturatedTaskSpring:
        """An anisotropic spring on the right arm, saturated at a force random states exceed.

        Random contract states lie both inside and outside the saturation.
        """
        x0 = system.end_points(np.zeros(system.nq))[1]
        Kp = np.diag(np.linspace(30.0, 50.0, system.task_dim))
        return cls.create(system, 1, Kp, 0.9 * x0, 3.0)

    def describe(self) -> str:
        """``saturated_task_spring(side, F_max)``."""
        return f"{self.kind}({('left', 'right')[self.side]}, F_max={self.F_max:g} N)"
