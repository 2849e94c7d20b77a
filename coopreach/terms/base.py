r"""What every control term is: the :class:`Term` contract, the state it reads, its conditions.

A controller is a list of terms; the closed loop applies τ = Σ τ_term to the plant
M(q) a + C(q, v) v + g(q) = τ. Each term owns everything about itself:

- its torque, split into a **conservative** part (minus the gradient of its storage), a
  **dissipative** part (whose power, against the storage's velocity w, is minus its
  dissipation rate) and a **feedforward** part (cancels plant dynamics, e.g. M q̈_d);
- its **storage** [J] and **dissipation rate** [W] ≥ 0, so the power balance
  V(t) + ∫ dissipation = V(0) is generic, not written per law;
- its **gain conditions** (the theorem's hypotheses) with their messages;
- its **compiled form**: a tuple of :mod:`~coopreach.terms.primitives`, or ``None`` when it
  runs on the Python reference path only.

The storage of the whole loop is the plant's (kinetic ½ wᵀ M w per arm, w = v − v_ref, plus
the gravity potential P(q)) plus every term's; see :class:`coopreach.ClosedLoop`.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._checks import Matrix, Vector
from ..exceptions import GainError, OptionError

if TYPE_CHECKING:
    from ..delays.history import History
    from ..delays.profiles import DelayProfile
    from ..system.dual_arm import DualArm
    from .primitives import Primitive

SIDES = ("left", "right")
"""The two arms, in the order of the stacked state."""
PARTS = ("left", "right", "coupling")
"""The storage parts a term can add to: one arm's, or the coupling's."""
NEEDS = frozenset({"x", "J", "M", "C", "g", "history", "features"})
"""What a term can ask the loop to compute at a state: end points x, Jacobians J,
the inertia matrix M, the Coriolis matrix C, the generalised gravity g, the run's past; and
what it reads when given: camera ``features`` (:attr:`LoopState.features`)."""


def side_index(side: str) -> int:
    """0 for ``"left"``, 1 for ``"right"``; :class:`OptionError` otherwise."""
    if side not in SIDES:
        raise OptionError(f"side must be 'left' or 'right'; received {side!r}")
    return SIDES.index(side)


@dataclass
class LoopState:
    """The closed loop at one instant, as the terms read it.

    Attributes
    ----------
    t : float
        Time [s].
    q, v : ndarray, shape (nq,), (nv,)
        Stacked configuration [rad] and velocity [rad/s], left then right.
    system : DualArm
        The two arms (slices, task dimension, model).
    x : tuple of ndarray, shape (k,)
        End points (left, right), world frame [m] (``None`` unless a term needs ``"x"``).
    J : tuple of ndarray, shape (k, n)
        Translational end-point Jacobians, ``LOCAL_WORLD_ALIGNED``, each arm's own columns
        [m/rad] (``None`` unless needed).
    M, C : ndarray, shape (nv, nv)
        Inertia [kg·m²] and Coriolis [N·m·s/rad] matrices of both arms (``None`` unless needed).
    g : ndarray, shape (nv,)
        Generalised gravity [N·m] (``None`` unless needed).
    history : History, optional
        The run's past (:class:`coopreach.delays.history.History`), for delayed terms.
    features : tuple of ndarray, optional
        What cameras measured of each end point (left, right), shape (m,) each, as a
        sampled controller holds it (:mod:`coopreach.camera`); ``None``: an ideal camera,
        the image terms project x themselves.
    """

    t: float
    q: Vector
    v: Vector
    system: DualArm
    x: tuple[Vector, Vector] | None = None
    J: tuple[Matrix, Matrix] | None = None
    M: Matrix | None = None
    C: Matrix | None = None
    g: Vector | None = None
    history: History | None = None
    features: tuple[Vector, Vector] | None = None

    def q_of(self, side: int) -> Vector:
        """q of arm ``side`` (0 left, 1 right) [rad]."""
        return self.q[self.system.q_slices[side]]

    def v_of(self, side: int) -> Vector:
        """v of arm ``side`` [rad/s]."""
        return self.v[self.system.v_slices[side]]


@dataclass(frozen=True)
class Samples:
    """A trajectory's samples, for computing a term's storage along it at once.

    Attributes
    ----------
    t : ndarray, shape (N,)
    q, v : ndarray, shape (N, nq), (N, nv)
    x : tuple of ndarray, shape (N, k)
        End points (left, right), world frame [m].
    state : callable
        ``state(j) -> LoopState`` with everything computed at sample j, for terms whose
        storage needs more than q, v and x.
    potential : ndarray, shape (N, 2), optional
        Each arm's gravity potential P_i [J] (:meth:`DualArm.gravity_potentials`), when
        the loop has computed it.
    """

    t: Vector
    q: Vector
    v: Vector
    x: tuple[Vector, Vector]
    system: DualArm
    state: Callable[[int], LoopState]
    potential: Vector | None = None

    def q_of(self, side: int) -> Vector:
        """(N, n) configurations of arm ``side`` [rad]."""
        return self.q[:, self.system.q_slices[side]]

    @cached_property
    def _splines(self) -> tuple[Any, Any]:
        from scipy.interpolate import CubicHermiteSpline, CubicSpline

        # the past before t = 0 is the state at 0 at rest: prepend one point a step earlier
        h = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 1.0
        t = np.concatenate([[self.t[0] - h], self.t])
        q = np.vstack([self.q[:1], self.q])
        v = np.vstack([self.v[:1], self.v])
        dq = np.vstack([np.zeros_like(self.v[:1]), self.v])
        return CubicHermiteSpline(t, q, dq, axis=0), CubicSpline(t, v, axis=0)

    def past(self, times: Vector) -> tuple[Vector, Vector]:
        """(q, v) at ``times`` (N,) interpolated from the samples [rad, rad/s].

        The state at t = 0 before it. Cubic: error O(Δt_out⁴).
        """
        times = np.asarray(times, dtype=float)
        qs, vs = self._splines
        before = times <= self.t[0]
        q, v = qs(np.maximum(times, self.t[0])), vs(np.maximum(times, self.t[0]))
        q[before], v[before] = self.q[0], self.v[0]
        return q, v

    def v_of(self, side: int) -> Vector:
        """(N, n) velocities of arm ``side`` [rad/s]."""
        return self.v[:, self.system.v_slices[side]]


@dataclass(frozen=True)
class Condition:
    """One hypothesis of a stability theorem, evaluated for a term's gains.

    Attributes
    ----------
    name : str
        What is required, in the math's words (``"K_pL λ_LR = K_pR λ_RL"``).
    holds : bool
        Whether it holds for these gains.
    message : str
        Why it fails (what was received), or ``""``.
    fix : str
        How to make it hold.
    gain : bool
        True for a condition on the gains, which raises unless the user waives it; False
        for another hypothesis (e.g. mirrored references), which is only recorded.
    """

    name: str
    holds: bool
    message: str = ""
    fix: str = ""
    gain: bool = True


class Term:
    """One control term: its torque, storage, dissipation, conditions and compiled form.

    Subclasses are frozen dataclasses of their parameters (units in their docstrings) and
    set the class attributes below. Override what the term has; the defaults are "none".

    Attributes
    ----------
    kind : str
        Registry name (:func:`coopreach.terms.register_term`).
    part : str
        The storage part it adds to: ``"left"``, ``"right"`` or ``"coupling"``.
    needs : frozenset of str
        What it reads from the :class:`LoopState` besides t, q, v (subset of :data:`NEEDS`).
    plant : bool
        True for a force of the plant itself (joint friction, :mod:`~.friction`), False for
        a controller's term. A sampled controller (:mod:`coopreach.sampled`) computes only
        the controller's terms; plant terms act continuously.
    crosses_delay : bool
        True (default) when a coupling term can run across a delayed channel by reading
        the other arm's (q, v) late (:mod:`~.channel_delay`); False for one that reads
        signals the channel does not carry (it is then refused across a delay).
    signals_size : int
        Floats of its own the term sends through the channel, which the past of a run
        carries after q and v (a wave channel's outgoing waves); 0 for every other term.
    live_storage : bool
        True when the term's storage is integrated during the run (a delayed damper's
        window integral over the past), False when it is a function of the samples.

    This class declares everything the loop, the drivers and the engine read of a term:
    the attributes above and the methods below. Nothing else is probed.
    """

    kind: ClassVar[str] = ""
    needs: ClassVar[frozenset[str]] = frozenset()
    plant: ClassVar[bool] = False
    crosses_delay: ClassVar[bool] = True
    signals_size: ClassVar[int] = 0
    live_storage: ClassVar[bool] = False
    part: str = "coupling"

    # ---- torque ----------------------------------------------------------------------
    def conservative(self, s: LoopState) -> Vector:
        """The part of the torque that is minus the gradient of :meth:`storage` (nv,) [N·m]."""
        return np.zeros(s.system.nv)

    def dissipative(self, s: LoopState) -> Vector:
        """The part whose power −wᵀτ equals :meth:`dissipation` (nv,) [N·m]."""
        return np.zeros(s.system.nv)

    def feedforward(self, s: LoopState) -> Vector:
        """The part that cancels plant dynamics and enters no storage (nv,) [N·m]."""
        return np.zeros(s.system.nv)

    def delayed(self, s: LoopState) -> Vector:
        """The part that reads the past through a delayed channel (nv,) [N·m].

        Its power, with the storage's explicit time rate, balances as
        dissipation = −wᵀ(dissipative + delayed) − :meth:`storage_time_rate` + :meth:`supply`.
        """
        return np.zeros(s.system.nv)

    def torque(self, s: LoopState) -> Vector:
        """The whole torque of the term (nv,) [N·m]."""
        return (self.conservative(s) + self.dissipative(s) + self.feedforward(s)
                + self.delayed(s))

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """Add the torque to ``tau`` (nv,) in place: the hot path of the reference loop."""
        tau += self.torque(s)

    # ---- energy ----------------------------------------------------------------------
    def storage(self, s: LoopState) -> float:
        """The term's storage [J] (0 for pure dampers)."""
        return 0.0

    def dissipation(self, s: LoopState) -> float:
        """The power the term removes [W], ≥ 0."""
        return 0.0

    def storage_time_rate(self, s: LoopState) -> float:
        """dV/dt of the storage beyond ∇_q V · v [W] (0 for storages of the present state).

        The rate of a storage over the past, such as a Krasovskii window integral.
        """
        return 0.0

    def supply(self, s: LoopState) -> float:
        """Power the term puts into the storage that no theorem balances [W]; 0 by default.

        The cross terms of a delayed spring; time-varying delays without modulation.

        The loop reports its integral: V(t) + ∫ dissipation − V(0) = ∫ supply.
        """
        return 0.0

    def delays(self) -> tuple[DelayProfile, ...]:
        """The delay profiles of the term's channels (empty for undelayed terms)."""
        return ()

    def storage_samples(self, samples: Samples) -> Vector:
        """:meth:`storage` along N samples (N,) [J]; override with a vectorised form.

        A term that stores nothing (its :meth:`storage` is the default) gives zeros at once.
        """
        if type(self).storage is Term.storage:
            return np.zeros(len(samples.t))
        return np.array([self.storage(samples.state(j)) for j in range(len(samples.t))])

    def supply_samples(self, samples: Samples) -> Vector:
        """:meth:`supply` along N samples (N,) [W]; zeros for a term without supply.

        A term with a supply must override this (after a run its past is the samples').
        """
        if type(self).supply is Term.supply:
            return np.zeros(len(samples.t))
        raise NotImplementedError(f"term {self.kind!r} has a supply but no supply_samples")

    def reference_velocity(self, side: int, t: float) -> Vector | None:
        """v_ref of arm ``side`` in its kinetic storage ½ (v − v_ref)ᵀ M (v − v_ref), or None."""
        return None

    # ---- theory and compilation ---------------------------------------------------------
    def conditions(self, terms: Sequence[Term] = (), system: DualArm | None = None
                   ) -> tuple[Condition, ...]:
        """The theorem's hypotheses for these gains.

        ``terms`` is the whole controller and ``system`` the arms it runs on (both optional:
        a term's own gain conditions need neither).
        """
        return ()

    def primitives(self, system: DualArm) -> tuple[Primitive, ...] | None:
        """The compiled form, or ``None`` if the term runs on the Python path only."""
        return None

    # ---- what a run records of the term ----------------------------------------------
    def coupling_sign_map(self) -> Vector | None:
        """S (n,) of a coupling through e = q_L − S q_R, or ``None``.

        By default the term's ``sign_map`` field: a coupling declares its S as a dataclass
        field of that name (as the built-in couplings and ``examples/custom_coupling.py``
        do); a term without one has no sign map.
        """
        return _declared_field(self, "sign_map")

    def target(self) -> tuple[int, str, Vector] | None:
        """``(side, name, value)``: the target of a per-arm law, or ``None``.

        ``name`` is ``"x_d"`` (a task target, world frame [m]) or ``"q_d"`` (a joint target
        [rad]). By default the term's ``side`` field with its ``x_d`` or ``q_d`` field (the
        task springs and the joint spring declare them so).
        """
        side = _declared_field(self, "side")
        for name in ("x_d", "q_d"):
            value = _declared_field(self, name)
            if side is not None and value is not None:
                return int(side), name, np.asarray(value, dtype=float)
        return None

    def camera_rig(self) -> Any | None:
        """The camera rig the term measures through (an image-space spring's), or ``None``.

        By default the term's ``rig`` field.
        """
        return _declared_field(self, "rig")

    @classmethod
    def example(cls, system: DualArm) -> Term:
        """A representative instance on ``system`` (used by the contract tests)."""
        raise NotImplementedError(f"term {cls.kind!r} gives no example")

    def describe(self) -> str:
        """One line for run metadata: the kind and its side or sign map."""
        return f"{self.kind}({self.part})"


def _declared_field(term: Term, name: str) -> Any:
    """The value of ``term``'s dataclass field ``name``, or ``None`` if it declares none."""
    if name in _field_names(type(term)):
        return getattr(term, name)
    return None


@functools.lru_cache(maxsize=256)
def _field_names(cls: type) -> frozenset[str]:
    """The dataclass fields of the class ``cls`` (none if it is not a dataclass)."""
    if not dataclasses.is_dataclass(cls):
        return frozenset()
    return frozenset(f.name for f in dataclasses.fields(cls))


def failed(conditions: Sequence[Condition]) -> list[Condition]:
    """The conditions that do not hold."""
    return [c for c in conditions if not c.holds]


def enforce(conditions: Sequence[Condition], enforce_theorem: bool) -> list[str]:
    """Raise :class:`GainError` for failed conditions, or return their notes if waived.

    Parameters
    ----------
    conditions : sequence of Condition
    enforce_theorem : bool
        True: any failure raises, naming each and how to fix it. False: the failures are
        returned as notes (the run records ``proof_applies = False`` and why).
    """
    bad = failed(conditions)
    raising = [c for c in bad if c.gain]
    if raising and enforce_theorem:
        fixes = "; ".join(dict.fromkeys(c.fix for c in raising if c.fix))
        raise GainError("; ".join(_note(c) for c in raising) + (f"; {fixes}" if fixes else "")
                        + "; or pass enforce_theorem=False to study the pair without the proof")
    return [_note(c) for c in bad]


def _note(c: Condition) -> str:
    return c.message or f"the theorem needs {c.name}"


def stacked(system: DualArm, side: int, value: Vector) -> Vector:
    """An (nv,) torque that is ``value`` on arm ``side`` and zero elsewhere."""
    out = np.zeros(system.nv)
    out[system.v_slices[side]] = value
    return out


_QUADRATIC_COLUMNS = 8
"""Widest E that :func:`quadratic_samples` sums column by column (beyond, einsum's loop)."""
_QUADRATIC_ROWS = 16
"""Fewest rows it does so for: einsum orders its loop otherwise for a few rows (measured:
m = 2 with N = 1 or 2), and a few rows cost nothing either way."""


def quadratic_samples(E: Vector, K: Matrix) -> Vector:
    """½ eᵢᵀ K eᵢ for each row of E (N, m) [J].

    For C-ordered float E (16 rows or more) and K with m ≤ 8 columns the sum runs column
    pair by column pair,
    ``acc += (E[:, i] K[i, j]) E[:, j]`` for i, then j, from 0: the very products and order
    of ``np.einsum("ni,ij,nj->n", E, K, E)`` on such arrays (bit for bit, tested), in a
    sixth of its time for m = 2 (its nditer steps one row at a time). Else einsum itself.
    """
    m = E.shape[1] if E.ndim == 2 else 0
    if (0 < m <= _QUADRATIC_COLUMNS and E.shape[0] >= _QUADRATIC_ROWS
            and E.dtype == np.float64 and K.dtype == np.float64
            and K.shape == (m, m) and E.flags.c_contiguous and K.flags.c_contiguous):
        acc = np.zeros(E.shape[0])
        tmp = np.empty(E.shape[0])
        for i in range(m):
            Ei = E[:, i]
            for j in range(m):
                np.multiply(Ei, K[i, j], out=tmp)
                tmp *= E[:, j]
                acc += tmp
        acc *= 0.5
        return acc
    return 0.5 * np.einsum("ni,ij,nj->n", E, K, E)
