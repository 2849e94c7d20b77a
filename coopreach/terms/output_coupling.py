r"""The output coupling (001, y = q̇ + Λ q): τ̄_L = −D_L (ė + Λ e), τ̄_R = +S D_R (ė + Λ e).

One Λ for both arms and D_c Λ symmetric positive semi-definite; storage ½ eᵀ D_c Λ e,
dissipation ėᵀ D_c ė.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from .._checks import Matrix, Vector
from .base import Condition, LoopState, Samples, Term, quadratic_samples
from .coupling_base import SignMapCoupling, psd_condition
from .primitives import LinearJointBlock, coupling_pattern
from .registry import register_term

if TYPE_CHECKING:
    from ..system.dual_arm import DualArm


@register_term
@dataclass(frozen=True, eq=False)
class OutputCoupling(SignMapCoupling):
    """Coupling of y = q̇ + Λ q; K_L, K_R damping [N·m·s/rad], ``Lambda`` Λ (n, n) [1/s]."""

    Lambda: Matrix = None  # type: ignore[assignment]
    kind: ClassVar[str] = "output_coupling"

    def conservative(self, s: LoopState) -> Vector:
        """(−D_L Λ e, +S D_R Λ e)."""
        return self.apply(s, self.Lambda @ self.errors(s)[0])

    def dissipative(self, s: LoopState) -> Vector:
        """(−D_L ė, +S D_R ė)."""
        return self.apply(s, self.errors(s)[1])

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """In place: w = ė + Λ e."""
        e, de = self.errors(s)
        self.add_pair(s, tau, de + self.Lambda @ e)

    def storage(self, s: LoopState) -> float:
        """½ eᵀ D_c Λ e [J]."""
        e = self.errors(s)[0]
        return 0.5 * float(e @ (self.K_c @ self.Lambda) @ e)

    def storage_samples(self, samples: Samples) -> Vector:
        """½ eᵀ D_c Λ e at every sample [J]."""
        return quadratic_samples(self.error(samples.q_of(0), samples.q_of(1)),
                                 self.K_c @ self.Lambda)

    def dissipation(self, s: LoopState) -> float:
        """ėᵀ D_c ė [W]."""
        de = self.errors(s)[1]
        return float(de @ self.K_c @ de)

    def conditions(self, terms: Sequence[Term] = (), system: DualArm | None = None
                   ) -> tuple[Condition, ...]:
        """Those of every coupling, and D_c Λ ⪰ 0."""
        return super().conditions(terms, system) + (psd_condition(self.K_c @ self.Lambda, "D_c Λ"),)

    def primitives(self, system: DualArm) -> tuple[LinearJointBlock]:
        """B = pattern(D_L, D_R), A = pattern(D_L Λ, D_R Λ), D = pattern(D_c, D_c)."""
        nv, sl, S, L = system.nv, system.v_slices, self.sign_map, self.Lambda
        return (LinearJointBlock(
            coupling_pattern(nv, sl, S, self.K_left @ L, self.K_right @ L),
            coupling_pattern(nv, sl, S, self.K_left, self.K_right), np.zeros(nv),
            coupling_pattern(nv, sl, S, self.K_c, self.K_c)),)

    @classmethod
    def example(cls, system: DualArm) -> OutputCoupling:
        """Mirror output coupling with Λ = 5 I [1/s]."""
        n = system.left.nv
        D = np.diag(np.linspace(1.0, 0.2, n))
        return cls(-np.ones(n), D, D.copy(), Lambda=5.0 * np.eye(n))
