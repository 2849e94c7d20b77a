r"""The wave-variable channel (Niemeyer & Slotine; SPEC §6.1).

Each arm i has a port with velocity ẋ_L = v_L, ẋ_R = S v_R and wave impedance b (diagonal,
b_k > 0). It receives the wave r_i the other side sent, r_L(t) = o_R(t − T_RL),
r_R(t) = o_L(t − T_LR), and sends o_i = √(2b) ẋ_i − r_i. The port force into the channel is
F_i = b ẋ_i − √(2b) r_i, so the arms feel

.. math:: \tau_L = -b\,v_L + \sqrt{2b}\,r_L, \qquad \tau_R = -b\,v_R + \sqrt{2b}\,S\,r_R,

and the power into the channel is ẋᵀF = ½ oᵀo − ½ rᵀr. The channel stores the energy in
transit,

.. math:: V = \tfrac12 \int_{t-T_{LR}}^{t} o_L^T o_L + \tfrac12 \int_{t-T_{RL}}^{t} o_R^T o_R \ge 0,

and dissipates nothing: for constant delays its storage balances the arms' power exactly
(passive for any delay). For time-varying delays it gains ½ (Ṫ_LR r_Rᵀr_R + Ṫ_RL r_Lᵀr_L):
the :meth:`supply`.
Only velocities travel, so the pair may drift apart in position; reports give e(t).

The outgoing waves are signals of the run: they are recorded in the history beside q and v.
On the compiled engine the channel is a :class:`~coopreach.terms.primitives.WaveBlock`
(coopreach/_native/wave.cpp repeats these formulas), which records the waves in the engine's
past and computes the storage and supply at the samples during the run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from .._checks import Vector
from ..delays.profiles import DelayProfile
from ..exceptions import GainError
from .base import Condition, LoopState, Samples, Term
from .delayed_base import DelayedCoupling, window_integral
from .primitives import WaveBlock
from .registry import register_term

if TYPE_CHECKING:
    from ..delays.history import History
    from ..system.dual_arm import DualArm


@register_term
@dataclass(frozen=True, eq=False)
class WaveChannel(DelayedCoupling):
    """Wave-variable coupling; K_left = K_right = diag(b), the wave impedance [N·m·s/rad]."""

    kind: ClassVar[str] = "wave_channel"
    live_storage: ClassVar[bool] = True

    def __post_init__(self) -> None:
        b = np.diag(self.K_left)
        if np.any(np.abs(self.K_left - np.diag(b)) > 0) or np.any(b <= 0):
            raise GainError(f"the wave impedance b must be diagonal with b_k > 0; received "
                            f"{np.round(self.K_left, 6).tolist()}; use a diagonal K_d λ")

    @property
    def b(self) -> Vector:
        """Wave impedance per joint (n,) [N·m·s/rad]."""
        return np.diag(self.K_left).copy()

    @property
    def signals_size(self) -> int:
        """The outgoing waves o_L, o_R (2n,) recorded in the history."""
        return 2 * self.n

    def _waves_in(self, s: LoopState) -> tuple[Vector, Vector]:
        """(r_L, r_R): the waves arriving now."""
        h = s.history
        if h is None:
            return np.zeros(self.n), np.zeros(self.n)
        off = h.offsets[id(self)]
        n = self.n
        r_l = h.at(s.t - float(self.delay_left.T(s.t)))[off + n: off + 2 * n]
        r_r = h.at(s.t - float(self.delay_right.T(s.t)))[off: off + n]
        return r_l, r_r

    def delayed(self, s: LoopState) -> Vector:
        """(−b v_L + √(2b) r_L, −b v_R + √(2b) S r_R)."""
        out = np.zeros(s.system.nv)
        self.add_torque(s, out)
        return out

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """In place."""
        r_l, r_r = self._waves_in(s)
        vs, b = s.system.v_slices, self.b
        c = np.sqrt(2.0 * b)
        tau[vs[0]] += -b * s.v[vs[0]] + c * r_l
        tau[vs[1]] += -b * s.v[vs[1]] + c * self.sign_map * r_r

    def signals(self, t: float, q: Vector, v: Vector, a: Vector, history: History,
                system: DualArm) -> tuple[Vector, Vector]:
        """The outgoing waves (o_L, o_R) at a step point and their rates."""
        n, b = self.n, self.b
        c = np.sqrt(2.0 * b)
        off = history.offsets[id(self)]
        vs = system.v_slices
        tl, tr = t - float(self.delay_left.T(t)), t - float(self.delay_right.T(t))
        r_l = history.at(tl)[off + n: off + 2 * n]
        r_r = history.at(tr)[off: off + n]
        dr_l = (1.0 - float(self.delay_left.T_dot(t))) * history.rate_at(tl)[off + n:
                                                                             off + 2 * n]
        dr_r = (1.0 - float(self.delay_right.T_dot(t))) * history.rate_at(tr)[off: off + n]
        S = self.sign_map
        o = np.concatenate([c * v[vs[0]] - r_l, c * S * v[vs[1]] - r_r])
        do = np.concatenate([c * a[vs[0]] - dr_l, c * S * a[vs[1]] - dr_r])
        return o, do

    def storage(self, s: LoopState) -> float:
        """½ ∫ o_Lᵀo_L over (t − T_LR, t) + ½ ∫ o_Rᵀo_R over (t − T_RL, t) [J]."""
        h = s.history
        if h is None:
            return 0.0
        off, n = h.offsets[id(self)], self.n
        now = self._outgoing_now(s)
        total = 0.0
        for profile, col, o_now in ((self.delay_right, off, now[0]),
                                    (self.delay_left, off + n, now[1])):

            t_last = h.t_last
            known = bool(np.isfinite(t_last)) and t_last < s.t
            o_last = h.at(t_last)[col: col + n] if known else o_now

            def f(tt: float, col: int = col, o_now: Vector = o_now, o_last: Vector = o_last,
                  t_last: float = t_last, known: bool = known) -> float:
                # the recorded past, then linear from its last point to o_now at t (the step
                # not recorded yet; a constant o_now there left 2.9e-5 J in the balance at
                # 1 ms, 1.0e-5 J linear)
                if tt <= t_last:
                    o = h.at(tt)[col: col + n]
                elif known:
                    o = o_last + ((tt - t_last) / (s.t - t_last)) * (o_now - o_last)
                else:
                    o = o_now
                return 0.5 * float(o @ o)

            total += window_integral(s, s.t - float(profile.T(s.t)), f)
        return total

    def _outgoing_now(self, s: LoopState) -> tuple[Vector, Vector]:
        r_l, r_r = self._waves_in(s)
        c = np.sqrt(2.0 * self.b)
        vs = s.system.v_slices
        return c * s.v[vs[0]] - r_l, c * self.sign_map * s.v[vs[1]] - r_r

    def storage_time_rate(self, s: LoopState) -> float:
        """½ o_Lᵀo_L − ½ (1 − Ṫ_LR) r_Rᵀr_R + ½ o_Rᵀo_R − ½ (1 − Ṫ_RL) r_Lᵀr_L [W]."""
        r_l, r_r = self._waves_in(s)
        o_l, o_r = self._outgoing_now(s)
        return 0.5 * float(o_l @ o_l + o_r @ o_r
                           - (1.0 - float(self.delay_right.T_dot(s.t))) * (r_r @ r_r)
                           - (1.0 - float(self.delay_left.T_dot(s.t))) * (r_l @ r_l))

    def supply(self, s: LoopState) -> float:
        """½ (Ṫ_LR r_Rᵀr_R + Ṫ_RL r_Lᵀr_L) [W]: zero for constant delays."""
        r_l, r_r = self._waves_in(s)
        return 0.5 * float(float(self.delay_right.T_dot(s.t)) * (r_r @ r_r)
                           + float(self.delay_left.T_dot(s.t)) * (r_l @ r_l))

    def supply_samples(self, samples: Samples) -> Vector:
        """Zero for constant delays; time-varying delays are evaluated during the run."""
        if self.delay_left.is_constant and self.delay_right.is_constant:
            return np.zeros(len(samples.t))
        raise NotImplementedError("the wave channel's supply is computed during the run")

    def storage_samples(self, samples: Samples) -> Vector:
        """The channel's energy is computed during the run (``live_storage``).

        On the compiled engine its :class:`~coopreach.terms.primitives.WaveBlock` does it.
        """
        raise NotImplementedError("the wave channel's storage is computed during the run")

    def conditions(self, terms: Sequence[Term] = (), system: DualArm | None = None
                   ) -> tuple[Condition, ...]:
        """Equal impedance both ways; passivity for constant delays (recorded)."""
        out = list(super().conditions(terms, system))
        const = self.delay_left.is_constant and self.delay_right.is_constant
        out.append(Condition("constant delays (wave channel passive)", const, "" if const else
                             "the delays vary in time: the wave channel may gain "
                             "½ Ṫ rᵀr (reported as supply)", "use constant delays",
                             gain=False))
        return tuple(out)

    def primitives(self, system: DualArm) -> tuple[WaveBlock]:
        """The whole channel as one wave block (torques, recorded waves, storage, supply)."""
        return (WaveBlock(self.b, np.asarray(self.sign_map, dtype=float).copy(),
                          self.delay_left, self.delay_right),)

    @classmethod
    def example(cls, system: DualArm) -> WaveChannel:
        """Mirror channel with unequal constant delays."""
        n = system.left.nv
        B = np.diag(np.linspace(1.0, 0.3, n))
        return cls(-np.ones(n), B, B.copy(), delay_left=DelayProfile.constant(0.03),
                   delay_right=DelayProfile.constant(0.05))
