r"""The delayed spring coupling, P+d (Nuño et al.; SPEC §6.1).

.. math::

    \bar\tau_L = -K_c\,(q_L - S\,q_R(t - T_{RL})), \qquad
    \bar\tau_R = +S K_c\,(q_L(t - T_{LR}) - S\,q_R).

The arms' own damping K_d is the "d". Its storage is V_c = ½ eᵀ K_c e of the undelayed
e = q_L − S q_R (V of §3.3); the delay adds the cross terms

.. math:: -v_L^T K_c S \,(q_R - q_R(t - T_{RL})) - v_R^T S K_c\,(q_L - q_L(t - T_{LR})),

reported as the term's :meth:`supply` (note ∫_{t−T}^{t} v = q(t) − q(t − T)). With
K_c = k_c I and b_i the smallest eigenvalue of K_d,i, stability for delays up to T̄ follows
from the sufficient condition 4 b_L b_R > k_c² (T̄_LR + T̄_RL)², checked here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from .._checks import Vector
from ..delays.profiles import DelayProfile
from .base import Condition, LoopState, Samples, Term, quadratic_samples
from .delayed_base import DelayedCoupling, smallest_damping
from .primitives import DelayedJointBlock, LinearJointBlock, arm_block
from .registry import register_term

if TYPE_CHECKING:
    from ..system.dual_arm import DualArm


@register_term
@dataclass(frozen=True, eq=False)
class DelayedSpring(DelayedCoupling):
    """Spring on e = q_L − S q_R(t − T) across a delayed channel; K_c stiffness [N·m/rad]."""

    kind: ClassVar[str] = "delayed_spring"

    def conservative(self, s: LoopState) -> Vector:
        """(−K_c e, +S K_c e), e undelayed: minus the gradient of ½ eᵀ K_c e."""
        return self.apply(s, self.errors(s)[0])

    def delayed(self, s: LoopState) -> Vector:
        """(K_c S (q_R(t − T_RL) − q_R), S K_c (q_L(t − T_LR) − q_L))."""
        qr_d, ql_d = self.received(s, "q")
        sl = s.system.q_slices
        S = self.sign_map
        out = np.zeros(s.system.nv)
        out[s.system.v_slices[0]] = self.K_left @ (S * (qr_d - s.q[sl[1]]))
        out[s.system.v_slices[1]] = S * (self.K_right @ (ql_d - s.q[sl[0]]))
        return out

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """In place: (−K_c (q_L − S q_R^d), +S K_c (q_L^d − S q_R))."""
        qr_d, ql_d = self.received(s, "q")
        sl, vs = s.system.q_slices, s.system.v_slices
        S = self.sign_map
        tau[vs[0]] -= self.K_left @ (s.q[sl[0]] - S * qr_d)
        tau[vs[1]] += S * (self.K_right @ (ql_d - S * s.q[sl[1]]))

    def storage(self, s: LoopState) -> float:
        """½ eᵀ K_c e [J] (V_c of §3.3, undelayed e)."""
        e = self.errors(s)[0]
        return 0.5 * float(e @ self.K_c @ e)

    def storage_samples(self, samples: Samples) -> Vector:
        """½ eᵀ K_c e at every sample [J]."""
        return quadratic_samples(self.error(samples.q_of(0), samples.q_of(1)), self.K_c)

    def supply(self, s: LoopState) -> float:
        """The delay cross terms vᵀ (delayed part) [W]."""
        return float(s.v @ self.delayed(s))

    def supply_samples(self, samples: Samples) -> Vector:
        """The cross terms at every sample [W], the past interpolated from the samples."""
        qr_d, ql_d = self.received_samples(samples, "q")
        S = self.sign_map
        vl, vr = samples.v_of(0), samples.v_of(1)
        left = np.einsum("ni,ij,nj->n", vl, self.K_left, S * (qr_d - samples.q_of(1)))
        right = np.einsum("ni,ij,nj->n", S * vr, self.K_right, ql_d - samples.q_of(0))
        return left + right

    def conditions(self, terms: Sequence[Term] = (), system: DualArm | None = None
                   ) -> tuple[Condition, ...]:
        """K_L = K_R, K_c ⪰ 0 and 4 b_L b_R > k_c² (T̄_LR + T̄_RL)²."""
        out = list(super().conditions(terms, system))
        out.append(delay_condition(self.K_c, self.delay_left, self.delay_right,
                                   smallest_damping(terms, 0), smallest_damping(terms, 1)))
        return tuple(out)

    def primitives(self, system: DualArm) -> tuple[LinearJointBlock, DelayedJointBlock,
                                                  DelayedJointBlock]:
        """Own-arm stiffness in a linear block, the received positions in delayed blocks."""
        nv, vs, S = system.nv, system.v_slices, self.sign_map
        Sm = np.diag(S)
        A = arm_block(nv, vs[0], self.K_left) + arm_block(nv, vs[1], Sm @ self.K_right @ Sm)
        zero = np.zeros((nv, nv))
        return (LinearJointBlock(A, zero, np.zeros(nv), zero.copy()),
                DelayedJointBlock(0, 1, "q", self.K_left @ Sm, self.delay_left),
                DelayedJointBlock(1, 0, "q", Sm @ self.K_right, self.delay_right))

    @classmethod
    def example(cls, system: DualArm) -> DelayedSpring:
        """A mixed sign map, a non-diagonal stiffness, a sine and a constant delay.

        Soft enough for light damping: k_c (T̄_LR + T̄_RL)/2 ≈ 0.1.
        """
        n = system.left.nv
        K = np.diag(np.linspace(2.0, 0.5, n)) + 0.05 * (np.ones((n, n)) - np.eye(n))
        S = np.where(np.arange(n) % 2 == 0, -1.0, 1.0)
        return cls(S, K, K.copy(), delay_left=DelayProfile.sine(0.05, 0.02, 3.0),
                   delay_right=DelayProfile.constant(0.03))


def delay_condition(K_c: np.ndarray, delay_left: DelayProfile, delay_right: DelayProfile,
                    b_left: float, b_right: float) -> Condition:
    """The sufficient condition 4 b_L b_R > k_c² (T̄_LR + T̄_RL)² (k_c = λ_max(K_c))."""
    k_c = float(np.linalg.eigvalsh(0.5 * (K_c + K_c.T)).max())
    T_sum = delay_left.T_max + delay_right.T_max
    name = "4 b_L b_R > k_c² (T̄_LR + T̄_RL)²"
    # compared as 2 √(b_L b_R) > k_c T: squaring a huge delay would overflow
    holds = T_sum == 0.0 or 2.0 * np.sqrt(max(b_left * b_right, 0.0)) > k_c * T_sum
    b_need = 0.5 * k_c * T_sum
    with np.errstate(over="ignore"):
        need = np.square(np.float64(k_c * T_sum))
    msg = "" if holds else (
        f"the delayed spring needs {name}: received b_L = {b_left:.6g}, b_R = {b_right:.6g} "
        f"N·m·s/rad (smallest eigenvalues of K_d), k_c = {k_c:.6g} N·m/rad, T̄_LR + T̄_RL = "
        f"{T_sum:.6g} s, so 4 b_L b_R = {4 * b_left * b_right:.6g} <= {need:.6g}")
    fix = (f"raise the arms' damping to b > k_c (T̄_LR + T̄_RL)/2 = {b_need:.6g} N·m·s/rad "
           f"(equal arms), lower the coupling stiffness below "
           f"{2 * np.sqrt(max(b_left * b_right, 0.0)) / T_sum if T_sum else np.inf:.6g} "
           "N·m/rad, or shorten the delays")
    return Condition(name, bool(holds), msg, fix)
