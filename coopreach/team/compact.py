r"""Pair terms that read a pair-shaped state, on an edge of a team (energy and user terms).

:class:`~coopreach.team.coupling.OnArms` shows a pair term the team's own arrays with the
edge's slices, which every built-in coupling reads correctly. A term that builds functions
of the whole stacked state (an :class:`~coopreach.terms.EnergyTerm`: V(q, x) and R(q, v)
differentiated on (q_L, q_R)), or a user's term written for a pair's (nv,) arrays, needs a
pair-shaped state instead. :class:`OnPairCompact` gives it one: the edge's two arms as a
:class:`~coopreach.system.DualArm` of their own (the arms already placed, so its end points
and Jacobians are the team's), the state (q_i, q_j), (v_i, v_j), and the torque it returns
scattered back onto arms i and j. Undelayed only: a term that reads the past is refused.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._checks import Vector
from ..exceptions import OptionError
from ..system.dual_arm import DualArm
from ..terms import LoopState, Samples, Term
from .coupling import OnArms, check_arm
from .graph import Edge
from .system import Team


@dataclass(frozen=True, eq=False)
class OnPairCompact(OnArms):
    """A pair term on edge (i, j), evaluated on the pair's own state (see the module).

    Parameters
    ----------
    pair : DualArm
        Arms i and j as a pair (left = i, right = j).
    """

    pair: DualArm | None = None

    def _compact(self, s: LoopState) -> LoopState:
        ti = self.view
        q = np.concatenate([s.q[ti.q_slices[0]], s.q[ti.q_slices[1]]])
        v = np.concatenate([s.v[ti.v_slices[0]], s.v[ti.v_slices[1]]])
        return LoopState(s.t, q, v, self.pair, x=ti.pick(s.x),  # type: ignore[arg-type]
                         J=ti.pick(s.J))

    def _scatter(self, tau_pair: Vector, nv: int) -> Vector:
        out = np.zeros(nv)
        n_i = self.pair.left.nv  # type: ignore[union-attr]
        out[self.view.v_slices[0]] = tau_pair[:n_i]
        out[self.view.v_slices[1]] = tau_pair[n_i:]
        return out

    def at(self, s: LoopState) -> LoopState:
        """The pair-shaped state (q_i, q_j), (v_i, v_j) of the edge."""
        return self._compact(s)

    def samples_at(self, samples: Samples) -> Samples:
        """The pair-shaped samples of the edge."""
        ti = self.view
        q = np.hstack([samples.q[:, ti.q_slices[0]], samples.q[:, ti.q_slices[1]]])
        v = np.hstack([samples.v[:, ti.v_slices[0]], samples.v[:, ti.v_slices[1]]])
        return Samples(samples.t, q, v, ti.pick(samples.x), self.pair,  # type: ignore
                       lambda j: self._compact(samples.state(j)),
                       None if samples.potential is None
                       else samples.potential[:, list(ti.arms)])

    def conservative(self, s: LoopState) -> Vector:
        """The inner term's, on arms i and j of the team (nv,) [N·m]."""
        return self._scatter(self.inner.conservative(self.at(s)), s.v.shape[0])

    def dissipative(self, s: LoopState) -> Vector:
        """The inner term's, on arms i and j."""
        return self._scatter(self.inner.dissipative(self.at(s)), s.v.shape[0])

    def feedforward(self, s: LoopState) -> Vector:
        """The inner term's, on arms i and j."""
        return self._scatter(self.inner.feedforward(self.at(s)), s.v.shape[0])

    def delayed(self, s: LoopState) -> Vector:
        """Zero: a compact term is undelayed."""
        return np.zeros(s.v.shape[0])

    def torque(self, s: LoopState) -> Vector:
        """The inner term's whole torque, on arms i and j."""
        return self._scatter(self.inner.torque(self.at(s)), s.v.shape[0])

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """In place."""
        sc = self.at(s)
        part = np.zeros(sc.v.shape[0])
        self.inner.add_torque(sc, part)
        tau += self._scatter(part, tau.shape[0])

    def primitives(self, system: Any = None) -> None:
        """``None``: a compact term runs on the Python path.

        Its inner term's blocks, if any, are shaped for the pair's state, not the team's.
        """
        return None

    def conditions(self, terms: Sequence[Term] = (), system: Any = None) -> tuple[Any, ...]:
        """The inner term's, checked on the pair (an energy term's V and R are checked)."""
        return tuple(self.inner.conditions((), self.pair))


def on_edge_compact(term: Term, team: Team, edge: Edge) -> OnPairCompact:
    """``term`` (written for a pair's state) on edge (i, j) of the team, undelayed.

    Raises
    ------
    OptionError
        A term that reads the past (delays or a history): it would need the pair's past.
    """
    check_arm(team, edge.i)
    check_arm(team, edge.j)
    if "history" in term.needs or any(not p.is_zero for p in term.delays()):
        raise OptionError(f"the term {term.describe()} reads the past; on a team edge it runs "
                          "through the team's own arrays (coopreach.team.on_edge), or use "
                          "the built-in delayed couplings (edge_terms(..., delay=T))")
    pair = DualArm.from_arms(team.arms[edge.i], team.arms[edge.j])
    return OnPairCompact(term, team.view((edge.i, edge.j)), edge, pair)
