r"""The closed loop of a team: every arm's law and every edge's coupling on M a + h = τ.

:class:`TeamLoop` is the N-arm counterpart of :class:`coopreach.ClosedLoop` and runs on the
same drivers (:mod:`coopreach.sim.reference`: scipy's methods and fixed-step RK4/Euler, with
the past of delayed runs in a :class:`~coopreach.delays.history.History`). Its storage is

.. math:: V = \sum_i \big(\tfrac12 v_i^T M_{ii} v_i + P_i(q)\big) + \sum_\text{terms} V_\text{term}

with parts per arm and one for the coupling (the edges), and −dV/dt is the terms'
dissipation minus their supply (the delays' cross terms), as for a pair.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from .._checks import Vector
from ..closed_loop import LoopRecords, RunState
from ..delays.history import History
from ..exceptions import GainError, OptionError, WrongTypeError
from ..terms import GravityCompensation, LoopState, Samples, enforce
from .conditions import directed_graph_condition, graph_delay_condition
from .coupling import (
    EDGE_KINDS,
    OnArms,
    arm_damping,
    arm_joint_spring,
    arm_task_spring,
    edge_terms,
    on_arm,
)
from .graph import CouplingGraph
from .system import Team

LWA = pin.LOCAL_WORLD_ALIGNED


class TeamLoop(LoopRecords):
    """A team, its coupling graph and the terms of its controller.

    Parameters
    ----------
    team : Team
    graph : CouplingGraph
    terms : sequence of OnArms
        Per-arm terms and edge terms (:mod:`coopreach.team.coupling`).
    enforce_theorem : bool
        Raise :class:`~coopreach.exceptions.GainError` when a condition of the theorem fails
        (the graph's delay condition included); with False the loop records
        ``proof_applies = False`` and why.

    Raises
    ------
    WrongTypeError
        A term that is not an :class:`OnArms`.
    OptionError
        A term whose storage is integrated during the run or that sends signals of its own
        (a delayed damper's window storage, a wave channel): not yet run on teams.
    """

    def __init__(self, team: Team, graph: CouplingGraph, terms: Sequence[OnArms], *,
                 enforce_theorem: bool = True, coupling_kind: str = "") -> None:
        if graph.n_arms != team.n_arms:
            raise OptionError(f"the graph has {graph.n_arms} arms, the team {team.n_arms}")
        self.system = team
        self.graph = graph
        self.terms = tuple(terms)
        for t in self.terms:
            if not isinstance(t, OnArms):
                raise WrongTypeError(f"a team's terms are OnArms (coopreach.team.coupling); "
                                     f"received {t!r}")
            if t.live_storage or t.signals_size:
                raise OptionError(f"the term {t.describe()} keeps a storage or signals of its "
                                  "own during the run, which teams do not run yet; use the "
                                  "delayed spring, or a damper/output edge across the channel")
        self.coupling_kind = coupling_kind
        conditions = [c for t in self.terms for c in t.conditions()]
        conditions += list(graph_delay_condition(self.terms, graph))
        if not graph.undirected and any(t.edge is not None for t in self.terms):
            conditions.append(directed_graph_condition(self.terms, graph))
        try:
            self._proof_notes = enforce(conditions, enforce_theorem)
        except GainError as exc:
            raise GainError(str(exc).replace("study the pair", "study the team")) from None
        needs = set().union(*(t.needs for t in self.terms))
        self._need_J = "J" in needs
        self._need_x = "x" in needs or self._need_J
        self._need_dyn = bool({"M", "C"} & needs)
        self._need_g = "g" in needs
        self.delays = tuple(p for t in self.terms for p in t.delays() if not p.is_zero)
        self._dissipative = list(self.terms)
        self._scratch = self._run_state(team.model.createData())

    # ---- what a run records ----------------------------------------------------------------
    @property
    def has_supply(self) -> bool:
        """True when a term may put power into the storage (the delays' cross terms)."""
        return self.has_delays

    def edge_terms(self) -> list[OnArms]:
        """The terms on the graph's edges."""
        return [t for t in self.terms if t.edge is not None]

    # ---- a run's state ---------------------------------------------------------------------
    def start_run(self, q0: Vector | None = None, v0: Vector | None = None, order: int = 3
                  ) -> RunState:
        """A fresh :class:`~coopreach.closed_loop.RunState` (and its past, with (q0, v0))."""
        run = self._run_state(self.system.model.createData())
        if q0 is not None and v0 is not None and self.has_delays:
            self.start_history(q0, v0, order, run=run)
        return run

    def start_history(self, q0: Vector, v0: Vector, order: int = 3,
                      run: RunState | None = None) -> History:
        """A fresh past from (q0, v0), constant before t = 0: interpolation ``order`` 1 or 3."""
        r = self._run(run)
        keep = max(p.T_max for p in self.delays) if self.delays else 0.0
        r.history = History(np.concatenate([q0, v0]), order, keep=1.5 * keep + 1e-3)
        r.rate_state.history = r.history
        return r.history

    def record(self, t: float, q: Vector, v: Vector, a: Vector, dense: Any = None,
               run: RunState | None = None) -> None:
        """Record an accepted step point (t, q, v) with its acceleration a (delayed loops)."""
        h = self._run(run).history
        if h is not None:
            h.record(t, np.concatenate([q, v]), np.concatenate([v, a]), dense)

    def sample_hook(self, tau: Vector, n_samples: int, fast: Any = None,
                    run: RunState | None = None) -> Any:
        """``on_sample(i, t, q, v)``: fills ``tau[i]`` while the run's past is at hand."""
        r = self._run(run)

        def on_sample(i: int, t: float, q: Vector, v: Vector) -> None:
            tau[i] = self._torques(self.state(t, q, v, run=r))
        return on_sample

    # ---- the hot path ----------------------------------------------------------------------
    def state(self, t: float, q: Vector, v: Vector, everything: bool = False,
              into: LoopState | None = None, run: RunState | None = None) -> LoopState:
        """The state the terms read, with what they need (or everything) computed."""
        r = self._run(run)
        team, data = self.system, r.data
        model, k = team.model, team.task_dim
        if into is None:
            s = LoopState(t, q, v, team, history=r.history)  # type: ignore[arg-type]
        else:
            s = into
            s.t, s.q, s.v, s.history = t, q, v, r.history
        need_J = self._need_J or everything
        if need_J:
            pin.computeJointJacobians(model, data, q)
        elif self._need_x:
            pin.forwardKinematics(model, data, q)
        if need_J or self._need_x:
            s.x = tuple(pin.updateFramePlacement(model, data, f).translation[:k].copy()
                        for f in team.ee_frame_ids)  # type: ignore[assignment]
            s.J = tuple(pin.getFrameJacobian(model, data, f, LWA)[:k, sl]  # type: ignore
                        for f, sl in zip(team.ee_frame_ids, team.v_slices, strict=True)
                        ) if need_J else None
        if self._need_g or everything:
            s.g = pin.computeGeneralizedGravity(model, data, q).copy()
        if self._need_dyn or everything:
            M = pin.crba(model, data, q)
            s.M = np.triu(M) + np.triu(M, 1).T
            s.C = pin.computeCoriolisMatrix(model, data, q, v).copy()
        return s

    def _torques(self, s: LoopState) -> Vector:
        tau = np.zeros(self.system.nv)
        for term in self.terms:
            term.add_torque(s, tau)
        return tau

    def torques(self, t: float, q: Vector, v: Vector, run: RunState | None = None) -> Vector:
        """Stacked τ = Σ τ_term (nv,) [N·m]."""
        return self._torques(self.state(t, q, v, run=run))

    def acceleration(self, t: float, q: Vector, v: Vector, run: RunState | None = None
                     ) -> Vector:
        """a (nv,) [rad/s²] of the closed loop (one ABA call for every arm)."""
        r = self._run(run)
        r.n_evaluations += 1
        tau = self._torques(self.state(t, q, v, into=r.hot_state, run=r))
        return pin.aba(self.system.model, r.data, q, v, tau)

    def dissipation_rate(self, t: float, q: Vector, v: Vector, run: RunState | None = None
                         ) -> float:
        """Σ over the terms' dissipation [W] (−dV/dt without the delays' supply)."""
        s = self._run(run).rate_state
        s.t, s.q, s.v = t, q, v
        return float(sum(term.dissipation(s) for term in self._dissipative))

    # ---- storage along samples -------------------------------------------------------------
    def samples(self, t: Vector, Q: Vector, Vv: Vector, X: tuple[Vector, ...],
                run: RunState | None = None) -> Samples:
        """The run's samples as the terms read them, with each arm's gravity potential."""
        r = self._run(run)
        team = self.system
        potential = (np.zeros((len(t), team.n_arms)) if team.planar
                     else np.array([team.gravity_potentials(q) for q in Q]).reshape(
                         len(t), team.n_arms))
        return Samples(t, Q, Vv, X, team,  # type: ignore[arg-type]
                       lambda j: self.state(float(t[j]), Q[j], Vv[j], True, run=r), potential)

    def storage_samples(self, samples: Samples) -> Vector:
        """Storage parts (N, n_arms + 1) [J] along the samples.

        Each arm's (kinetic, gravity, its own terms), then the coupling's (every edge).
        """
        team, N = self.system, len(samples.t)
        parts = np.zeros((N, team.n_arms + 1))
        for j in range(N):
            M = team.mass_matrix(samples.q[j])
            for i, sl in enumerate(team.v_slices):
                w = samples.v[j, sl]
                parts[j, i] = 0.5 * float(w @ M[sl, sl] @ w)

        if samples.potential is not None:
            parts[:, :team.n_arms] += samples.potential
        else:
            parts[:, :team.n_arms] += np.array([team.gravity_potentials(q) for q in samples.q])
        for term in self.terms:
            col = team.n_arms if term.edge is not None else term.arm
            parts[:, col] += term.storage_samples(samples)
        return parts

    def supply_samples(self, samples: Samples) -> Vector:
        """Σ over the terms' supply (N,) [W]: the delays' cross terms."""
        return sum((t.supply_samples(samples) for t in self.terms), np.zeros(len(samples.t)))


def team_loop(team: Team, graph: CouplingGraph, coupling: str, gain: Any, Kd: Any, *,
              law: str = "none", Kp: Any = None, x_d: Any = None, q_d: Any = None,
              Lambda: Any = None, delay: Any = 0.0, enforce_theorem: bool = True) -> TeamLoop:
    """The usual team: each arm damped (and its law), each edge coupled.

    Parameters
    ----------
    coupling : str
        The edges' kind (:data:`~coopreach.team.coupling.EDGE_KINDS`), or ``"none"`` (no
        edge terms: the arms run on their own).
    gain :
        The edge gain K_c or D_c (a weight a_ij multiplies it).
    Kd :
        Joint damping of every arm [N·m·s/rad], or a list with one per arm (a list of n
        numbers for arms of n joints is one diagonal: give per-arm diagonals as a list of
        lists).
    law : str
        ``"none"`` (damping only), ``"reaching"`` (Arimoto's task spring to ``x_d``, K_p
        [N/m]) or ``"joint"`` (joint spring to ``q_d``, K_p [N·m/rad]); ``Kp``, ``x_d`` and
        ``q_d`` may be lists with one entry per arm. A law on arms that move against gravity
        adds the exact compensation g_i(q), as the pair's laws do.
    Lambda, delay :
        As :func:`~coopreach.team.coupling.edge_terms`.
    """
    laws = ("none", "reaching", "joint")
    if not isinstance(team, Team):
        raise WrongTypeError(f"team_loop needs a Team (coopreach.team.Team.from_arms(...)); "
                             f"received {repr(team)[:60]} ({type(team).__name__})")
    if not isinstance(graph, CouplingGraph):
        raise WrongTypeError(f"team_loop needs a CouplingGraph (CouplingGraph.named('ring', "
                             f"{team.n_arms}) or CouplingGraph.from_edges(...)); received "
                             f"{repr(graph)[:60]} ({type(graph).__name__})")
    if graph.n_arms != team.n_arms:
        raise OptionError(f"the graph {graph.name!r} couples {graph.n_arms} arms but the team "
                          f"has {team.n_arms}; build the graph with n_arms = {team.n_arms}")
    if coupling != "none" and coupling not in EDGE_KINDS:
        raise OptionError(f"no edge coupling {coupling!r}; edge couplings: none, "
                          f"{', '.join(EDGE_KINDS)}")
    if law not in laws:
        raise OptionError(f"no team law {law!r}; laws: {', '.join(laws)}")
    N = team.n_arms

    def each(value: Any, name: str) -> list[Any]:
        """One value per arm: a list of N values, unless it reads as one diagonal."""
        diagonal = isinstance(value, (list, tuple)) and all(
            isinstance(v, (int, float)) for v in value) and len(value) == team.arms[0].nv
        if isinstance(value, (list, tuple)) and len(value) == N and not diagonal:
            return list(value)
        if value is None and law != "none" and name != "Kd":
            raise OptionError(f"the {law} law needs {name}")
        return [value] * N

    terms: list[OnArms] = []
    Kds, Kps = each(Kd, "Kd"), each(Kp, "Kp")
    targets = each(x_d if law == "reaching" else q_d, "x_d" if law == "reaching" else "q_d")
    for i in range(N):
        if law != "none" and not team.planar:  # u = g(q) − …: exact gravity compensation
            terms.append(on_arm(GravityCompensation(0), team, i))
        terms.append(arm_damping(team, i, Kds[i]))
        if law == "reaching":
            terms.append(arm_task_spring(team, i, Kps[i], targets[i]))
        elif law == "joint":
            terms.append(arm_joint_spring(team, i, Kps[i], targets[i]))
    if coupling != "none":
        terms += edge_terms(team, graph, coupling, gain, Lambda=Lambda, delay=delay)
    return TeamLoop(team, graph, terms, enforce_theorem=enforce_theorem, coupling_kind=coupling)
