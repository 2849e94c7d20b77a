"""The shared shape of per-arm terms: a side, the storage part of that arm, shape checks."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .._checks import Matrix, Vector, check_matrix, check_vector
from .base import SIDES, Term, side_index

if TYPE_CHECKING:
    from ..system.dual_arm import DualArm


class ArmTerm(Term):
    """A term acting on one arm (``side`` 0 left, 1 right); its storage is that arm's part."""

    side: int

    @property
    def part(self) -> str:  # type: ignore[override]
        """``"left"`` or ``"right"``."""
        return SIDES[self.side]

    def describe(self) -> str:
        """``kind(side)``."""
        return f"{self.kind}({SIDES[self.side]})"


def resolve_side(side: Any) -> int:
    """0/1 from ``"left"``/``"right"`` or 0/1."""
    return side if side in (0, 1) else side_index(side)


def arm_matrix(system: DualArm, side: int, value: Any, name: str, rows: str = "n") -> Matrix:
    """``value`` as an (n, n) or (k, k) matrix of arm ``side`` (scalars and diagonals allowed)."""
    arm = (system.left, system.right)[side]
    m = arm.nv if rows == "n" else system.task_dim
    return check_matrix(value, (m, m), f"{name} of the {SIDES[side]} arm")


def arm_vector(system: DualArm, side: int, value: Any, name: str, rows: str = "n") -> Vector:
    """``value`` as an (n,) or (k,) vector of arm ``side``."""
    arm = (system.left, system.right)[side]
    m = arm.nv if rows == "n" else system.task_dim
    return check_vector(value, m, f"{name} of the {SIDES[side]} arm",
                        "n joints" if rows == "n" else "task dimension k")
