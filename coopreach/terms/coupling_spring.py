r"""The spring coupling (000-eq9, eq12): τ̄_L = −K_L e, τ̄_R = +S K_R e, storage ½ eᵀ K_c e.

With S = −I both arms receive −K_c (q_L + q_R), which is 000-eq12 term by term.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from .._checks import Vector
from .base import LoopState, Samples, quadratic_samples
from .coupling_base import SignMapCoupling
from .primitives import LinearJointBlock, coupling_pattern
from .registry import register_term

if TYPE_CHECKING:
    from ..system.dual_arm import DualArm


@register_term
@dataclass(frozen=True, eq=False)
class CouplingSpring(SignMapCoupling):
    """Spring on e = q_L − S q_R; K_L, K_R stiffness [N·m/rad] (see :class:`SignMapCoupling`)."""

    kind: ClassVar[str] = "coupling_spring"

    def conservative(self, s: LoopState) -> Vector:
        """(−K_L e, +S K_R e)."""
        return self.apply(s, self.errors(s)[0])

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """In place."""
        self.add_pair(s, tau, self.position_error(s))

    def storage(self, s: LoopState) -> float:
        """½ eᵀ K_c e [J]."""
        e = self.errors(s)[0]
        return 0.5 * float(e @ self.K_c @ e)

    def storage_samples(self, samples: Samples) -> Vector:
        """½ eᵀ K_c e at every sample [J]."""
        return quadratic_samples(self.error(samples.q_of(0), samples.q_of(1)), self.K_c)

    def primitives(self, system: DualArm) -> tuple[LinearJointBlock]:
        """A = the coupling pattern of (K_L, K_R)."""
        nv = system.nv
        A = coupling_pattern(nv, system.v_slices, self.sign_map, self.K_left, self.K_right)
        return (LinearJointBlock(A, np.zeros((nv, nv)), np.zeros(nv), np.zeros((nv, nv))),)

    @classmethod
    def example(cls, system: DualArm) -> CouplingSpring:
        """A mixed sign map and a non-diagonal symmetric stiffness."""
        n = system.left.nv
        K = np.diag(np.linspace(20.0, 5.0, n)) + 0.5 * (np.ones((n, n)) - np.eye(n))
        S = np.where(np.arange(n) % 2 == 0, -1.0, 1.0)
        return cls(S, K, K.copy())
