r"""What every coupling across a delayed channel shares (SPEC §6.1).

Each arm receives the other arm's signal late: the left arm sees the right arm's state at
t − T_RL(t) (``delay_left``), the right arm sees the left arm's at t − T_LR(t)
(``delay_right``). Before t = 0 a signal is its value at t = 0. The past comes from the run's
:class:`~coopreach.delays.history.History` (``LoopState.history``), or after a run from the samples
(:meth:`~coopreach.terms.base.Samples.past`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from .._checks import Matrix, Vector
from ..delays.profiles import DelayProfile
from ..exceptions import OptionError
from .base import LoopState, Samples, Term
from .coupling_base import SignMapCoupling
from .damping import JointDamping

if TYPE_CHECKING:
    pass


def _no_delay() -> DelayProfile:
    return DelayProfile.constant(0.0)


@dataclass(frozen=True, eq=False)
class DelayedCoupling(SignMapCoupling):
    """A coupling through e = q_L − S q_R whose signals cross a delayed channel.

    Parameters
    ----------
    sign_map, K_left, K_right, names :
        As :class:`~coopreach.terms.coupling_base.SignMapCoupling`.
    delay_left : DelayProfile
        T_RL(t): delay of the right arm's signal as the left arm receives it [s].
    delay_right : DelayProfile
        T_LR(t): delay of the left arm's signal as the right arm receives it [s].
    """

    delay_left: DelayProfile = field(default_factory=_no_delay)
    delay_right: DelayProfile = field(default_factory=_no_delay)
    kind: ClassVar[str] = ""
    needs: ClassVar[frozenset[str]] = frozenset({"history"})

    def delays(self) -> tuple[DelayProfile, DelayProfile]:
        """(T_RL, T_LR)."""
        return (self.delay_left, self.delay_right)

    def describe(self) -> str:
        """``kind(S=[...], T_RL: ..., T_LR: ...)``."""
        return (f"{self.kind}(S={self.sign_map.astype(int).tolist()}, "
                f"T_RL {self.delay_left.describe()}, T_LR {self.delay_right.describe()})")

    # ---- the past ------------------------------------------------------------------------
    def _row(self, s: LoopState, profile: DelayProfile) -> Vector | None:
        if profile.is_zero:
            return None
        if s.history is None:
            raise OptionError(
                f"the {self.kind} term reads the past, and this state has no history; "
                "evaluate it inside a run (coopreach.simulate) or give LoopState.history")
        return s.history.at(s.t - float(profile.T(s.t)))

    def received(self, s: LoopState, signal: str) -> tuple[Vector, Vector]:
        """(z_R(t − T_RL), z_L(t − T_LR)): what the left and the right arm receive.

        ``signal`` is ``"q"`` [rad] or ``"v"`` [rad/s].
        """
        sys_ = s.system
        out = []
        for profile, src in ((self.delay_left, 1), (self.delay_right, 0)):
            row = self._row(s, profile)
            if signal == "q":
                sl = sys_.q_slices[src]
                out.append(s.q[sl] if row is None else row[sl])
            else:
                sl = sys_.v_slices[src]
                out.append(s.v[sl] if row is None else row[sys_.nq + sl.start: sys_.nq
                                                           + sl.stop])
        return out[0], out[1]

    def received_samples(self, samples: Samples, signal: str) -> tuple[Vector, Vector]:
        """(N, n) each: what the left and the right arm received at every sample."""
        sys_ = samples.system
        out = []
        for profile, src in ((self.delay_left, 1), (self.delay_right, 0)):
            if profile.is_zero:
                z = samples.q_of(src) if signal == "q" else samples.v_of(src)
            else:
                q, v = samples.past(samples.t - profile.T(samples.t))
                z = q[:, sys_.q_slices[src]] if signal == "q" else v[:, sys_.v_slices[src]]
            out.append(z)
        return out[0], out[1]

    def modulation(self, t: float | Vector) -> tuple[float | Vector, float | Vector]:
        """(μ_L, μ_R) = (√(1 − Ṫ_RL), √(1 − Ṫ_LR)) at t."""
        return (np.sqrt(1.0 - self.delay_left.T_dot(t)),
                np.sqrt(1.0 - self.delay_right.T_dot(t)))



WINDOW_NODES = 8
"""Gauss–Legendre nodes per recorded step of a window integral (exact for the cubic past's
square, degree 6 < 2·8 − 1)."""


@functools.cache
def window_rule() -> tuple[Vector, Vector]:
    """The WINDOW_NODES-point Gauss–Legendre nodes and weights on [−1, 1] (computed once)."""
    return np.polynomial.legendre.leggauss(WINDOW_NODES)


def window_integral(s: LoopState, a: float, f: Callable[[float], float]) -> float:
    """∫_a^t f over the past [J]: Gauss–Legendre on each recorded step inside (a, t).

    The pieces break at every recorded step time (and at 0, where the constant past meets
    the motion), so each is smooth; ``f(τ)`` reads the past at τ.
    """
    b = s.t
    if not b > a:
        return 0.0
    inner = s.history.times_between(a, b) if s.history is not None else np.zeros(0)
    cuts = np.unique(np.concatenate([[a, b], inner, [0.0] if a < 0.0 < b else []]))
    nodes, weights = window_rule()
    total = 0.0
    for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        total += half * sum(w * f(mid + half * x) for x, w in zip(nodes, weights, strict=True))
    return total


def smallest_damping(terms: Sequence[Term], side: int) -> float:
    """b_i: the smallest eigenvalue of arm ``side``'s joint damping [N·m·s/rad].

    Summed over the joint-damping terms among ``terms``; 0 if the arm has none.
    """
    total: Matrix | None = None
    for t in terms:
        if isinstance(t, JointDamping) and t.side == side:
            Kd = np.asarray(t.Kd, dtype=float)
            total = Kd if total is None else total + Kd
    if total is None:
        return 0.0
    return float(np.linalg.eigvalsh(0.5 * (total + total.T)).min())
