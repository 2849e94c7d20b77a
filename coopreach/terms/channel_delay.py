r"""Any coupling term across a delayed channel: the delay belongs to the channel (SPEC §6.1).

A coupling term τ(q_L, q_R, v_L, v_R) written for the undelayed pair is run across the
channel by :class:`ChannelDelayed`, which evaluates it twice per state and keeps the
receiving arm's torque from each:

.. math::

    \tau_L(t) = \big[\tau(q_L(t), q_R(t - T_{RL}), v_L(t), v_R(t - T_{RL}))\big]_L, \qquad
    \tau_R(t) = \big[\tau(q_L(t - T_{LR}), q_R(t), v_L(t - T_{LR}), v_R(t))\big]_R,

T_RL = ``delay_left`` (the delay of the signal the left arm receives), T_LR = ``delay_right``.
End points, Jacobians and dynamics a term needs are computed at each mixed state. The past
comes from the run's :class:`~coopreach.history.History`, with the breakpoints and step bound
of the built-in delayed terms (the wrapper reports the channel's :meth:`~ChannelDelayed.delays`).

The storage and the dissipation stay the term's own, of the present (undelayed) state; what
the delay changes in the torque is the wrapper's ``delayed`` part, and its power

.. math:: \text{supply} = v^T \big(\tau_\text{delayed} - \tau(q(t), v(t))\big)

is reported as the built-in delayed spring reports its cross terms, so the audit
V(t) + ∫ dissipation − V(0) = ∫ supply still closes. For a linear spring this is exactly the
delayed spring (P+d) of :class:`~coopreach.terms.DelayedSpring`.

A term linear in (q, v) (its primitives are :class:`~coopreach.terms.LinearJointBlock`) runs on
the compiled engine: the blocks between the arms become
:class:`~coopreach.terms.DelayedJointBlock`; any other term takes the Python path. A term
that cannot cross the channel (it already has delays of its own, reads the past or camera
features, or says so with ``crosses_delay = False``) is refused: see :func:`across_channel`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from .._checks import Vector
from ..delays import DelayProfile
from ..exceptions import OptionError
from .base import Condition, LoopState, Samples, Term
from .primitives import (
    GravityBlock,
    JointBarrierBlock,
    JointTanhBlock,
    LinearJointBlock,
    TaskSpringBlock,
)

if TYPE_CHECKING:
    from ..system.dual_arm import DualArm
    from .primitives import Primitive

CARRIED = frozenset({"x", "J", "M", "C", "g"})
"""What a delayed term may need besides (q, v): functions of the state, computed at the
mixed state. The channel carries q and v only (no camera features, no term's own past)."""
OWN_ARM_PRIMITIVES = (TaskSpringBlock, GravityBlock, JointTanhBlock, JointBarrierBlock)
"""Primitives that read the receiving arm's own state only: the delay does not change them."""


def why_not_across_channel(term: Term) -> str | None:
    """Why ``term`` cannot run across a delayed channel, or ``None`` if it can."""
    if any(not p.is_zero for p in term.delays()) or term.signals_size:
        return "it already crosses a delayed channel of its own"
    if "history" in term.needs:
        return "it reads the run's past itself"
    if "features" in term.needs:
        return "it reads camera features, which the channel does not carry"
    if not term.crosses_delay:
        return "it declares crosses_delay = False (it reads signals the channel does not carry)"
    return None


def across_channel(term: Term, delay_left: DelayProfile, delay_right: DelayProfile) -> Term:
    """``term`` as it acts across the channel (T_RL = ``delay_left``, T_LR = ``delay_right``).

    A term of one arm (``part`` ``"left"`` or ``"right"``) or of the plant reads its own arm
    and is returned unchanged, as is any term when both delays are zero. A coupling term is
    wrapped in :class:`ChannelDelayed`.

    Raises
    ------
    OptionError
        A coupling term that cannot cross the channel (:func:`why_not_across_channel`).
    """
    if (delay_left.is_zero and delay_right.is_zero) or term.part != "coupling" or term.plant:
        return term
    why = why_not_across_channel(term)
    if why is not None:
        raise OptionError(
            f"the coupling term {term.describe()} cannot run across the delayed channel "
            f"(T_RL {delay_left.describe()}, T_LR {delay_right.describe()}): {why}; set the "
            "delays to 0 or leave the term out (it is never run undelayed)")
    return ChannelDelayed(term, delay_left, delay_right)


def term_delays(terms: Sequence[Term]) -> dict[str, dict[str, str]]:
    """``{term name: {"left": T_RL, "right": T_LR}}`` of the terms with delays, in words.

    The name is the term's kind (``#2``, ``#3``, … after it when several share one).
    """
    out: dict[str, dict[str, str]] = {}
    for t in terms:
        profiles = t.delays()
        if len(profiles) != 2 or all(p.is_zero for p in profiles):
            continue
        name, k = t.kind, 2
        while name in out:
            name, k = f"{t.kind}#{k}", k + 1
        out[name] = {"left": profiles[0].describe(), "right": profiles[1].describe()}
    return out


@dataclass(frozen=True, eq=False)
class ChannelDelayed(Term):
    """A coupling term whose inputs from the other arm arrive late (see the module).

    Parameters
    ----------
    inner : Term
        The coupling term as written for the undelayed pair (``part == "coupling"``).
    delay_left : DelayProfile
        T_RL(t): delay of the right arm's signal as the left arm receives it [s].
    delay_right : DelayProfile
        T_LR(t): delay of the left arm's signal as the right arm receives it [s].
    """

    inner: Term
    delay_left: DelayProfile
    delay_right: DelayProfile

    # ---- what it is ------------------------------------------------------------------------
    def __getattr__(self, name: str) -> Any:
        """The inner term's attributes (its gains, sign map, …), read through the wrapper."""
        if name.startswith("__") or name in ("inner", "delay_left", "delay_right"):
            raise AttributeError(name)  # (unpickling: before the fields exist)
        return getattr(self.inner, name)

    def coupling_sign_map(self) -> Vector | None:
        """The inner term's S."""
        return self.inner.coupling_sign_map()

    def target(self) -> tuple[int, str, Vector] | None:
        """The inner term's target (a coupling has none)."""
        return self.inner.target()

    def camera_rig(self) -> Any | None:
        """The inner term's rig (a term across the channel reads no camera)."""
        return self.inner.camera_rig()

    @property  # type: ignore[override]
    def kind(self) -> str:
        """The inner term's kind: reports name it as they name the undelayed term."""
        return self.inner.kind

    @property  # type: ignore[override]
    def needs(self) -> frozenset[str]:
        """The inner term's needs and the run's past."""
        return self.inner.needs | {"history"}

    @property  # type: ignore[override]
    def part(self) -> str:
        """The inner term's storage part (``"coupling"``)."""
        return self.inner.part

    def delays(self) -> tuple[DelayProfile, DelayProfile]:
        """(T_RL, T_LR)."""
        return (self.delay_left, self.delay_right)

    def describe(self) -> str:
        """The inner term's line and the channel's delays."""
        return (f"{self.inner.describe()} across the channel (T_RL "
                f"{self.delay_left.describe()}, T_LR {self.delay_right.describe()})")

    # ---- the mixed states --------------------------------------------------------------------
    def _mixed(self, s: LoopState, receiver: int, q_past: Vector, v_past: Vector
               ) -> LoopState:
        """The state with the other arm's (q, v) replaced by ``q_past``, ``v_past`` (stacked)."""
        sys_ = s.system
        src = 1 - receiver
        q, v = s.q.copy(), s.v.copy()
        q[sys_.q_slices[src]] = q_past[sys_.q_slices[src]]
        v[sys_.v_slices[src]] = v_past[sys_.v_slices[src]]
        return state_at(s.t, q, v, sys_, self.inner.needs, s.history)

    def _received(self, s: LoopState, receiver: int) -> LoopState:
        profile = (self.delay_left, self.delay_right)[receiver]
        if profile.is_zero:
            return s
        if s.history is None:
            raise OptionError(
                f"the coupling term {self.inner.describe()} across the delayed channel reads "
                "the past, and this state has no history; evaluate it inside a run "
                "(coopreach.simulate) or give LoopState.history")
        row = s.history.at(s.t - float(profile.T(s.t)))
        nq = s.system.nq
        return self._mixed(s, receiver, row[:nq], row[nq: nq + s.system.nv])

    def _channel_torque(self, s: LoopState, received: tuple[LoopState, LoopState]) -> Vector:
        out = np.zeros(s.system.nv)
        for receiver, sr in enumerate(received):
            tau = np.zeros(s.system.nv)
            self.inner.add_torque(sr, tau)
            sl = s.system.v_slices[receiver]
            out[sl] = tau[sl]
        return out

    # ---- torque ------------------------------------------------------------------------------
    def conservative(self, s: LoopState) -> Vector:
        """The inner term's, at the present state."""
        return self.inner.conservative(s)

    def dissipative(self, s: LoopState) -> Vector:
        """The inner term's, at the present state."""
        return self.inner.dissipative(s)

    def feedforward(self, s: LoopState) -> Vector:
        """The inner term's, at the present state."""
        return self.inner.feedforward(s)

    def delayed(self, s: LoopState) -> Vector:
        """What the delay changes: the channel's torque minus the inner term's at s."""
        return self.torque(s) - self.inner.torque(s)

    def torque(self, s: LoopState) -> Vector:
        """Each arm's torque from the inner term at the state it receives (nv,) [N·m]."""
        return self._channel_torque(s, (self._received(s, 0), self._received(s, 1)))

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """In place: the hot path."""
        tau += self.torque(s)

    # ---- energy ------------------------------------------------------------------------------
    def storage(self, s: LoopState) -> float:
        """The inner term's storage of the present state [J]."""
        return self.inner.storage(s)

    def storage_samples(self, samples: Samples) -> Vector:
        """The inner term's storage along the samples [J]."""
        return self.inner.storage_samples(samples)

    def dissipation(self, s: LoopState) -> float:
        """The inner term's dissipation of the present state [W]."""
        return self.inner.dissipation(s)

    def storage_time_rate(self, s: LoopState) -> float:
        """The inner term's [W]."""
        return self.inner.storage_time_rate(s)

    def supply(self, s: LoopState) -> float:
        """The inner term's supply plus the delay's: vᵀ (delayed part) [W]."""
        return self.inner.supply(s) + float(s.v @ self.delayed(s))

    def supply_samples(self, samples: Samples) -> Vector:
        """:meth:`supply` at every sample [W], the past interpolated from the samples."""
        t, sys_ = samples.t, samples.system
        N = len(t)
        out = np.asarray(self.inner.supply_samples(samples), dtype=float).copy()
        pasts = [None if p.is_zero else samples.past(t - p.T(t))
                 for p in (self.delay_left, self.delay_right)]
        needs = self.inner.needs
        for j in range(N):
            s = state_at(float(t[j]), samples.q[j], samples.v[j], sys_, needs)
            received = tuple(s if past is None else self._mixed(s, i, past[0][j], past[1][j])
                             for i, past in enumerate(pasts))
            d = self._channel_torque(s, received) - self.inner.torque(s)  # type: ignore[arg-type]
            out[j] += float(samples.v[j] @ d)
        return out

    def reference_velocity(self, side: int, t: float) -> Vector | None:
        """The inner term's."""
        return self.inner.reference_velocity(side, t)

    # ---- theory and compilation ------------------------------------------------------------
    def conditions(self, terms: Sequence[Term] = (), system: DualArm | None = None
                   ) -> tuple[Condition, ...]:
        """The inner term's, and a note: its theorem does not cover the delay."""
        note = Condition(
            "a stability theorem across the delay", False,
            f"the coupling term {self.inner.kind!r} runs across a delayed channel, which its "
            "own theorem does not cover (the run reports the power the delay injects as "
            "supply_work_J)", "use a built-in delayed coupling (spring, velocity, wave) for "
            "a proof", gain=False)
        return (*self.inner.conditions(terms, system), note)

    def primitives(self, system: DualArm) -> tuple[Primitive, ...] | None:
        """The inner term's, its blocks between the arms as delayed blocks; or ``None``.

        Compiles when every primitive of the inner term is a linear block or reads the
        receiving arm's own state only (:data:`OWN_ARM_PRIMITIVES`).
        """
        from .primitives import DelayedJointBlock

        inner = self.inner.primitives(system)
        if inner is None:
            return None
        out: list[Primitive] = []
        vs = system.v_slices
        for p in inner:
            if isinstance(p, OWN_ARM_PRIMITIVES):
                out.append(p)
                continue
            if not isinstance(p, LinearJointBlock):
                return None
            A, B = np.array(p.A, dtype=float), np.array(p.B, dtype=float)
            for receiver, profile in ((0, self.delay_left), (1, self.delay_right)):
                if profile.is_zero:
                    continue
                r, c = vs[receiver], vs[1 - receiver]
                for signal, M in (("q", A), ("v", B)):
                    G = -M[r, c].copy()
                    M[r, c] = 0.0
                    if np.any(G):
                        out.append(DelayedJointBlock(receiver, 1 - receiver, signal, G,
                                                     profile))
            out.append(replace(p, A=A, B=B))
        return tuple(out)

    @classmethod
    def example(cls, system: DualArm) -> ChannelDelayed:
        """The coupling spring's example across a sine and a constant delay."""
        from .coupling_spring import CouplingSpring

        return cls(CouplingSpring.example(system), DelayProfile.sine(0.05, 0.02, 3.0),
                   DelayProfile.constant(0.03))


def state_at(t: float, q: Vector, v: Vector, system: DualArm, needs: frozenset[str],
             history: Any = None) -> LoopState:
    """A :class:`LoopState` at (t, q, v) with what ``needs`` asks computed.

    Uses the system's own Pinocchio data (not a loop's), so it can run inside a step.
    """
    s = LoopState(t, q, v, system, history=history)
    if {"x", "J"} & needs:
        s.x = system.end_points(q)
    if "J" in needs:
        s.J = system.jacobians(q)
    if "g" in needs:
        s.g = system.gravity(q)
    if {"M", "C"} & needs:
        s.M = system.mass_matrix(q)
        s.C = pin.computeCoriolisMatrix(system.model, system.data, q, v).copy()
    return s
