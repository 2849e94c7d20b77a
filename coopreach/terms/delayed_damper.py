r"""The delayed velocity coupling (Chopra & Spong; SPEC §6.1).

.. math::

    \bar\tau_L = -D_c\,(v_L - \mu_{RL} S\,v_R(t - T_{RL})), \qquad
    \bar\tau_R = -D_c\,(v_R - \mu_{LR} S\,v_L(t - T_{LR})),

one D_c both ways, μ = √(1 − Ṫ) with ``modulate`` (else 1). Its storage is half the
Krasovskii functional's window part,

.. math::

    V = \tfrac12 \int_{t-T_{LR}}^{t} v_L^T D_c v_L
      + \tfrac12 \int_{t-T_{RL}}^{t} v_R^T D_c v_R,

so that with the arms' storages V_L + V_R (half of V_K = 2(V_L + V_R) + ∫…) the loop obeys

.. math::

    \dot V = -\sum v_i^T K_{d,i} v_i - \tfrac12 |v_L - \mu S v_R(t - T_{RL})|^2_{D_c}
             - \tfrac12 |v_R - \mu S v_L(t - T_{LR})|^2_{D_c}

exactly for constant delays, and for time-varying delays with the modulation. Without it
dV/dt gains +½ Ṫ ``|v(t − T)|²`` (in D_c) per direction: the term's :meth:`supply`.
(The completed squares need S D_c S = D_c: true for diagonal D_c or S = ±I; checked.)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from scipy.interpolate import CubicSpline

from .._checks import Vector
from ..delays.profiles import DelayProfile
from .base import Condition, LoopState, Samples, Term
from .delayed_base import DelayedCoupling, window_integral
from .primitives import DelayedJointBlock, LinearJointBlock, arm_block
from .registry import register_term

if TYPE_CHECKING:
    from ..system.dual_arm import DualArm

@register_term
@dataclass(frozen=True, eq=False)
class DelayedDamper(DelayedCoupling):
    """Velocity coupling across a delayed channel; D_c damping [N·m·s/rad].

    ``modulate`` scales each received velocity by √(1 − Ṫ).
    """

    modulate: bool = False
    kind: ClassVar[str] = "delayed_damper"
    live_storage: ClassVar[bool] = True
    """On the Python path the window storage is evaluated during the run, from the past."""

    def _received(self, s: LoopState) -> tuple[Vector, Vector, float, float]:
        vr_d, vl_d = self.received(s, "v")
        mu_l, mu_r = self.modulation(s.t) if self.modulate else (1.0, 1.0)
        return vr_d, vl_d, float(mu_l), float(mu_r)

    def delayed(self, s: LoopState) -> Vector:
        """(−D_c (v_L − μ S v_R^d), −D_c (v_R − μ S v_L^d))."""
        out = np.zeros(s.system.nv)
        self.add_torque(s, out)
        return out

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """In place."""
        vr_d, vl_d, mu_l, mu_r = self._received(s)
        vs, S, D = s.system.v_slices, self.sign_map, self.K_c
        tau[vs[0]] -= D @ (s.v[vs[0]] - mu_l * S * vr_d)
        tau[vs[1]] -= D @ (s.v[vs[1]] - mu_r * S * vl_d)

    def dissipation(self, s: LoopState) -> float:
        """½ aᵀ D_c a + ½ bᵀ D_c b, a = v_L − μ S v_R^d, b = v_R − μ S v_L^d [W]."""
        vr_d, vl_d, mu_l, mu_r = self._received(s)
        vs, S, D = s.system.v_slices, self.sign_map, self.K_c
        a = s.v[vs[0]] - mu_l * S * vr_d
        b = s.v[vs[1]] - mu_r * S * vl_d
        return 0.5 * float(a @ D @ a + b @ D @ b)

    def _windows(self) -> tuple[tuple[DelayProfile, int], ...]:
        # the left arm's velocity is in transit for T_LR, the right arm's for T_RL
        return ((self.delay_right, 0), (self.delay_left, 1))

    def storage(self, s: LoopState) -> float:
        """½ ∫_{t−T_LR}^{t} v_Lᵀ D_c v_L + ½ ∫_{t−T_RL}^{t} v_Rᵀ D_c v_R [J], from the history."""
        sys_ = s.system
        total = 0.0
        for profile, side in self._windows():
            sl = slice(sys_.nq + sys_.v_slices[side].start, sys_.nq + sys_.v_slices[side].stop)
            v_now = s.v[sys_.v_slices[side]]

            def f(tt: float, sl: slice = sl, v_now: Vector = v_now) -> float:
                h = s.history
                v = h.at(tt)[sl] if h is not None and tt <= h.t_last else v_now
                return 0.5 * float(v @ self.K_c @ v)

            total += window_integral(s, s.t - float(profile.T(s.t)), f)
        return total

    def storage_time_rate(self, s: LoopState) -> float:
        """½ f(t) − ½ (1 − Ṫ) f(t − T) per window, f = vᵀ D_c v [W]."""
        vr_d, vl_d = self.received(s, "v")
        vs, D = s.system.v_slices, self.K_c
        vl, vr = s.v[vs[0]], s.v[vs[1]]
        Td_r, Td_l = float(self.delay_right.T_dot(s.t)), float(self.delay_left.T_dot(s.t))
        return 0.5 * float(vl @ D @ vl - (1.0 - Td_r) * (vl_d @ D @ vl_d)
                           + vr @ D @ vr - (1.0 - Td_l) * (vr_d @ D @ vr_d))

    def supply(self, s: LoopState) -> float:
        """½ Ṫ_RL v_R^dᵀ D_c v_R^d + ½ Ṫ_LR v_L^dᵀ D_c v_L^d [W]; 0 with the modulation."""
        if self.modulate:
            return 0.0
        vr_d, vl_d = self.received(s, "v")
        D = self.K_c
        return 0.5 * float(self.delay_left.T_dot(s.t) * (vr_d @ D @ vr_d)
                            + self.delay_right.T_dot(s.t) * (vl_d @ D @ vl_d))

    def supply_samples(self, samples: Samples) -> Vector:
        """:meth:`supply` at every sample [W]."""
        if self.modulate:
            return np.zeros(len(samples.t))
        vr_d, vl_d = self.received_samples(samples, "v")
        D, t = self.K_c, samples.t
        return 0.5 * (self.delay_left.T_dot(t) * np.einsum("ni,ij,nj->n", vr_d, D, vr_d)
                       + self.delay_right.T_dot(t) * np.einsum("ni,ij,nj->n", vl_d, D, vl_d))

    def storage_samples(self, samples: Samples) -> Vector:
        """The window integrals at every sample [J], from a spline of f = vᵀ D_c v."""
        t = samples.t
        out = np.zeros(len(t))
        if len(t) < 2:
            return out
        for profile, side in self._windows():
            v = samples.v_of(side)
            f = np.einsum("ni,ij,nj->n", v, self.K_c, v)
            F = CubicSpline(t, f).antiderivative()
            lo = np.maximum(t - profile.T(t), t[0])
            # before t = 0 the velocity is v(0): f(0) per second
            before = np.maximum(t[0] - (t - profile.T(t)), 0.0) * f[0]
            out += 0.5 * (F(t) - F(lo) + before)
        return out

    def conditions(self, terms: Sequence[Term] = (), system: DualArm | None = None
                   ) -> tuple[Condition, ...]:
        """D_L = D_R, D_c ⪰ 0, S D_c S = D_c; constant delays or the modulation."""
        out = list(super().conditions(terms, system))
        Sm = np.diag(self.sign_map)
        sym = bool(np.allclose(Sm @ self.K_c @ Sm, self.K_c, rtol=0.0,
                               atol=1e-12 * max(1.0, float(np.abs(self.K_c).max()))))
        out.append(Condition("S D_c S = D_c", sym, "" if sym else (
            "the Krasovskii storage needs S D_c S = D_c; received a D_c that couples joints "
            "of opposite signs in S"), "use a diagonal D_c"))
        varying = not (self.delay_left.is_constant and self.delay_right.is_constant)
        ok = self.modulate or not varying
        out.append(Condition("constant delays, or the √(1 − Ṫ) modulation", ok, "" if ok else (
            "the delays vary in time and the received velocities are not scaled by "
            "√(1 − Ṫ): the Krasovskii storage may rise by ½ Ṫ v(t − T)ᵀ D_c v(t − T)"),
            "set modulate=True (delay_modulation = true)", gain=False))
        return tuple(out)

    def primitives(self, system: DualArm) -> tuple[LinearJointBlock, DelayedJointBlock,
                                                  DelayedJointBlock]:
        """Own-arm damping D_c (dissipating ½ vᵀ D_c v each) and the received velocities."""
        nv, vs, S = system.nv, system.v_slices, self.sign_map
        Sm = np.diag(S)
        D = self.K_c
        B = arm_block(nv, vs[0], D) + arm_block(nv, vs[1], D)
        H = Sm @ D @ Sm
        return (LinearJointBlock(np.zeros((nv, nv)), B, np.zeros(nv), 0.5 * B),
                DelayedJointBlock(0, 1, "v", D @ Sm, self.delay_left, self.modulate, H),
                DelayedJointBlock(1, 0, "v", D @ Sm, self.delay_right, self.modulate, H))

    @classmethod
    def example(cls, system: DualArm) -> DelayedDamper:
        """Mirror damper, modulated, over a sine and a jitter delay."""
        n = system.left.nv
        D = np.diag(np.linspace(1.0, 0.2, n))
        return cls(-np.ones(n), D, D.copy(), delay_left=DelayProfile.sine(0.05, 0.02, 3.0),
                   delay_right=DelayProfile.jitter(0.04, 0.01, 0.2, seed=3), modulate=True)
