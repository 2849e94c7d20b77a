r"""Joint-space tracking of one arm (001-eq2).

.. math:: \tau_i = M \ddot q_d + C \dot q_d - K_d \dot e - K_p e, \quad e = q - q_d(t)

Its storage is ½ ėᵀ M ė + ½ eᵀ K_p e, dissipating ėᵀ K_d ė (Ṁ − 2C skew): the arm's
kinetic storage uses w = v − q̇_d(t) (:meth:`reference_velocity`). It needs M and C at every
step, so it runs on the Python reference path only.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._checks import Matrix, Vector, check_positive_definite, check_vector
from .arm_term import ArmTerm, arm_matrix, resolve_side
from .base import Condition, LoopState, Term, stacked
from .gravity import GravityCompensation
from .registry import register_term

if TYPE_CHECKING:
    from ..system.dual_arm import DualArm

Reference = Callable[[float], tuple[Vector, Vector, Vector]]
"""A joint-space reference t -> (q_d, v_d, a_d), each shape (n,) [rad, rad/s, rad/s²]."""

REFERENCE_CHECK_TIMES = (0.0, 0.37, 1.3, 2.9)
"""Times [s] at which coupled references are compared: a few incommensurate instants."""


@register_term
@dataclass(frozen=True, eq=False)
class JointTracking(ArmTerm):
    """Tracking of q_d(t) by one arm; storage ½ eᵀ K_p e (plus the kinetic ½ ėᵀ M ė).

    Parameters
    ----------
    side : int
        0 left, 1 right.
    Kp, Kd : ndarray, shape (n, n)
        Joint stiffness [N·m/rad] and damping [N·m·s/rad], symmetric positive definite.
    reference : callable
        t -> (q_d, v_d, a_d), each shape (n,).
    """

    side: int
    Kp: Matrix
    Kd: Matrix
    reference: Reference
    kind: ClassVar[str] = "joint_tracking"
    needs: ClassVar[frozenset[str]] = frozenset({"M", "C"})

    @classmethod
    def create(cls, system: DualArm, side: Any, Kp: Any, Kd: Any, reference: Reference
               ) -> JointTracking:
        """Check shapes, definiteness and the reference's shapes at t = 0."""
        side = resolve_side(side)
        Kp = arm_matrix(system, side, Kp, "Kp (joint stiffness)")
        Kd = arm_matrix(system, side, Kd, "Kd (joint damping)")
        check_positive_definite(Kp, "Kp (joint stiffness)")
        check_positive_definite(Kd, "Kd (joint damping)")
        n = Kp.shape[0]
        for arr, what in zip(reference(0.0), ("q_d", "v_d", "a_d"), strict=True):
            check_vector(arr, n, f"reference {what}(0)", "n joints")
        return cls(side, Kp, Kd, reference)

    def _errors(self, s: LoopState) -> tuple[Vector, Vector, Vector, Vector]:
        q_d, v_d, a_d = self.reference(s.t)
        return s.q_of(self.side) - q_d, s.v_of(self.side) - v_d, v_d, a_d

    def conservative(self, s: LoopState) -> Vector:
        """−K_p e."""
        e = self._errors(s)[0]
        return stacked(s.system, self.side, -(self.Kp @ e))

    def dissipative(self, s: LoopState) -> Vector:
        """−K_d ė."""
        de = self._errors(s)[1]
        return stacked(s.system, self.side, -(self.Kd @ de))

    def feedforward(self, s: LoopState) -> Vector:
        """M q̈_d + C q̇_d (the arm's own blocks)."""
        _, _, v_d, a_d = self._errors(s)
        sl = s.system.v_slices[self.side]
        return stacked(s.system, self.side, s.M[sl, sl] @ a_d + s.C[sl, sl] @ v_d)

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """τ_side += M q̈_d + C q̇_d − K_d ė − K_p e."""
        e, de, v_d, a_d = self._errors(s)
        sl = s.system.v_slices[self.side]
        tau[sl] += s.M[sl, sl] @ a_d + s.C[sl, sl] @ v_d - self.Kd @ de - self.Kp @ e

    def storage(self, s: LoopState) -> float:
        """½ eᵀ K_p e [J]."""
        e = self._errors(s)[0]
        return 0.5 * float(e @ self.Kp @ e)

    def dissipation(self, s: LoopState) -> float:
        """ėᵀ K_d ė [W]."""
        de = self._errors(s)[1]
        return float(de @ self.Kd @ de)

    def reference_velocity(self, side: int, t: float) -> Vector | None:
        """q̇_d(t) for this arm: its kinetic storage is ½ ėᵀ M ė."""
        return self.reference(t)[1] if side == self.side else None

    def conditions(self, terms: Sequence[Term] = (), system: DualArm | None = None
                   ) -> tuple[Condition, ...]:
        """Gravity compensated on this arm, and mirrored references under a coupling.

        The kinetic storage ½ ėᵀ M ė balances against the plant's gravity only when g is
        compensated on the arm (otherwise q̇_dᵀ g(q) is unaccounted work); a coupling on top
        needs both arms tracking mirrored references q_dL = S q_dR.
        """
        out: list[Condition] = []
        planar = system is not None and system.planar  # g ≡ 0: nothing to compensate
        compensated = any(isinstance(t, GravityCompensation) and t.side == self.side
                          for t in terms)
        if terms and not planar and not compensated:
            gname = "gravity compensated on the tracking arm"
            out.append(Condition(gname, False, f"the tracking storage needs {gname} (the "
                                 "reference does work q̇_dᵀ g otherwise)",
                                 "add GravityCompensation on that arm", gain=False))
        couplings = [t for t in terms if t.coupling_sign_map() is not None]
        if not couplings:
            return tuple(out)
        name = "q_dL(t) = S q_dR(t) for the coupled tracking laws"
        other = [t for t in terms if isinstance(t, JointTracking) and t.side != self.side]
        if not other:
            return (*out, Condition(name, False, "the coupling's storage needs both laws in "
                                    "the same error coordinates (a tracking law on one arm "
                                    "only)", "track on both arms", gain=False))
        left, right = (self, other[0]) if self.side == 0 else (other[0], self)
        S = couplings[0].sign_map
        for t in REFERENCE_CHECK_TIMES:
            ql, vl, _ = left.reference(t)
            qr, vr, _ = right.reference(t)
            if not (np.allclose(ql, S * qr, atol=1e-12) and np.allclose(vl, S * vr, atol=1e-12)):
                return (*out, Condition(
                    name, False, f"the coupled tracking laws need q_dL(t) = S q_dR(t) (and "
                    f"the same for velocities); at t = {t} s they differ by "
                    f"{float(np.abs(ql - S * qr).max()):.3g} rad", "mirror the references",
                    gain=False))
        return (*out, Condition(name, True, gain=False))

    @classmethod
    def example(cls, system: DualArm) -> JointTracking:
        """Tracking of a slow sinusoid on the left arm."""
        n = system.left.nv
        amp, w = np.linspace(0.3, 0.1, n), 1.3

        def ref(t: float) -> tuple[Vector, Vector, Vector]:
            return (amp * np.sin(w * t), amp * w * np.cos(w * t), -amp * w * w * np.sin(w * t))

        return cls.create(system, 0, np.linspace(8.0, 2.0, n), np.linspace(2.0, 1.0, n), ref)
