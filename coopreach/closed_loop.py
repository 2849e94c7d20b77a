r"""The closed loop of both arms: a list of terms applied to M a + C v + g = τ.

:class:`ClosedLoop` evaluates τ = Σ τ_term, the accelerations (one ABA call on the combined
model), the storage V and its dissipation rate, generically over its terms:

.. math::

    V = \sum_i \Big(\tfrac12 w_i^T M_{ii} w_i + P_i(q)\Big) + \sum_{\text{terms}} V_\text{term},
    \qquad -\dot V = \sum_{\text{terms}} \text{dissipation}_\text{term}

with w_i = v_i − v_ref,i (v_ref from a tracking term, else 0) and P_i the arm's gravity
potential (cancelled by a gravity-compensation term's storage −P_i).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import pinocchio as pin

from ._checks import Vector
from .controllers import Law, TaskSpaceReaching
from .couplings import Coupling, make_coupling, no_coupling
from .delays.history import History
from .exceptions import CoopreachError, DimensionError, WrongTypeError
from .system.dual_arm import DualArm
from .terms import LoopState, Samples, Term, WaveBlock, enforce

LWA = pin.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class StorageParts:
    """The storage function and its parts at one state [J]."""

    left: float
    right: float
    coupling: float

    @property
    def total(self) -> float:
        """V = V_L + V_R + V_c [J]."""
        return self.left + self.right + self.coupling


@dataclass(eq=False)
class RunState:
    """The mutable state of one run of a :class:`ClosedLoop` (the loop is its model).

    Made by :meth:`ClosedLoop.start_run` for each run (the drivers of :mod:`coopreach.sim`
    do) and passed to the loop's evaluation methods (``run=``), so that one loop can serve
    several runs, one after the other or in threads, without either seeing the other's
    counters, past or Pinocchio workspace (as Crocoddyl keeps a model and its data apart).

    Attributes
    ----------
    data : pinocchio.Data
        The run's own Pinocchio workspace.
    hot_state, rate_state : LoopState
        The states the right-hand side and the dissipation rate fill in place.
    n_evaluations : int
        Right-hand-side evaluations of this run.
    history : History or None
        The run's past (a loop with delays, after :meth:`ClosedLoop.start_history`).
    signal_terms : list of Term
        Terms that record signals of their own in the past (``signals_size``).
    live : dict
        Storage [J] and supply [W] at the samples of terms computed live
        (``live_storage``), by ``id(term)``.
    """

    data: Any
    hot_state: LoopState
    rate_state: LoopState
    n_evaluations: int = 0
    history: History | None = None
    signal_terms: list[Term] = field(default_factory=list)
    live: dict[int, tuple[Vector, Vector]] = field(default_factory=dict)


class LoopRecords:
    """What :class:`ClosedLoop` and :class:`coopreach.team.TeamLoop` share.

    The proof's record, the delays' summary, the compiled-form check and the scratch run.

    A subclass sets ``system``, ``terms``, ``delays`` (the delay profiles its terms read),
    ``_proof_notes`` (why the theorem does not apply, ``""`` entries ignored) and may set
    ``_scratch`` (the :class:`RunState` of evaluations made without ``run=``; by default
    made at its first use from ``system.model``).
    """

    system: Any
    terms: list[Any]
    delays: list[Any]
    _proof_notes: list[str]

    @cached_property
    def _scratch(self) -> RunState:
        """The scratch run, made at its first use (a subclass may set its own).

        A sweep's loops run through :meth:`start_run` only, and a workspace costs ~9 us.
        """
        return self._run_state(self.system.model.createData())

    @property
    def proof_applies(self) -> bool:
        """False if a condition of the stability theorem was waived or does not hold."""
        return not self._proof_notes

    @property
    def proof_note(self) -> str:
        """Why the stability proof does not apply, or ``""``."""
        return "; ".join(n for n in self._proof_notes if n)

    @property
    def has_delays(self) -> bool:
        """True if a term reads the past through a delayed channel."""
        return bool(self.delays)

    @property
    def smallest_delay(self) -> float:
        """min T(t) over the loop's delays [s] (inf when none): the step bound of a run."""
        return min((p.T_min for p in self.delays), default=np.inf)

    def python_only_terms(self) -> list[str]:
        """The terms that have no compiled form (they keep the run on the Python path)."""
        return [t.describe() for t in self.terms if t.primitives(self.system) is None]

    def _run_state(self, data: Any) -> RunState:
        nq, nv = self.system.nq, self.system.nv
        return RunState(data, LoopState(0.0, np.zeros(nq), np.zeros(nv), self.system),
                        LoopState(0.0, np.zeros(nq), np.zeros(nv), self.system))

    def _run(self, run: RunState | None) -> RunState:
        return self._scratch if run is None else run


class ClosedLoop(LoopRecords):
    """Two arms and the terms of their controller.

    Parameters
    ----------
    system : DualArm
        The two arms.
    terms : sequence of Term
        The controller (see :mod:`coopreach.terms`); build the usual ones with
        :meth:`from_laws` or :func:`reaching_loop`.
    enforce_theorem : bool
        Raise :class:`GainError` if a term's gain condition fails (default); with False the
        loop records ``proof_applies = False`` and why.
    laws, coupling :
        The named compositions the terms came from, kept for reports (``None`` if built from
        terms directly).

    Notes
    -----
    States are stacked in the combined model's order: q (nq,), v (nv,); see
    :meth:`DualArm.split`.

    The loop is not changed by a run: a run's counters, past and live storages are a
    :class:`RunState` (:meth:`start_run`) passed as ``run=``. Calls without ``run=`` use
    the loop's own scratch run (``_scratch``: its Pinocchio workspace, and the past that
    :meth:`start_history` starts when called without ``run=``), for evaluations outside a
    run.
    """

    def __init__(self, system: DualArm, terms: Sequence[Term], *, enforce_theorem: bool = True,
                 laws: tuple[Law, Law] | None = None, coupling: Coupling | None = None,
                 notes: Sequence[str] = ()) -> None:
        self.system = system
        self.terms = tuple(terms)
        for term in self.terms:
            if not isinstance(term, Term):
                raise DimensionError(f"a closed loop is built from Term instances; received "
                                     f"{term!r}; subclass coopreach.terms.Term")
        self.laws = laws
        self.coupling = coupling if coupling is not None else no_coupling(system.left.nv)
        conditions = [c for term in self.terms for c in term.conditions(self.terms, system)]
        self._proof_notes = [*notes, *enforce(conditions, enforce_theorem)]
        self._model = system.model
        needs = set().union(*(term.needs for term in self.terms))
        self._need_J = "J" in needs
        self._need_x = "x" in needs or self._need_J
        self._need_dyn = bool({"M", "C"} & needs)
        self._need_g = "g" in needs
        self._k = system.task_dim
        self._vs = system.v_slices
        self._frames = system.ee_frame_ids
        self._dissipative = [t for t in self.terms
                             if type(t).dissipation is not Term.dissipation]
        # terms written outside coopreach: their torque parts' shapes are checked (D22)
        self._foreign = {id(t) for t in self.terms
                         if not type(t).__module__.startswith("coopreach.")}
        self.delays = tuple(p for term in self.terms for p in term.delays() if not p.is_zero)
        # the scratch run of calls made without run= (evaluations outside a run) is made at
        # its first use (LoopRecords._scratch)

    @classmethod
    def from_laws(cls, system: DualArm, law_left: Law, law_right: Law,
                  coupling: Coupling | None = None) -> ClosedLoop:
        """The loop of two primary laws and a coupling (their terms, in that order)."""
        coupling = coupling if coupling is not None else no_coupling(law_left.n)
        for side, arm, law in (("left", system.left, law_left),
                               ("right", system.right, law_right)):
            if law.n != arm.nv:
                raise DimensionError(
                    f"the {side} law is sized for {law.n} joints, but the {side} arm has "
                    f"nv = {arm.nv}; build the law with n = {arm.nv}")
            law.check_arm(arm, side)
        if coupling.n != system.left.nv:
            raise DimensionError(f"the coupling is sized for {coupling.n} joints per arm, "
                                 f"the arms have {system.left.nv}")
        terms = [*law_left.terms(system, 0), *law_right.terms(system, 1), *coupling.terms]
        # the coupling's conditions are evaluated again here, with the whole controller
        return cls(system, terms, enforce_theorem=False, laws=(law_left, law_right),
                   coupling=coupling)

    def with_terms(self, *terms: Term, enforce_theorem: bool = True) -> ClosedLoop:
        """A new loop with ``terms`` added after this loop's terms.

        Coupling terms cross the coupling's delayed channel, if it has one
        (:meth:`Coupling.across_channel <coopreach.couplings.Coupling.across_channel>`).
        """
        terms = self.coupling.across_channel(terms)
        extra = [c for t in terms for c in t.conditions((*self.terms, *terms), self.system)]
        enforce(extra, enforce_theorem)
        return ClosedLoop(self.system, (*self.terms, *terms), enforce_theorem=False,
                          laws=self.laws, coupling=self.coupling, notes=self._proof_notes)

    def replacing(self, replace: Callable[[Term], Term], enforce_theorem: bool = True
                  ) -> ClosedLoop:
        """A new loop whose terms are ``replace(term)`` for each term of this loop, in order.

        E.g. every :class:`~coopreach.terms.TaskSpring` saturated. Every condition is
        evaluated again with the whole new controller (``enforce_theorem`` as for the
        constructor).
        """
        terms = [replace(t) for t in self.terms]
        return ClosedLoop(self.system, terms, enforce_theorem=enforce_theorem, laws=self.laws,
                          coupling=self.coupling)

    # ---- what the run records ------------------------------------------------------------
    @property
    def coupling_kind(self) -> str:
        """The coupling's kind (``"none"`` when no coupling term), for run metadata."""
        extra = [t.kind for t in self.terms if t.part == "coupling"
                 and t not in self.coupling.terms]
        return "+".join([self.coupling.kind, *extra]) if extra else self.coupling.kind

    @property
    def sign_map(self) -> Vector:
        """S of the coupling (ones when uncoupled)."""
        for t in self.terms:
            S = t.coupling_sign_map()
            if S is not None:
                return np.asarray(S, dtype=float)
        return np.ones(self.system.left.nv)

    # ---- a run's state ---------------------------------------------------------------------
    def start_run(self, q0: Vector | None = None, v0: Vector | None = None, order: int = 3
                  ) -> RunState:
        """A fresh :class:`RunState` for one run: no evaluations, its own Pinocchio data.

        With (q0, v0), a loop with delays also starts the run's past
        (:meth:`start_history`, interpolation ``order``).
        """
        run = self._run_state(self._model.createData())
        if q0 is not None and v0 is not None and self.has_delays:
            self.start_history(q0, v0, order, run=run)
        return run

    @property
    def n_evaluations(self) -> int:
        """Evaluations made without ``run=`` (deprecated: a run counts its own).

        A run's count is ``Trajectory.info["n_evaluations"]`` (or its
        :attr:`RunState.n_evaluations`); the loop no longer counts the runs it serves.
        """
        warnings.warn("ClosedLoop.n_evaluations counts only the evaluations made outside a "
                      "run (a run's own count is Trajectory.info['n_evaluations'] or "
                      "RunState.n_evaluations)", DeprecationWarning, stacklevel=2)
        return self._scratch.n_evaluations

    @property
    def history(self) -> History | None:
        """The past started by :meth:`start_history` without ``run=`` (else ``None``)."""
        return self._scratch.history

    # ---- the past of a run (delayed terms) ------------------------------------------------
    @property
    def has_supply(self) -> bool:
        """True when a term puts power into the storage that no theorem balances."""
        return any(type(t).supply is not Term.supply for t in self.terms)

    def start_history(self, q0: Vector, v0: Vector, order: int = 3,
                      run: RunState | None = None) -> History:
        """A fresh past for a run from (q0, v0): interpolation ``order`` 1 or 3.

        Terms with signals of their own (a wave channel's outgoing waves, ``signals_size``)
        get columns after q and v, zero before t = 0. The past is ``run``'s (the loop's
        scratch run when ``None``).
        """
        r = self._run(run)
        keep = max(p.T_max for p in self.delays) if self.delays else 0.0
        r.signal_terms = [t for t in self.terms if t.signals_size]
        extra = sum(t.signals_size for t in r.signal_terms)
        history = History(np.concatenate([q0, v0, np.zeros(extra)]), order,
                          keep=1.5 * keep + 1e-3)
        off = self.system.nq + self.system.nv
        for t in r.signal_terms:
            history.offsets[id(t)] = off
            off += t.signals_size
        r.history = history
        r.rate_state.history = history
        r.live = {id(t): (np.zeros(0), np.zeros(0)) for t in self.terms if t.live_storage}
        return history

    def record(self, t: float, q: Vector, v: Vector, a: Vector, dense: Any = None,
               run: RunState | None = None) -> None:
        """Record an accepted step point (t, q, v) with its acceleration a.

        ``dense`` is the step's own interpolant (DOP853's dense output), if kept. A no-op for
        a loop without delays.
        """
        r = self._run(run)
        h = r.history
        if h is None:
            return
        y, dy = [q, v], [v, a]
        for term in r.signal_terms:
            o, do = term.signals(t, q, v, a, h, self.system)  # type: ignore[attr-defined]
            y.append(o)
            dy.append(do)
        h.record(t, np.concatenate(y), np.concatenate(dy), dense)

    def sample_hook(self, tau: Vector, n_samples: int, fast: Any = None,
                    run: RunState | None = None) -> Any:
        """The ``on_sample(i, t, q, v)`` hook of a delayed run.

        It fills ``tau[i]`` (N, nv) [N·m] and the storage and supply of terms computed live
        (``live_storage``: on the Python path they read the run's past; on the compiled path
        they come from the samples), kept in ``run`` (the scratch run when ``None``).
        """
        r = self._run(run)
        if fast is not None:  # the engine computes the wave channels' (engine_live_terms)
            r.live = {id(t): (np.zeros(0), np.zeros(0)) for t in self.engine_live_terms()}
        live = [t for t in self.terms if id(t) in r.live]
        for t in live:
            r.live[id(t)] = (np.zeros(n_samples), np.zeros(n_samples))

        def on_sample(i: int, t: float, q: Vector, v: Vector) -> None:
            if fast is not None:
                tau[i] = fast.torques_at(t, q, v)
            else:
                s = self.state(t, q, v, run=r)
                tau[i] = self._torques(s)
                for term in live:
                    V, W = r.live[id(term)]
                    V[i], W[i] = term.storage(s), term.supply(s)
        return on_sample

    def engine_live_terms(self) -> list[Term]:
        """The live-storage terms the compiled engine audits itself (its wave blocks), in order.

        The engine computes their storage and supply at the samples during a fixed-step run.
        """
        return [t for t in self.terms if t.live_storage
                and any(isinstance(p, WaveBlock) for p in t.primitives(self.system) or ())]

    def record_engine_live(self, i0: int, audit: Vector, run: RunState | None = None
                           ) -> None:
        """Samples i0, i0 + 1, … of the engine's live storage [J] and supply [W] in ``run``.

        ``audit`` (N, 2 per wave block): each block's storage, then its supply.
        """
        r = self._run(run)
        for j, term in enumerate(self.engine_live_terms()):
            V, W = r.live[id(term)]
            V[i0: i0 + len(audit)] = audit[:, 2 * j]
            W[i0: i0 + len(audit)] = audit[:, 2 * j + 1]

    def supply_samples(self, t: Vector, Q: Vector, Vv: Vector, X: tuple[Vector, Vector],
                       run: RunState | None = None) -> Vector:
        """Σ over the terms' supply (N,) [W] along samples (the delays' cross terms)."""
        r = self._run(run)
        samples = Samples(t, Q, Vv, X, self.system, lambda j: self.state(
            float(t[j]), Q[j], Vv[j], True, run=r))
        live = r.live
        return sum((live[id(term)][1][:len(t)] if id(term) in live
                    else term.supply_samples(samples) for term in self.terms),
                   np.zeros(len(t)))

    # ---- the hot path --------------------------------------------------------------------
    def state(self, t: float, q: Vector, v: Vector, everything: bool = False,
              into: LoopState | None = None, run: RunState | None = None) -> LoopState:
        """The state the terms read, with what they need (or everything) computed.

        ``into`` is a state to fill in place (the hot path reuses one); ``run`` the run
        whose past and Pinocchio workspace it uses (the scratch run when ``None``).
        """
        r = self._scratch if run is None else run
        model, data, k = self._model, r.data, self._k
        need_J = self._need_J or everything
        if into is None:
            s = LoopState(t, q, v, self.system, history=r.history)
        else:
            s = into
            s.t, s.q, s.v, s.history, s.features = t, q, v, r.history, None
        if need_J:
            pin.computeJointJacobians(model, data, q)
        elif self._need_x:
            pin.forwardKinematics(model, data, q)
        if need_J or self._need_x:
            xs, Js = [], []
            for f, sl in zip(self._frames, self._vs, strict=True):
                xs.append(pin.updateFramePlacement(model, data, f).translation[:k].copy())
                if need_J:
                    Js.append(pin.getFrameJacobian(model, data, f, LWA)[:k, sl])
            s.x = (xs[0], xs[1])
            s.J = (Js[0], Js[1]) if need_J else None
        if self._need_g or everything:
            g = pin.computeGeneralizedGravity(model, data, q)
            # the hot path reads g before the next Pinocchio call on this data: no copy
            s.g = g if into is not None else g.copy()
        if self._need_dyn or everything:
            M = pin.crba(model, data, q)
            s.M = np.triu(M) + np.triu(M, 1).T
            s.C = pin.computeCoriolisMatrix(model, data, q, v).copy()
        return s

    def _torques(self, s: LoopState) -> Vector:
        tau = np.zeros(self.system.nv)
        for term in self.terms:
            if id(term) in self._foreign:
                _add_checked_torque(term, s, tau)
            else:
                term.add_torque(s, tau)
        return tau

    def torques(self, t: float, q: Vector, v: Vector,
                features: tuple[Vector, Vector] | None = None, run: RunState | None = None
                ) -> Vector:
        """Stacked τ = Σ τ_term (nv,) [N·m] at time t [s] and state (q, v).

        ``features`` are camera measurements of the end points (left, right) for image
        terms (see :attr:`LoopState.features`); ``None`` for ideal cameras.
        """
        s = self.state(t, q, v, run=run)
        s.features = features
        return self._torques(s)

    def acceleration(self, t: float, q: Vector, v: Vector, run: RunState | None = None
                     ) -> Vector:
        """a (nv,) [rad/s²] of the closed loop (one ABA call for both arms).

        Counted in ``run.n_evaluations`` (the scratch run's when ``None``).
        """
        r = self._scratch if run is None else run
        r.n_evaluations += 1
        tau = self._torques(self.state(t, q, v, into=r.hot_state, run=r))
        return pin.aba(self._model, r.data, q, v, tau)

    # ---- storage -------------------------------------------------------------------------
    def _kinetic_velocity(self, side: int, t: float, v_side: Vector) -> Vector:
        for term in self.terms:
            v_ref = term.reference_velocity(side, t)
            if v_ref is not None:
                return v_side - v_ref
        return v_side

    def storage(self, t: float, q: Vector, v: Vector, run: RunState | None = None
                ) -> StorageParts:
        """V_L, V_R (plant and arm terms) and the coupling storage at (q, v) [J]."""
        s = self.state(t, q, v, everything=True, run=run)
        parts = dict(zip(("left", "right"), self.system.gravity_potentials(q), strict=True))
        parts["coupling"] = 0.0
        for term in self.terms:
            parts[term.part] += term.storage(s)
        for i, side in enumerate(("left", "right")):
            sl = self._vs[i]
            w = self._kinetic_velocity(i, t, v[sl])
            parts[side] += 0.5 * float(w @ s.M[sl, sl] @ w)
        return StorageParts(parts["left"], parts["right"], parts["coupling"])

    def storage_samples(self, t: Vector, Q: Vector, Vv: Vector, X: tuple[Vector, Vector],
                        kinetic: Vector | None = None, potential: Vector | None = None,
                        run: RunState | None = None) -> Vector:
        """Storage parts (N, 3) [J] (left, right, coupling) along samples.

        ``kinetic`` (N, 2) gives each arm's ½ vᵀ M v and ``potential`` (N, 2) each arm's
        gravity potential when known (the compiled engine computes both); otherwise they
        are computed here.
        """
        N = len(t)
        if self.system.planar:
            potential = np.zeros((N, 2))  # gravity ⟂ the plane: constant, taken as 0
        elif potential is None:
            potential = np.array([self.system.gravity_potentials(q) for q in Q])
        r = self._run(run)
        samples = Samples(t, Q, Vv, X, self.system,
                          lambda j: self.state(float(t[j]), Q[j], Vv[j], everything=True,
                                               run=r),
                          potential)
        # filled part by part as rows of a (3, N) array (contiguous adds), returned as its
        # (N, 3) transpose: the same sums in the same order
        rows = np.zeros((3, N))
        rows[:2] = potential.T
        index = {"left": 0, "right": 1, "coupling": 2}
        live = r.live
        for term in self.terms:
            if id(term) in live:
                rows[index[term.part]] += live[id(term)][0][:N]
            else:
                rows[index[term.part]] += term.storage_samples(samples)
        if kinetic is None or any(term.reference_velocity(i, 0.0) is not None
                                  for term in self.terms for i in (0, 1)):
            kinetic = np.empty((N, 2))
            for j in range(N):
                M = self.system.mass_matrix(Q[j])
                for i, sl in enumerate(self._vs):
                    w = self._kinetic_velocity(i, float(t[j]), Vv[j, sl])
                    kinetic[j, i] = 0.5 * float(w @ M[sl, sl] @ w)
        rows[:2] += kinetic.T
        return rows.T

    def dissipation_rate(self, t: float, q: Vector, v: Vector, run: RunState | None = None
                         ) -> float:
        """−dV/dt predicted by the theorem: Σ over the terms' dissipation [W].

        Dissipation rates read t, q and v only (no kinematics), so this stays cheap.
        """
        s = (self._scratch if run is None else run).rate_state
        s.t, s.q, s.v = t, q, v
        return float(sum(term.dissipation(s) for term in self._dissipative))

    def end_points(self, q: Vector) -> tuple[Vector, Vector]:
        """(x_L, x_R), each (k,), world frame [m]."""
        return self.system.end_points(q)


TORQUE_PARTS = ("conservative", "dissipative", "feedforward", "delayed")
"""The parts of a term's torque (:class:`~coopreach.terms.Term`), each of shape (nv,)."""


def _add_checked_torque(term: Term, s: LoopState, tau: Vector) -> None:
    """``term.add_torque(s, tau)`` for a user's term, each part's shape checked first.

    Raises
    ------
    DimensionError
        A part (or the whole torque) is not an array of shape (nv,): numpy would broadcast
        a scalar or a (1,) silently, or fail with a bare broadcast error.
    """
    cls = type(term)
    nv = s.system.nv
    if cls.add_torque is not Term.add_torque:
        parts = {}  # its own add_torque: only the result can be checked
    elif cls.torque is not Term.torque:
        parts = {"torque": term.torque(s)}
    else:
        parts = {name: getattr(term, name)(s) for name in TORQUE_PARTS}
    for name, part in parts.items():
        shape = np.shape(part)
        if shape != (nv,):
            raise DimensionError(
                f"term {term.kind or cls.__name__!r} ({cls.__name__}): {name}() returned "
                f"{type(part).__name__} of shape {shape}; expected an array of shape ({nv},) "
                f"(nv: both arms' joint velocities, left then right); return one torque [N·m] "
                "per joint of the stacked state")
    if not parts:
        try:
            term.add_torque(s, tau)
        except ValueError as exc:  # numpy's broadcast error, from inside the term
            if isinstance(exc, CoopreachError):
                raise
            raise DimensionError(
                f"term {term.kind or cls.__name__!r} ({cls.__name__}): add_torque() failed "
                f"on the stacked torque of shape ({nv},): {exc}; add one torque [N·m] per "
                "joint of the stacked state") from None
        return
    for part in parts.values():
        tau += part


def reaching_loop(system: DualArm, x_d: Any, Kp: Any, Kd: Any, *, coupling: str = "spring",
                  lam: Any = 0.5, lam_RL: Any = None, sign_map: Any = -1.0, Lambda: Any = None,
                  Kp_right: Any = None, Kd_right: Any = None, enforce_theorem: bool = True,
                  delay_left: Any = 0.0, delay_right: Any = 0.0, modulate: bool = False,
                  Kd_semidefinite: bool = False) -> ClosedLoop:
    """Cooperative reaching: Arimoto's law on both arms plus a coupling.

    Parameters
    ----------
    system : DualArm
        The two arms.
    x_d : array_like, shape (k,)
        Common target, world frame [m].
    Kp : float or array_like, shape (k,) or (k, k)
        Task stiffness [N/m] (left arm, and right arm unless ``Kp_right`` is given).
    Kd : float or array_like, shape (n,) or (n, n)
        Joint damping [N·m·s/rad] (left arm, and right unless ``Kd_right``).
    coupling : str
        ``"none"``, ``"spring"``, ``"velocity"`` or ``"output"``.
    lam, lam_RL : float or array_like
        λ_LR and λ_RL (``lam_RL=None``: equal to ``lam``).
    sign_map : float or array_like, shape (n,)
        Diagonal of the sign map S (−1: mirror; +1: plain synchronisation).
    Lambda : float or array_like, optional
        Λ of the output coupling [1/s].
    enforce_theorem : bool
        See :func:`coopreach.couplings.make_coupling`.
    delay_left, delay_right : float or DelayProfile
        Delays T_RL and T_LR of the coupling's channel [s] (SPEC §6.1); see
        :func:`coopreach.couplings.make_coupling`.
    modulate : bool
        √(1 − Ṫ) on delayed velocities.
    Kd_semidefinite : bool
        Accept K_d ⪰ 0 (e.g. 0): for a plant with physical joint damping (SPEC §6.2).

    Raises
    ------
    WrongTypeError
        ``system`` is not a :class:`~coopreach.dual_arm.DualArm`.
    """
    if not isinstance(system, DualArm):
        raise WrongTypeError(
            f"reaching_loop needs the two arms as a DualArm (e.g. DualArm.from_arms(left, "
            f"right), or a scenario's .system); received {repr(system)[:60]} "
            f"({type(system).__name__})")
    k = system.task_dim
    law_l = TaskSpaceReaching.create(Kp, Kd, x_d, system.left.nv, k,
                                     Kd_semidefinite=Kd_semidefinite)
    law_r = TaskSpaceReaching.create(Kp if Kp_right is None else Kp_right,
                                     Kd if Kd_right is None else Kd_right, x_d,
                                     system.right.nv, k, Kd_semidefinite=Kd_semidefinite)
    cpl = make_coupling(coupling, law_l, law_r, lam, lam_RL, sign_map, Lambda, enforce_theorem,
                        delay_left, delay_right, modulate)
    return ClosedLoop.from_laws(system, law_l, law_r, cpl)
