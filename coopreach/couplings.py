"""Couplings τ̄ between the two arms, with a sign map S (SPEC §3.2), as compositions of terms.

With e = q_L − S q_R the synchronisation error (S = +I: q_L → q_R; S = −I: q_L → −q_R):

=========  ==================================  ==================  ========================
kind       τ̄_L, τ̄_R                            storage             term
=========  ==================================  ==================  ========================
none       0                                   0                   (none)
spring     −K_L e, +S K_R e                    ½ eᵀ K_c e          ``CouplingSpring``
velocity   −D_L ė, +S D_R ė                    0 (dissipates)      ``CouplingDamper``
output     −D_L (ė + Λ e), +S D_R (ė + Λ e)    ½ eᵀ D_c Λ e        ``OutputCoupling``
=========  ==================================  ==================  ========================

The decks give K_L = K_pL λ_LR and K_R = K_pR λ_RL (springs) and D_L = K_dL λ_LR,
D_R = K_dR λ_RL (dampers). The theorems need K_L = K_R (=: K_c); the terms state this as
their conditions and :func:`make_coupling` raises :class:`GainError` unless
``enforce_theorem=False``, in which case the coupling records that the proof does not apply.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import terms as T
from ._checks import Matrix, Vector, check_matrix, check_positive_definite
from .delays.profiles import DelayProfile
from .exceptions import GainError, OptionError, ScenarioError
from .model.mirror import as_sign_map
from .terms.channel_delay import across_channel
from .terms.coupling_base import GAIN_CONDITION_RTOL  # noqa: F401  (re-exported)


@dataclass(frozen=True, eq=False)
class Coupling:
    """A coupling between the arms: its kind, sign map, gains and the terms it is made of.

    Attributes
    ----------
    kind : str
        One of :data:`COUPLING_KINDS`.
    sign_map : ndarray, shape (n,)
        Diagonal of S (±1).
    terms : tuple of Term
        The coupling's terms (empty for ``"none"``).
    proof_applies : bool
        False when the theorem's gain condition was waived (``enforce_theorem=False``).
    note : str
        Why the proof does not apply, or ``""``.
    channel : tuple of DelayProfile
        (T_RL, T_LR): the delays of the channel between the arms, or ``()`` when undelayed.
        Every coupling term added to a loop of this coupling crosses it
        (:meth:`across_channel`), whatever the coupling's own kind (``"none"`` too).
    """

    kind: str
    sign_map: Vector
    terms: tuple[T.Term, ...] = ()
    proof_applies: bool = True
    note: str = ""
    channel: tuple[DelayProfile, ...] = ()

    def across_channel(self, terms: Sequence[T.Term]) -> tuple[T.Term, ...]:
        """``terms`` as they act across :attr:`channel`: each coupling term delayed.

        Terms of one arm, plant terms and every term of an undelayed channel are unchanged;
        see :func:`coopreach.terms.channel_delay.across_channel`.

        Raises
        ------
        OptionError
            A coupling term that cannot cross a delayed channel (it is never run undelayed).
        """
        if not self.channel:
            return tuple(terms)
        return tuple(across_channel(t, *self.channel) for t in terms)

    @property
    def n(self) -> int:
        """Number of joints per arm."""
        return int(self.sign_map.shape[0])

    @property
    def term(self) -> T.SignMapCoupling | None:
        """The coupling's one term, or ``None`` for ``"none"``."""
        return self.terms[0] if self.terms else None  # type: ignore[return-value]

    @property
    def K_c(self) -> Matrix:
        """The common gain K_c (springs) or D_c (dampers) of the theorem; zero for none."""
        return self.term.K_c if self.term is not None else np.zeros((self.n, self.n))

    @property
    def K_left(self) -> Matrix:
        """The gain the left arm sees."""
        return self.term.K_left if self.term is not None else np.zeros((self.n, self.n))

    @property
    def K_right(self) -> Matrix:
        """The gain the right arm sees."""
        return self.term.K_right if self.term is not None else np.zeros((self.n, self.n))

    @property
    def Lambda(self) -> Matrix:
        """Λ of the output coupling [1/s]; zero for other kinds."""
        term = getattr(self.term, "inner", self.term)  # across a channel: the inner term's
        return term.Lambda if isinstance(term, T.OutputCoupling) else np.zeros((self.n, self.n))

    def error(self, q_left: Vector, q_right: Vector) -> Vector:
        """e = q_L − S q_R [rad]."""
        return q_left - self.sign_map * q_right

    # Pair-wise forms (no system needed), from the terms' own definitions.
    def torques(self, q_left: Vector, q_right: Vector, v_left: Vector, v_right: Vector
                ) -> tuple[Vector, Vector]:
        """(τ̄_L, τ̄_R), each (n,) [N·m]."""
        state, n = _pair_state(q_left, q_right, v_left, v_right)
        tau = np.zeros(2 * n)
        for term in self.terms:
            term.add_torque(state, tau)
        return tau[:n], tau[n:]

    def storage(self, q_left: Vector, q_right: Vector) -> float:
        """Coupling storage [J]: ½ eᵀ K_c e (spring), ½ eᵀ D_c Λ e (output), else 0."""
        state, _ = _pair_state(q_left, q_right, np.zeros_like(q_left), np.zeros_like(q_right))
        return float(sum(term.storage(state) for term in self.terms))

    def dissipation(self, v_left: Vector, v_right: Vector) -> float:
        """Power removed by the coupling [W]: ėᵀ D_c ė for velocity and output, else 0."""
        z = np.zeros_like(v_left)
        state, _ = _pair_state(z, z, v_left, v_right)
        return float(sum(term.dissipation(state) for term in self.terms))


@dataclass(frozen=True)
class _PairSystem:
    """The slices of a stacked pair (left first), for evaluating coupling terms alone."""

    nv: int
    q_slices: tuple[slice, slice]
    v_slices: tuple[slice, slice]


def _pair_state(q_left: Vector, q_right: Vector, v_left: Vector, v_right: Vector
                ) -> tuple[T.LoopState, int]:
    n = len(q_left)
    sl = (slice(0, n), slice(n, 2 * n))
    system = _PairSystem(2 * n, sl, sl)
    return T.LoopState(0.0, np.concatenate([q_left, q_right]),
                       np.concatenate([v_left, v_right]), system), n  # type: ignore[arg-type]


def _profile(value: Any) -> DelayProfile:
    if isinstance(value, DelayProfile):
        return value
    return DelayProfile.constant(value)


def no_coupling(n: int, channel: tuple[DelayProfile, ...] = ()) -> Coupling:
    """The uncoupled pair ("no information sharing").

    ``channel`` (T_RL, T_LR) is the delayed channel that coupling terms added later cross.
    """
    return Coupling("none", np.ones(n), channel=channel)


def _spring(law_left: Any, law_right: Any, lam_LR: Matrix, lam_RL: Matrix, S: Vector,
            Lambda: Matrix | None) -> T.Term:
    return T.CouplingSpring(S, law_left.coupling_stiffness(lam_LR),
                            law_right.coupling_stiffness(lam_RL),
                            ("K_pL λ_LR", "K_pR λ_RL", "K_c"))


def _velocity(law_left: Any, law_right: Any, lam_LR: Matrix, lam_RL: Matrix, S: Vector,
              Lambda: Matrix | None) -> T.Term:
    return T.CouplingDamper(S, law_left.Kd @ lam_LR, law_right.Kd @ lam_RL,
                            ("K_dL λ_LR", "K_dR λ_RL", "D_c"))


def _output(law_left: Any, law_right: Any, lam_LR: Matrix, lam_RL: Matrix, S: Vector,
            Lambda: Matrix | None) -> T.Term:
    if Lambda is None:
        raise GainError("the output coupling needs Lambda (Λ of y = q̇ + Λ q) [1/s]")
    return T.OutputCoupling(S, law_left.Kd @ lam_LR, law_right.Kd @ lam_RL,
                            ("K_dL λ_LR", "K_dR λ_RL", "D_c"), Lambda=Lambda)


def _delayed_spring(law_left: Any, law_right: Any, lam_LR: Matrix, lam_RL: Matrix, S: Vector,
                    Lambda: Matrix | None, delays: tuple[DelayProfile, DelayProfile],
                    modulate: bool) -> T.Term:
    return T.DelayedSpring(S, law_left.coupling_stiffness(lam_LR),
                           law_right.coupling_stiffness(lam_RL),
                           ("K_pL λ_LR", "K_pR λ_RL", "K_c"), *delays)


def _delayed_velocity(law_left: Any, law_right: Any, lam_LR: Matrix, lam_RL: Matrix,
                      S: Vector, Lambda: Matrix | None,
                      delays: tuple[DelayProfile, DelayProfile], modulate: bool) -> T.Term:
    return T.DelayedDamper(S, law_left.Kd @ lam_LR, law_right.Kd @ lam_RL,
                           ("K_dL λ_LR", "K_dR λ_RL", "D_c"), *delays, modulate=modulate)


def _wave(law_left: Any, law_right: Any, lam_LR: Matrix, lam_RL: Matrix, S: Vector,
          Lambda: Matrix | None, delays: tuple[DelayProfile, DelayProfile],
          modulate: bool) -> T.Term:
    return T.WaveChannel(S, law_left.Kd @ lam_LR, law_right.Kd @ lam_RL,
                         ("K_dL λ_LR", "K_dR λ_RL", "b (wave impedance)"), *delays)


DELAYED_BUILDERS: dict[str, Callable[..., T.Term]] = {
    "spring": _delayed_spring, "velocity": _delayed_velocity, "wave": _wave}
"""The coupling kinds with a delayed term of their own (and its theorem). Every other kind
crosses a delayed channel through :class:`~coopreach.terms.channel_delay.ChannelDelayed`."""


CouplingBuilder = Callable[[Any, Any, Matrix, Matrix, Vector, Any], T.Term]
COUPLING_BUILDERS: dict[str, CouplingBuilder | None] = {
    "none": None, "spring": _spring, "velocity": _velocity, "output": _output}
"""How each coupling kind is built from the laws' gains (``None``: no term)."""
COUPLING_KINDS = (*COUPLING_BUILDERS, "wave")
"""Every coupling kind; ``"wave"`` (wave variables) exists across a delayed channel only."""


def make_coupling(kind: str, law_left: Any, law_right: Any, lam_LR: Any = 0.5,
                  lam_RL: Any = None, sign_map: Any = -1.0, Lambda: Any = None,
                  enforce_theorem: bool = True, delay_left: Any = 0.0, delay_right: Any = 0.0,
                  modulate: bool = False) -> Coupling:
    """Build a coupling from the gains as the decks write them.

    Parameters
    ----------
    kind : str
        ``"none"``, ``"spring"``, ``"velocity"`` or ``"output"``.
    law_left, law_right :
        The primary laws (they give K_p for springs and K_d for dampers).
    lam_LR, lam_RL : float or ndarray, shape (n,) or (n, n)
        Coupling gains λ_LR and λ_RL (dimensionless); ``lam_RL=None`` means λ_RL = λ_LR.
    sign_map : float or ndarray, shape (n,)
        Diagonal of S; −1 is the decks' mirror, +1 plain synchronisation.
    Lambda : float or ndarray, shape (n,) or (n, n)
        Λ of the output coupling [1/s] (required for ``"output"``).
    enforce_theorem : bool
        Raise :class:`GainError` when the theorem's condition fails (default). With False
        the coupling is built anyway and marks ``proof_applies = False``.
    delay_left, delay_right : float or DelayProfile
        T_RL (the right arm's signal as the left arm receives it) and T_LR [s]; a nonzero
        delay builds the delayed term of :data:`DELAYED_BUILDERS` (SPEC §6.1), or the kind's
        term across the channel (:class:`~coopreach.terms.channel_delay.ChannelDelayed`,
        e.g. ``"output"``). The coupling keeps the channel (:attr:`Coupling.channel`), so
        coupling terms added later (``ClosedLoop.with_terms``) cross it too, ``"none"``
        included.
    modulate : bool
        Scale delayed velocities by √(1 − Ṫ) (velocity coupling).

    Raises
    ------
    ScenarioError
        Unknown kind (a ``LookupError``; the message lists the kinds).
    GainError
        Gains not positive semi-definite, or the theorem's condition violated.
    """
    if kind not in COUPLING_KINDS:
        raise ScenarioError(f"no coupling kind {kind!r}; kinds: {list(COUPLING_KINDS)}")
    n = law_left.n
    if law_right.n != n:
        raise GainError(f"the arms have {n} and {law_right.n} joints; couplings need equal n")
    delays = (_profile(delay_left), _profile(delay_right))
    delayed = not all(p.is_zero for p in delays)
    channel = delays if delayed else ()
    if kind == "wave" and any(p.is_zero for p in delays):
        raise OptionError("the wave-variable channel needs a delay > 0 both ways (at zero "
                          "delay it is a rigid link); set delay_left and delay_right")
    own = delayed and kind in DELAYED_BUILDERS  # a delayed term of its own, with its theorem
    builder = DELAYED_BUILDERS[kind] if own else COUPLING_BUILDERS[kind]
    if builder is None:
        return no_coupling(n, channel)
    S = as_sign_map(sign_map, n)
    lam_LR = check_matrix(lam_LR, (n, n), "lambda_LR")
    lam_RL = lam_LR if lam_RL is None else check_matrix(lam_RL, (n, n), "lambda_RL")
    check_positive_definite(lam_LR, "lambda_LR", semi=True)
    check_positive_definite(lam_RL, "lambda_RL", semi=True)
    Lam = None if Lambda is None else check_matrix(Lambda, (n, n), "Lambda")
    if own:
        term = builder(law_left, law_right, lam_LR, lam_RL, S, Lam, delays, modulate)
    else:  # undelayed, or across the channel (what its other arm sends arrives late)
        term = across_channel(builder(law_left, law_right, lam_LR, lam_RL, S, Lam), *delays)
    # the arms' damping, for conditions that involve it (the delayed spring's)
    context = (T.JointDamping(0, law_left.Kd), T.JointDamping(1, law_right.Kd))
    notes = T.enforce(term.conditions(context), enforce_theorem)
    return Coupling(kind, S, (term,), proof_applies=not notes, note="; ".join(notes),
                    channel=channel)
