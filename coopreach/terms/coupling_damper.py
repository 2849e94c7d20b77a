r"""The velocity coupling (001 "interconnection"): τ̄_L = −D_L ė, τ̄_R = +S D_R ė.

ė = v_L − S v_R; it dissipates ėᵀ D_c ė. (001 writes τ̄ = +L(y_i − y_j): positive velocity
feedback injects energy; the sign is −, SPEC §3.2.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from .._checks import Vector
from .base import LoopState
from .coupling_base import SignMapCoupling
from .primitives import LinearJointBlock, coupling_pattern
from .registry import register_term

if TYPE_CHECKING:
    from ..system.dual_arm import DualArm


@register_term
@dataclass(frozen=True, eq=False)
class CouplingDamper(SignMapCoupling):
    """Damper on ė = v_L − S v_R; K_L, K_R damping [N·m·s/rad]."""

    kind: ClassVar[str] = "coupling_damper"

    def dissipative(self, s: LoopState) -> Vector:
        """(−D_L ė, +S D_R ė)."""
        return self.apply(s, self.errors(s)[1])

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """In place."""
        self.add_pair(s, tau, self.errors(s)[1])

    def dissipation(self, s: LoopState) -> float:
        """ėᵀ D_c ė [W]."""
        de = self.errors(s)[1]
        return float(de @ self.K_c @ de)

    def primitives(self, system: DualArm) -> tuple[LinearJointBlock]:
        """B = the coupling pattern of (D_L, D_R); D = that of (D_c, D_c)."""
        nv, sl, S = system.nv, system.v_slices, self.sign_map
        return (LinearJointBlock(np.zeros((nv, nv)),
                                 coupling_pattern(nv, sl, S, self.K_left, self.K_right),
                                 np.zeros(nv), coupling_pattern(nv, sl, S, self.K_c, self.K_c)),)

    @classmethod
    def example(cls, system: DualArm) -> CouplingDamper:
        """Mirror damper with decreasing gains."""
        n = system.left.nv
        D = np.diag(np.linspace(1.0, 0.2, n))
        return cls(-np.ones(n), D, D.copy())
