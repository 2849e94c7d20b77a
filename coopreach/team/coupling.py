r"""Terms of a team: pair terms shown one arm or one edge of the team (SPEC §9).

A term written for the pair (:mod:`coopreach.terms`) acts on a team through
:class:`OnArms`: it is evaluated on an :class:`~coopreach.team.system.ArmsView` of one arm
(a per-arm law: damping, task spring, joint spring, ...) or of an edge's two arms (a coupling),
whose slices are the chosen arms' slices of the team's stacked state. So every coupling term
applies per edge, in the graph's Laplacian form

.. math::

    \tau_i \mathrel{+}= -a_{ij} K\, w(q_i, S_{ij} q_j, \dots), \qquad
    \tau_j \mathrel{+}= +a_{ji} S_{ij} K\, w(\dots)

with w the term's signal (e for a spring, ė for a damper, ė + Λe for the output coupling),
and for one edge of a pair this is the pair's coupling of SPEC §3. A directed edge (i receives
j) has a_ji = 0: its term's gain on arm j is zero.

**Delays per edge and direction**: arm i sees arm j's signal T_ij(t) late (any profile of
:class:`~coopreach.delays.DelayProfile`). A delayed spring edge is the built-in P+d term
(:class:`~coopreach.terms.DelayedSpring`); a delayed damper or output edge is the pair term
across the channel (:class:`~coopreach.terms.ChannelDelayed`). A delay given for a direction
the graph does not have is an error, never dropped.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .._checks import Matrix, Vector, check_matrix, check_positive_definite
from ..delays.profiles import DelayProfile
from ..exceptions import CoopreachError, OptionError
from ..terms import (
    ChannelDelayed,
    CouplingDamper,
    CouplingSpring,
    DelayedJointBlock,
    DelayedSpring,
    GravityBlock,
    JointBarrierBlock,
    JointDamping,
    JointSpring,
    JointTanhBlock,
    LinearJointBlock,
    LoopState,
    OutputCoupling,
    Primitive,
    Samples,
    SignMapCoupling,
    TaskSpring,
    TaskSpringBlock,
    Term,
)
from .graph import CouplingGraph, Edge
from .system import ArmsView, Team

EDGE_KINDS = ("spring", "damper", "output")
"""Coupling kinds a graph's edges can carry: spring (P, or P+d across a delay), damper
(velocity coupling) and output coupling (y = q̇ + Λq)."""
PAIR_DELAY_CONDITION = "4 b_L b_R > k_c² (T̄_LR + T̄_RL)²"
"""The pair's own delay condition, which a team replaces by the graph's (conditions.py)."""


@dataclass(frozen=True, eq=False)
class OnArms(Term):
    """A pair term acting on one arm (``edge is None``) or on one edge of a team.

    Parameters
    ----------
    inner : Term
        The term as written for a pair; it sees ``view`` as its system.
    view : ArmsView
        The arm (i,) or the edge's arms (i, j) of the team.
    edge : Edge, optional
        The graph's edge (``None`` for a per-arm term).
    """

    inner: Term
    view: ArmsView
    edge: Edge | None = None

    @property  # type: ignore[override]
    def kind(self) -> str:
        """The inner term's kind."""
        return self.inner.kind

    @property  # type: ignore[override]
    def needs(self) -> frozenset[str]:
        """The inner term's needs."""
        return self.inner.needs

    @property  # type: ignore[override]
    def part(self) -> str:
        """``"coupling"`` for an edge, ``"arm{i}"`` for a per-arm term."""
        return "coupling" if self.edge is not None else f"arm{self.view.arms[0]}"

    @property  # type: ignore[override]
    def live_storage(self) -> bool:
        """The inner term's."""
        return self.inner.live_storage

    @property  # type: ignore[override]
    def signals_size(self) -> int:
        """The inner term's."""
        return self.inner.signals_size

    @property
    def arm(self) -> int:
        """The arm of a per-arm term (the receiver i of an edge)."""
        return self.view.arms[0]

    def describe(self) -> str:
        """The inner term's line and where it acts."""
        where = f"edge {self.edge.describe()}" if self.edge is not None else f"arm {self.arm}"
        return f"{self.inner.describe()} on {where}"

    # ---- the view ---------------------------------------------------------------------------
    def at(self, s: LoopState) -> LoopState:
        """The team's state as the inner term reads it (same arrays, the view's slices)."""
        return LoopState(s.t, s.q, s.v, self.view, x=self.view.pick(s.x),  # type: ignore
                         J=self.view.pick(s.J), M=s.M, C=s.C, g=s.g, history=s.history)

    def samples_at(self, samples: Samples) -> Samples:
        """The team's samples as the inner term reads them."""
        return Samples(samples.t, samples.q, samples.v, self.view.pick(samples.x),
                       self.view, lambda j: self.at(samples.state(j)),  # type: ignore
                       None if samples.potential is None
                       else samples.potential[:, list(self.view.arms)])

    # ---- torque and energy: the inner term's, at the view -----------------------------------
    def conservative(self, s: LoopState) -> Vector:
        """The inner term's."""
        return self.inner.conservative(self.at(s))

    def dissipative(self, s: LoopState) -> Vector:
        """The inner term's."""
        return self.inner.dissipative(self.at(s))

    def feedforward(self, s: LoopState) -> Vector:
        """The inner term's."""
        return self.inner.feedforward(self.at(s))

    def delayed(self, s: LoopState) -> Vector:
        """The inner term's."""
        return self.inner.delayed(self.at(s))

    def torque(self, s: LoopState) -> Vector:
        """The inner term's whole torque (nv,) [N·m]."""
        return self.inner.torque(self.at(s))

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """In place: the hot path."""
        self.inner.add_torque(self.at(s), tau)

    def storage(self, s: LoopState) -> float:
        """The inner term's [J]."""
        return self.inner.storage(self.at(s))

    def dissipation(self, s: LoopState) -> float:
        """The inner term's [W]."""
        return self.inner.dissipation(self.at(s))

    def supply(self, s: LoopState) -> float:
        """The inner term's [W]."""
        return self.inner.supply(self.at(s))

    def storage_samples(self, samples: Samples) -> Vector:
        """The inner term's [J]."""
        return self.inner.storage_samples(self.samples_at(samples))

    def supply_samples(self, samples: Samples) -> Vector:
        """The inner term's [W]."""
        return self.inner.supply_samples(self.samples_at(samples))

    def primitives(self, system: Any = None) -> tuple[Primitive, ...] | None:
        """The inner term's compiled form on the team's stacked state, or ``None``.

        The inner term builds its blocks on the view (its slices are the team's, its ``nv``
        the team's), so a linear joint block is already over the whole state; a block's
        side (0, 1 of the view) becomes the team's arm index. Blocks that read two arms'
        end frames or a channel of their own (image springs, wave channels, energy terms)
        keep the term on the Python path. ``system`` is ignored: the view is the system.
        """
        blocks = self.inner.primitives(self.view)  # type: ignore[arg-type]
        if blocks is None:
            return None
        arms, out = self.view.arms, []
        for b in blocks:
            if isinstance(b, (TaskSpringBlock, GravityBlock)):
                b = replace(b, side=arms[b.side])
            elif isinstance(b, DelayedJointBlock):
                b = replace(b, receiver=arms[b.receiver], source=arms[b.source])
            elif not isinstance(b, (LinearJointBlock, JointTanhBlock, JointBarrierBlock)):
                return None
            out.append(b)
        return tuple(out)

    def delays(self) -> tuple[DelayProfile, ...]:
        """The inner term's (T_ij, T_ji) for an edge."""
        return self.inner.delays()

    def conditions(self, terms: Sequence[Term] = (), system: Any = None) -> tuple[Any, ...]:
        """The inner term's own gain conditions, without the pair's delay condition.

        A team's delay condition is the graph's (:mod:`coopreach.team.conditions`).
        """
        skip = {PAIR_DELAY_CONDITION}
        base = self.inner.inner if isinstance(self.inner, ChannelDelayed) else self.inner
        if self.edge is not None and self.edge.directed and isinstance(base, SignMapCoupling):
            skip.add(f"{base.names[0]} = {base.names[1]}")  # a directed edge: no gain on j
        return tuple(c for c in self.inner.conditions((), None) if c.name not in skip)


# ---- builders -----------------------------------------------------------------------------
def on_arm(term: Term, team: Team, i: int) -> OnArms:
    """A per-arm pair term (its ``side`` 0 or 1) acting on arm i of the team.

    The view shows arm i on both sides, so a left-arm or a right-arm term of a pair (a
    :class:`~coopreach.terms.JointDamping`, :class:`~coopreach.terms.TaskSpring`, …) acts
    on arm i unchanged.
    """
    check_arm(team, i)
    return OnArms(term, team.view((i, i)))


def on_edge(term: Term, team: Team, edge: Edge) -> OnArms:
    """A pair coupling term (left = arm i, right = arm j) acting on the edge (i, j)."""
    check_arm(team, edge.i)
    check_arm(team, edge.j)
    return OnArms(term, team.view((edge.i, edge.j)), edge)


def check_arm(team: Team, i: Any) -> None:
    """Refuse an arm index that is not one of the team's (OptionError)."""
    if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < team.n_arms:
        raise OptionError(f"arm index {i!r} is not an arm of the team: expected 0 … "
                          f"{team.n_arms - 1}")


def _for_arm(i: int, make: Any) -> Any:
    """``make()``, its messages naming arm i (the pair's builders say "the left arm")."""
    try:
        return make()
    except CoopreachError as exc:
        raise type(exc)(str(exc).replace("of the left arm", f"of arm {i}")) from None


def arm_damping(team: Team, i: int, Kd: Any) -> OnArms:
    """Joint damping −K_d v_i on arm i (K_d: a number, a diagonal or an (n, n) matrix)."""
    check_arm(team, i)
    return on_arm(_for_arm(i, lambda: JointDamping.create(team.view((i, i)), 0, Kd)),  # type: ignore
                  team, i)


def arm_task_spring(team: Team, i: int, Kp: Any, x_d: Any, check_reach: bool = True) -> OnArms:
    """Arimoto's task spring −J_iᵀ K_p (x_i − x_d) on arm i."""
    check_arm(team, i)
    return on_arm(_for_arm(i, lambda: TaskSpring.create(  # type: ignore[arg-type]
        team.view((i, i)), 0, Kp, x_d, check_reach)), team, i)


def arm_joint_spring(team: Team, i: int, Kp: Any, q_d: Any) -> OnArms:
    """Joint regulation −K_p (q_i − q_d) on arm i."""
    check_arm(team, i)
    return on_arm(_for_arm(i, lambda: JointSpring.create(  # type: ignore[arg-type]
        team.view((i, i)), 0, Kp, q_d)), team, i)


def _profile(value: Any, where: str) -> DelayProfile:
    if isinstance(value, DelayProfile):
        return value
    try:
        T = float(value)
    except (TypeError, ValueError):
        raise OptionError(f"{where}: a delay is a number of seconds >= 0 or a DelayProfile; "
                          f"received {value!r}") from None
    return DelayProfile.constant(T)


def reception_delays(graph: CouplingGraph, delay: Any = 0.0) -> dict[tuple[int, int], DelayProfile]:
    """T_ij for every reception (i receives j) of the graph.

    ``delay`` is one delay for every reception (a number [s] or a DelayProfile), or a mapping
    ``{(i, j): delay}`` (receptions it leaves out are undelayed).

    Raises
    ------
    OptionError
        A mapping key that is not a reception of the graph (it would be dropped silently).
    """
    receptions = [(i, j) for i, j, _, _ in graph.receptions()]
    if not isinstance(delay, Mapping):
        p = _profile(delay, "delay")
        return {key: p for key in receptions}
    out = {key: DelayProfile.constant(0.0) for key in receptions}
    for key, value in delay.items():
        k = tuple(key) if isinstance(key, (tuple, list)) else key
        if k not in out:
            raise OptionError(f"a delay is given for {key!r} (arm i receiving arm j), which is "
                              f"not a direction of the graph {graph!r}; its receptions are "
                              f"{receptions}")
        out[k] = _profile(value, f"delay of {k}")  # type: ignore[index]
    return out


def edge_terms(team: Team, graph: CouplingGraph, kind: str, gain: Any, *, Lambda: Any = None,
               delay: Any = 0.0) -> list[OnArms]:
    """One term per edge: ``kind`` with gain a_ij K (K: stiffness or damping of one edge).

    Parameters
    ----------
    kind : str
        One of :data:`EDGE_KINDS`.
    gain : float or array_like, shape (n,) or (n, n)
        K_c [N·m/rad] (spring) or D_c [N·m·s/rad] (damper, output), symmetric ⪰ 0.
    Lambda : float or array_like, optional
        Λ of the output coupling [1/s].
    delay : float, DelayProfile or mapping
        See :func:`reception_delays`.

    Raises
    ------
    OptionError
        An unknown kind (the message lists :data:`EDGE_KINDS`), or the output coupling
        without Λ.
    """
    if kind not in EDGE_KINDS:
        raise OptionError(f"no edge coupling {kind!r}; edge couplings: {', '.join(EDGE_KINDS)}")
    graph.check_sign_maps([a.nv for a in team.arms])
    delays = reception_delays(graph, delay)
    out = []
    for e in graph.edges:
        n = team.arms[e.i].nv
        K = check_matrix(gain, (n, n), f"gain of edge {e.describe()}")
        check_positive_definite(K, f"gain of edge {e.describe()}", semi=True)
        K_i = e.weight * K
        K_j = np.zeros((n, n)) if e.directed else e.weight * K
        S = e.signs(n)
        T_ij = delays[(e.i, e.j)]
        T_ji = delays.get((e.j, e.i), DelayProfile.constant(0.0))
        delayed = not (T_ij.is_zero and T_ji.is_zero)
        inner: Term
        if kind == "spring":
            inner = (DelayedSpring(S, K_i, K_j, ("K_i", "K_j", "K_c"), T_ij, T_ji) if delayed
                     else CouplingSpring(S, K_i, K_j, ("K_i", "K_j", "K_c")))
        else:
            if kind == "output":
                if Lambda is None:
                    raise OptionError("the output coupling needs Λ [1/s] (Lambda=...)")
                L: Matrix = check_matrix(Lambda, (n, n), "Λ of the output coupling")
                inner = OutputCoupling(S, K_i, K_j, ("D_i", "D_j", "D_c"), Lambda=L)
            else:
                inner = CouplingDamper(S, K_i, K_j, ("D_i", "D_j", "D_c"))
            if delayed:
                inner = ChannelDelayed(inner, T_ij, T_ji)
        out.append(on_edge(inner, team, e))
    return out
