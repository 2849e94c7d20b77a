r"""A joint-limit barrier (SPEC §6.2): zero away from the limits, infinite at them.

Within a margin δ of a limit, with the penetration d = q_j − (q_max,j − δ) (upper limit) or
d = (q_min,j + δ) − q_j (lower limit), d ∈ [0, δ):

.. math::

    P_j(d) = \frac{k}{2} \frac{d^2 \delta}{\delta - d}, \qquad
    \tau_j = \mp P_j'(d) = \mp \frac{k \delta\, d (2\delta - d)}{2 (\delta - d)^2}

P_j is C¹ at d = 0 (P = P' = 0, stiffness P'' = k at the onset) and grows without bound as
d → δ, i.e. as the joint reaches its limit. Added to a loop's storage V (plant energy plus
every term's storage), which does not increase and whose other parts are >= 0 (gravity
compensated, as in every built-in loop), it gives a guarantee: a run started inside the
limits with V(0) finite keeps P_j ≤ V(0) and hence

.. math::

    d \le d^* < \delta, \qquad d^* \text{ the root of } P_j(d^*) = V(0)

so **no joint ever reaches its limit**. A state at or beyond a limit has no storage: the
torque there is NaN, and a run stops as diverged.

Joints without finite limits (continuous joints, ``|limit|`` ≥ 10⁶ rad in the URDF) get no
barrier.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._checks import Vector, check_positive_float
from ..exceptions import DimensionError, GainError, OptionError
from .arm_term import ArmTerm, resolve_side
from .base import SIDES, LoopState, Samples, stacked
from .primitives import JointBarrierBlock
from .registry import register_term

if TYPE_CHECKING:
    from ..system.dual_arm import DualArm

UNLIMITED = 1e6
"""A URDF limit at or beyond ±1e6 rad is "no limit" (Pinocchio's default is ±1.8e308)."""
DEFAULT_MARGIN = 0.1
"""δ [rad] of the barrier by default: 5.7°, the band of a joint's range it acts in."""


def _barrier(gap: Vector, k: Vector, delta: float) -> tuple[Vector, Vector]:
    """(P, P') elementwise of the distance ``gap`` to the limit [rad] (d = δ − gap).

    0 for gap >= δ, NaN for gap <= 0 (at or beyond the limit) where k > 0. The gap is
    computed from q and the limit directly, so a joint exactly at its limit is NaN, not a
    round-off d < δ.
    """
    gap = np.asarray(gap, dtype=float)
    act = gap < delta
    out = np.zeros_like(gap), np.zeros_like(gap)
    if np.any(act):
        g = gap[act]
        ka = np.broadcast_to(k, gap.shape)[act]
        d = delta - g
        with np.errstate(divide="ignore", invalid="ignore"):
            beyond = np.where(ka > 0, np.nan, 0.0)  # a joint without a barrier has no limit here
            P = np.where(g > 0, 0.5 * ka * d * d * delta / g, beyond)
            dP = np.where(g > 0, ka * delta * d * (2 * delta - d) / (2 * g * g), beyond)
        out[0][act], out[1][act] = P, dP
    return out


@register_term
@dataclass(frozen=True, eq=False)
class JointLimitBarrier(ArmTerm):
    """τ_side = −∂P/∂q of the barrier P = Σ_j P_j at each limit; storage P [J].

    Parameters
    ----------
    side : int
        0 left, 1 right.
    lower, upper : ndarray, shape (n,)
        Joint limits [rad] (±inf: none).
    k : ndarray, shape (n,)
        Stiffness at the barrier's onset [N·m/rad], >= 0 (0: no barrier on that joint).
    margin : float
        δ [rad]: the barrier acts within δ of each limit, > 0 and below half the range.

    Notes
    -----
    Compiles as a :class:`~.primitives.JointBarrierBlock`.
    """

    side: int
    lower: Vector
    upper: Vector
    k: Vector
    margin: float = DEFAULT_MARGIN
    kind: ClassVar[str] = "joint_limit_barrier"

    @classmethod
    def create(cls, system: DualArm, side: Any, k: Any, margin: Any = DEFAULT_MARGIN,
               lower: Any = None, upper: Any = None) -> JointLimitBarrier:
        """The barrier of arm ``side`` at its URDF limits (or ``lower``/``upper`` [rad]).

        Raises
        ------
        DimensionError
            k, lower or upper not of the arm's n joints.
        GainError
            A negative or non-finite k.
        OptionError
            A margin <= 0, or a joint whose range is not wider than 2δ.
        """
        side = resolve_side(side)
        arm = (system.left, system.right)[side]
        n = arm.nv
        lo = np.array(arm.model.lowerPositionLimit if lower is None else lower, dtype=float)
        hi = np.array(arm.model.upperPositionLimit if upper is None else upper, dtype=float)
        k = np.broadcast_to(np.asarray(k, dtype=float), (n,)).copy() if np.ndim(k) == 0 \
            else np.asarray(k, dtype=float)
        for name, arr in (("lower limit", lo), ("upper limit", hi), ("barrier stiffness k", k)):
            if arr.shape != (n,):
                raise DimensionError(f"joint-limit barrier: the {name} of the {SIDES[side]} "
                                     f"arm has shape {arr.shape}, expected ({n},)")
        if not np.all(np.isfinite(k)) or np.any(k < 0):
            raise GainError(f"joint_limit_barrier stiffness must be finite and >= 0 "
                            f"[N·m/rad]; received {k.tolist()}")
        try:
            margin = check_positive_float(margin, "joint_limit_margin δ [rad]")
        except DimensionError as e:
            raise OptionError(str(e)) from None
        lo = np.where(lo <= -UNLIMITED, -np.inf, lo)
        hi = np.where(hi >= UNLIMITED, np.inf, hi)
        narrow = np.isfinite(lo) & np.isfinite(hi) & (hi - lo <= 2 * margin) & (k > 0)
        if np.any(narrow):
            j = int(np.flatnonzero(narrow)[0])
            names = list(arm.model.names)[1:]
            name = names[j] if len(names) == n else f"#{j}"
            raise OptionError(f"joint {name!r} of the {SIDES[side]} arm has the range [{lo[j]:g}, "
                              f"{hi[j]:g}] rad, not wider than twice the barrier's margin "
                              f"δ = {margin:g} rad; use a smaller joint_limit_margin_rad")
        return cls(side, lo, hi, k, margin)

    def gaps(self, q_side: Vector) -> tuple[Vector, Vector]:
        """(q_max − q, q − q_min) [rad]: the distances to each limit (inf: no limit)."""
        return self.upper - q_side, q_side - self.lower

    def check_inside(self, q_side: Vector) -> None:
        """Raise :class:`OptionError` if a barred joint of ``q_side`` (n,) [rad] is off-limits.

        At or beyond a limit the barrier has no storage, so a run cannot start there.
        """
        up, lo = self.gaps(np.asarray(q_side, dtype=float))
        bad = (self.k > 0) & ((up <= 0) | (lo <= 0))
        if np.any(bad):
            j = int(np.flatnonzero(bad)[0])
            raise OptionError(
                f"joint #{j} of the {SIDES[self.side]} arm starts at {q_side[j]:g} rad, at or "
                f"beyond its limits [{self.lower[j]:g}, {self.upper[j]:g}] rad, where the "
                "joint-limit barrier is infinite; start inside the limits or set "
                "joint_limit_barrier = 0")

    def conservative(self, s: LoopState) -> Vector:
        """−P'(d) at the upper limits + P'(d) at the lower ones, per joint."""
        up, lo = self.gaps(s.q_of(self.side))
        _, g_up = _barrier(up, self.k, self.margin)
        _, g_lo = _barrier(lo, self.k, self.margin)
        return stacked(s.system, self.side, g_lo - g_up)

    def storage(self, s: LoopState) -> float:
        """Σ_j P_j [J] (NaN at or beyond a limit)."""
        up, lo = self.gaps(s.q_of(self.side))
        return float(_barrier(up, self.k, self.margin)[0].sum()
                     + _barrier(lo, self.k, self.margin)[0].sum())

    def storage_samples(self, samples: Samples) -> Vector:
        """Σ_j P_j at every sample [J]."""
        up, lo = self.gaps(samples.q_of(self.side))
        return (_barrier(up, self.k, self.margin)[0].sum(axis=1)
                + _barrier(lo, self.k, self.margin)[0].sum(axis=1))

    def closest_approach(self, V0: float) -> Vector:
        """d* (n,) [rad]: the deepest penetration a storage V(0) [J] allows, per joint.

        The root in [0, δ) of P(d*) = V0, i.e. of k δ d² + 2 V0 d − 2 V0 δ = 0; δ for joints
        without a barrier.
        """
        k, dl, V0 = self.k, self.margin, float(V0)
        # the root 4 δ V0 / (2 V0 + √(4 V0² + 8 k δ² V0)), free of cancellation (δ at k = 0)
        return 4 * dl * V0 / (2 * V0 + np.sqrt(4 * V0 * V0 + 8 * k * dl * dl * V0))

    def primitives(self, system: DualArm) -> tuple[JointBarrierBlock]:
        """The barrier on the arm's joints (k = 0 elsewhere)."""
        nv, sl = system.nv, system.v_slices[self.side]
        lo, hi, k = np.full(nv, -np.inf), np.full(nv, np.inf), np.zeros(nv)
        lo[sl], hi[sl], k[sl] = self.lower, self.upper, self.k
        return (JointBarrierBlock(lo, hi, k, np.full(nv, self.margin)),)

    @classmethod
    def example(cls, system: DualArm) -> JointLimitBarrier:
        """Limits at ±2 rad with a 1 rad band on the left arm (active for random states)."""
        n = system.left.nv
        return cls.create(system, 0, np.linspace(5.0, 20.0, n), 1.0,
                          lower=np.full(n, -2.0), upper=np.full(n, 2.0))

    def describe(self) -> str:
        """``joint_limit_barrier(side, δ)``."""
        return f"{self.kind}({SIDES[self.side]}, δ={self.margin:g} rad)"
