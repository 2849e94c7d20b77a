r"""Gravity compensation of one arm: τ_i = g_i(q).

It is conservative: g(q) = ∂P/∂q for the plant's gravity potential P(q), so its storage
is −P_i(q) and cancels the plant's own P_i in the loop's storage (SPEC §3.3: with g
compensated, V holds no gravity term).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._checks import Vector
from .arm_term import ArmTerm, resolve_side
from .base import LoopState, Samples, stacked
from .primitives import GravityBlock
from .registry import register_term

if TYPE_CHECKING:
    from ..system.dual_arm import DualArm


@register_term
@dataclass(frozen=True, eq=False)
class GravityCompensation(ArmTerm):
    """τ_side = g_side(q) [N·m]; storage −P_side(q) [J].

    Parameters
    ----------
    side : int
        0 left, 1 right.
    """

    side: int
    kind: ClassVar[str] = "gravity_compensation"
    needs: ClassVar[frozenset[str]] = frozenset({"g"})

    @classmethod
    def create(cls, side: Any) -> GravityCompensation:
        """For arm ``side`` (``"left"``/``"right"`` or 0/1)."""
        return cls(resolve_side(side))

    def conservative(self, s: LoopState) -> Vector:
        """g_side(q), zero on the other arm."""
        sl = s.system.v_slices[self.side]
        return stacked(s.system, self.side, s.g[sl])

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """τ_side += g_side."""
        sl = s.system.v_slices[self.side]
        tau[sl] += s.g[sl]

    def storage(self, s: LoopState) -> float:
        """−P_side(q) [J]."""
        return -s.system.gravity_potentials(s.q)[self.side]

    def storage_samples(self, samples: Samples) -> Vector:
        """−P_side along the samples [J]."""
        if samples.potential is not None:
            return -samples.potential[:, self.side]
        return np.array([-samples.system.gravity_potentials(q)[self.side] for q in samples.q])

    def primitives(self, system: DualArm) -> tuple[GravityBlock]:
        """The engine's gravity block."""
        return (GravityBlock(self.side),)

    @classmethod
    def example(cls, system: DualArm) -> GravityCompensation:
        """Compensation of the right arm."""
        return cls(1)
