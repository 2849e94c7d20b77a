r"""What every synchronisation coupling shares: the sign map S and e = q_L − S q_R (SPEC §3.2).

A coupling gives the left arm −K_L w and the right arm +S K_R w for a signal w built from
e or ė; the theorems need K_L = K_R (=: K_c) and K_c ⪰ 0. :class:`SignMapCoupling` holds S,
the two gains, the names the decks give them (for messages) and those two conditions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from .._checks import Matrix, Vector, all_close, check_positive_definite
from ..exceptions import GainError
from .base import Condition, LoopState, Term

if TYPE_CHECKING:
    from ..system.dual_arm import DualArm

GAIN_CONDITION_RTOL = 1e-9
"""Relative tolerance of the theorem's gain equality: gains typed as decimals agree to
round-off (1e-16); anything above 1e-9 is a real mismatch."""
MATCH_FIX = ("choose λ_LR, λ_RL so that the gains match (e.g. equal gains and λ_LR = λ_RL)")


@dataclass(frozen=True, eq=False)
class SignMapCoupling(Term):
    """A coupling through e = q_L − S q_R with gains K_L (left) and K_R (right).

    Parameters
    ----------
    sign_map : ndarray, shape (n,)
        Diagonal of S (±1).
    K_left, K_right : ndarray, shape (n, n)
        The gain each arm sees (stiffness [N·m/rad] or damping [N·m·s/rad]).
    names : tuple of str
        How the decks name K_L, K_R and K_c, for messages.
    """

    sign_map: Vector
    K_left: Matrix
    K_right: Matrix
    names: tuple[str, str, str] = ("K_L", "K_R", "K_c")
    kind: ClassVar[str] = ""

    @property
    def n(self) -> int:
        """Joints per arm."""
        return int(self.sign_map.shape[0])

    @property
    def K_c(self) -> Matrix:
        """The common gain of the theorem (K_c for springs, D_c for dampers): K_L."""
        return self.K_left

    def error(self, q_left: Vector, q_right: Vector) -> Vector:
        """e = q_L − S q_R (works on (n,) or (N, n))."""
        return q_left - self.sign_map * q_right

    def errors(self, s: LoopState) -> tuple[Vector, Vector]:
        """(e, ė) at the state."""
        sys_ = s.system
        ql, qr = s.q[sys_.q_slices[0]], s.q[sys_.q_slices[1]]
        vl, vr = s.v[sys_.v_slices[0]], s.v[sys_.v_slices[1]]
        return ql - self.sign_map * qr, vl - self.sign_map * vr

    def position_error(self, s: LoopState) -> Vector:
        """e = q_L − S q_R at the state (the hot path of springs)."""
        sl = s.system.q_slices
        return s.q[sl[0]] - self.sign_map * s.q[sl[1]]

    def apply(self, s: LoopState, w_left: Vector, w_right: Vector | None = None) -> Vector:
        """The stacked torque (−K_L w, +S K_R w) for the signal w (nv,) [N·m]."""
        w_right = w_left if w_right is None else w_right
        out = np.zeros(s.system.nv)
        out[s.system.v_slices[0]] = -(self.K_left @ w_left)
        out[s.system.v_slices[1]] = self.sign_map * (self.K_right @ w_right)
        return out

    def add_pair(self, s: LoopState, tau: Vector, w: Vector) -> None:
        """τ_L −= K_L w, τ_R += S K_R w, in place."""
        tau[s.system.v_slices[0]] -= self.K_left @ w
        tau[s.system.v_slices[1]] += self.sign_map * (self.K_right @ w)

    def describe(self) -> str:
        """``kind(S=[...])``."""
        return f"{self.kind}(S={self.sign_map.astype(int).tolist()})"

    def conditions(self, terms: Sequence[Term] = (), system: DualArm | None = None
                   ) -> tuple[Condition, ...]:
        """K_L = K_R (to :data:`GAIN_CONDITION_RTOL`) and K_c ⪰ 0."""
        a, b, c = self.names
        scale = max(float(np.max(np.abs(self.K_left))), float(np.max(np.abs(self.K_right))),
                    1e-300)
        equal = all_close(self.K_left, self.K_right, GAIN_CONDITION_RTOL * scale)
        out = [Condition(f"{a} = {b}", equal, "" if equal else (
            f"the theorem needs {a} = {b}; received {np.round(self.K_left, 6).tolist()} and "
            f"{np.round(self.K_right, 6).tolist()}"), MATCH_FIX)]
        out.append(psd_condition(self.K_left, c))
        return tuple(out)


def psd_condition(K: Matrix, name: str) -> Condition:
    """The condition "K is symmetric positive semi-definite", with the checker's message."""
    try:
        check_positive_definite(K, name, semi=True)
    except GainError as exc:
        return Condition(f"{name} ⪰ 0", False, str(exc), MATCH_FIX)
    return Condition(f"{name} ⪰ 0", True)
