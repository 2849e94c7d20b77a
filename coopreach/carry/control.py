r"""Cooperative task-space control of a held object, as terms on the two arms (SPEC §6.4).

The cooperative task space of Uchiyama & Dauchez (Caccavale et al. 2008): the absolute
position x_a = ½ (x_L + x_R) and the relative position x_r = x_R − x_L of the hands. With
grasp points symmetric about the object's centre of mass (:mod:`coopreach.carry.object`), x_a is the
centre of mass whenever the grasp holds. Each term acts on the arms only (the object has no
actuator) and keeps the :class:`~coopreach.terms.Term` contract: torque split into a
conservative part (−∂V/∂q) and a dissipative part, with its storage and dissipation. Each is
a registered term kind (:func:`~coopreach.terms.register_term`: ``coopreach list --terms``
lists them, ``--term coopreach.carry.control:Squeeze`` adds one to a run, and the term
contract's tests run each on the free arms as on any term); their compiled form runs on the
closed chain's engine only (:mod:`coopreach.carry.primitives`).

==================================  ====================================================
term                                hand forces f_i on the object, torque τ_i = J_iᵀ f_i
==================================  ====================================================
:class:`AbsoluteSpringDamper`       f_L = f_R = −½ (K_a Δx_a + D_a ẋ_a)
:class:`RelativeSpringDamper`       f_L = +(K_r Δx_r + D_r ẋ_r), f_R = −(same)
:class:`Squeeze`                    f_L = +s û, f_R = −s û,  û = x_r / ‖x_r‖
:class:`ObjectGravityCompensation`  f_L = f_R = −½ m g  (g the gravity vector)
:class:`HandOrientation`            moment −K_o φ − D_o ω on one hand, φ = log(R R_dᵀ)
==================================  ====================================================

Storages: ½ Δx_aᵀ K_a Δx_a, ½ Δx_rᵀ K_r Δx_r, s ‖x_r‖, m gᵀ x_a (= −P_object),
½ K_o ‖φ‖². While the grasp holds ‖x_r‖ is the grasp distance, so the squeeze stores nothing
that can change: an internal force does no work. The sum with the arms' joint damping and
gravity compensation (:func:`carry_loop`) is a :class:`~coopreach.ClosedLoop` on the arms;
the chain's storage adds the kinetic energy of arms and object (:mod:`coopreach.sim.carry`).
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin

from .._checks import Matrix, Vector, check_matrix, check_positive_definite
from ..closed_loop import ClosedLoop
from ..exceptions import DimensionError, WrongTypeError
from ..system.dual_arm import DualArm
from ..terms import Condition, GravityCompensation, JointDamping, LoopState, Term, register_term
from ..terms.base import Samples, stacked
from .primitives import HandForceBlock, HandOrientationBlock, HandSqueezeBlock

SQUEEZE_MIN_DISTANCE = 1e-9
"""‖x_r‖ [m] below which the squeeze direction is undefined (the hands coincide)."""


def _pair(s: LoopState, f_left: Vector, f_right: Vector) -> Vector:
    """τ = (J_Lᵀ f_L, J_Rᵀ f_R) stacked (nv,) [N·m]."""
    tau = np.zeros(s.system.nv)
    tau[s.system.v_slices[0]] = s.J[0].T @ f_left
    tau[s.system.v_slices[1]] = s.J[1].T @ f_right
    return tau


def _rates(s: LoopState) -> tuple[Vector, Vector]:
    """(ẋ_L, ẋ_R) [m/s].

    The Jacobians are computed here when the state has none (the loop's dissipation rate
    reads t, q, v only).
    """
    J = s.J if s.J is not None else s.system.jacobians(s.q)
    return J[0] @ s.v_of(0), J[1] @ s.v_of(1)


def _quadratic(dx: Matrix, K: Matrix) -> Vector:
    """½ dxᵀ K dx per row of dx (N, k) [J]."""
    return 0.5 * np.einsum("ni,ij,nj->n", dx, K, dx)


def _psd(K: Matrix, name: str) -> Condition:
    ok = bool(np.allclose(K, K.T) and np.linalg.eigvalsh(0.5 * (K + K.T)).min() >= -1e-12)
    return Condition(f"{name} ⪰ 0", ok, "" if ok else f"{name} is not symmetric PSD",
                     f"use a symmetric non-negative {name}")


@register_term
@dataclass(frozen=True, eq=False)
class AbsoluteSpringDamper(Term):
    r"""Spring-damper on the absolute position: f_L = f_R = −½ (K_a Δx_a + D_a ẋ_a).

    Parameters
    ----------
    Ka : ndarray, shape (k, k)
        Stiffness [N/m], symmetric positive definite.
    Da : ndarray, shape (k, k)
        Damping [N·s/m], symmetric positive semi-definite.
    x_d : ndarray, shape (k,)
        Target of x_a (the object's centre of mass), world frame [m].
    """

    Ka: Matrix
    Da: Matrix
    x_d: Vector
    kind: ClassVar[str] = "carry_absolute"
    needs: ClassVar[frozenset[str]] = frozenset({"x", "J"})

    @classmethod
    def create(cls, k: int, Ka: Any, Da: Any, x_d: Any) -> AbsoluteSpringDamper:
        """Check shapes and definiteness (k task coordinates)."""
        Ka = check_matrix(Ka, (k, k), "Ka (absolute stiffness)")
        check_positive_definite(Ka, "Ka (absolute stiffness)")
        Da = check_matrix(Da, (k, k), "Da (absolute damping)")
        check_positive_definite(Da, "Da (absolute damping)", semi=True)
        return cls(Ka, Da, check_matrix(np.diag(x_d), (k, k), "x_d").diagonal().copy())

    def conservative(self, s: LoopState) -> Vector:
        """J_iᵀ (−½ K_a Δx_a) on each arm."""
        f = -0.5 * self.Ka @ (0.5 * (s.x[0] + s.x[1]) - self.x_d)
        return _pair(s, f, f)

    def dissipative(self, s: LoopState) -> Vector:
        """J_iᵀ (−½ D_a ẋ_a) on each arm."""
        dl, dr = _rates(s)
        f = -0.5 * self.Da @ (0.5 * (dl + dr))
        return _pair(s, f, f)

    def storage(self, s: LoopState) -> float:
        """½ Δx_aᵀ K_a Δx_a [J]."""
        dx = 0.5 * (s.x[0] + s.x[1]) - self.x_d
        return 0.5 * float(dx @ self.Ka @ dx)

    def dissipation(self, s: LoopState) -> float:
        """ẋ_aᵀ D_a ẋ_a [W]."""
        dl, dr = _rates(s)
        xa_dot = 0.5 * (dl + dr)
        return float(xa_dot @ self.Da @ xa_dot)

    def storage_samples(self, samples: Samples) -> Vector:
        """½ Δx_aᵀ K_a Δx_a along the samples [J]."""
        return _quadratic(0.5 * (samples.x[0] + samples.x[1]) - self.x_d, self.Ka)

    def primitives(self, system: DualArm) -> tuple[HandForceBlock]:
        """f_L = f_R = ½ K_a x_d − ¼ K_a (x_L + x_R) − ¼ D_a (ẋ_L + ẋ_R)."""
        Kq, Dq = 0.25 * self.Ka, 0.25 * self.Da
        c = 0.5 * self.Ka @ self.x_d
        return (HandForceBlock(np.block([[Kq, Kq], [Kq, Kq]]), np.block([[Dq, Dq], [Dq, Dq]]),
                               np.concatenate([c, c])),)

    def conditions(self, terms: Sequence[Term] = (), system: DualArm | None = None
                   ) -> tuple[Condition, ...]:
        """K_a ⪰ 0 and D_a ⪰ 0."""
        return (_psd(self.Ka, "K_a"), _psd(self.Da, "D_a"))

    @classmethod
    def example(cls, system: DualArm) -> AbsoluteSpringDamper:
        """Towards 0.9 × the hands' midpoint at q = 0."""
        xl, xr = system.end_points(np.zeros(system.nq))
        k = system.task_dim
        return cls.create(k, np.diag(np.linspace(40.0, 60.0, k)), 3.0, 0.45 * (xl + xr))


@register_term
@dataclass(frozen=True, eq=False)
class RelativeSpringDamper(Term):
    r"""Spring-damper holding the relative position: f_L = +F, f_R = −F, F = K_r Δx_r + D_r ẋ_r.

    Parameters
    ----------
    Kr : ndarray, shape (k, k)
        Stiffness [N/m], symmetric positive semi-definite.
    Dr : ndarray, shape (k, k)
        Damping [N·s/m], symmetric positive semi-definite.
    x_r_d : ndarray, shape (k,)
        Held x_R − x_L, world frame [m] (for a pinned bar it also sets the bar's direction).
    """

    Kr: Matrix
    Dr: Matrix
    x_r_d: Vector
    kind: ClassVar[str] = "carry_relative"
    needs: ClassVar[frozenset[str]] = frozenset({"x", "J"})

    @classmethod
    def create(cls, k: int, Kr: Any, Dr: Any, x_r_d: Any) -> RelativeSpringDamper:
        """Check shapes and semi-definiteness."""
        Kr = check_matrix(Kr, (k, k), "Kr (relative stiffness)")
        check_positive_definite(Kr, "Kr (relative stiffness)", semi=True)
        Dr = check_matrix(Dr, (k, k), "Dr (relative damping)")
        check_positive_definite(Dr, "Dr (relative damping)", semi=True)
        return cls(Kr, Dr, check_matrix(np.diag(x_r_d), (k, k), "x_r_d").diagonal().copy())

    def conservative(self, s: LoopState) -> Vector:
        """(+J_Lᵀ K_r Δx_r, −J_Rᵀ K_r Δx_r)."""
        F = self.Kr @ (s.x[1] - s.x[0] - self.x_r_d)
        return _pair(s, F, -F)

    def dissipative(self, s: LoopState) -> Vector:
        """(+J_Lᵀ D_r ẋ_r, −J_Rᵀ D_r ẋ_r)."""
        dl, dr = _rates(s)
        F = self.Dr @ (dr - dl)
        return _pair(s, F, -F)

    def storage(self, s: LoopState) -> float:
        """½ Δx_rᵀ K_r Δx_r [J]."""
        dx = s.x[1] - s.x[0] - self.x_r_d
        return 0.5 * float(dx @ self.Kr @ dx)

    def dissipation(self, s: LoopState) -> float:
        """ẋ_rᵀ D_r ẋ_r [W]."""
        dl, dr = _rates(s)
        return float((dr - dl) @ self.Dr @ (dr - dl))

    def storage_samples(self, samples: Samples) -> Vector:
        """½ Δx_rᵀ K_r Δx_r along the samples [J]."""
        return _quadratic(samples.x[1] - samples.x[0] - self.x_r_d, self.Kr)

    def primitives(self, system: DualArm) -> tuple[HandForceBlock]:
        """f_L = −K_r (x_L − x_R) − K_r x_r,d − D_r (ẋ_L − ẋ_R), f_R its negative."""
        K, D, c = self.Kr, self.Dr, self.Kr @ self.x_r_d
        return (HandForceBlock(np.block([[K, -K], [-K, K]]), np.block([[D, -D], [-D, D]]),
                               np.concatenate([-c, c])),)

    def conditions(self, terms: Sequence[Term] = (), system: DualArm | None = None
                   ) -> tuple[Condition, ...]:
        """K_r ⪰ 0 and D_r ⪰ 0."""
        return (_psd(self.Kr, "K_r"), _psd(self.Dr, "D_r"))

    @classmethod
    def example(cls, system: DualArm) -> RelativeSpringDamper:
        """Holding the relative position at q = 0."""
        xl, xr = system.end_points(np.zeros(system.nq))
        return cls.create(system.task_dim, 30.0, 2.0, xr - xl)


@register_term
@dataclass(frozen=True, eq=False)
class Squeeze(Term):
    r"""A commanded internal force: f_L = +s û, f_R = −s û, û = x_r/‖x_r‖ (s > 0 squeezes).

    Conservative, with storage s ‖x_r‖ [J], constant while the grasp holds.

    Parameters
    ----------
    force : float
        s [N]: the compression the hands put on the object along the line between them.
    """

    force: float
    kind: ClassVar[str] = "carry_squeeze"
    needs: ClassVar[frozenset[str]] = frozenset({"x", "J"})

    def conservative(self, s: LoopState) -> Vector:
        """(J_Lᵀ s û, −J_Rᵀ s û)."""
        r = s.x[1] - s.x[0]
        u = r / max(float(np.linalg.norm(r)), SQUEEZE_MIN_DISTANCE)
        return _pair(s, self.force * u, -self.force * u)

    def storage(self, s: LoopState) -> float:
        """s ‖x_r‖ [J]."""
        return self.force * float(np.linalg.norm(s.x[1] - s.x[0]))

    def storage_samples(self, samples: Samples) -> Vector:
        """s ‖x_r‖ along the samples [J]."""
        return self.force * np.linalg.norm(samples.x[1] - samples.x[0], axis=1)

    def primitives(self, system: DualArm) -> tuple[HandSqueezeBlock]:
        """The engine's squeeze."""
        return (HandSqueezeBlock(float(self.force)),)

    @classmethod
    def example(cls, system: DualArm) -> Squeeze:
        """A 5 N squeeze."""
        return cls(5.0)


@register_term
@dataclass(frozen=True, eq=False)
class ObjectGravityCompensation(Term):
    r"""The object's weight carried half by each hand: f_L = f_R = −½ m g.

    Its storage m gᵀ x_a [J] is minus the object's gravity potential −m gᵀ c (c = x_a while
    the grasp holds), so the two cancel in the chain's storage.

    Parameters
    ----------
    mass : float
        m [kg].
    gravity : ndarray, shape (k,)
        The gravity vector g, world frame [m/s²] (its first k components).
    """

    mass: float
    gravity: Vector
    kind: ClassVar[str] = "carry_object_gravity"
    needs: ClassVar[frozenset[str]] = frozenset({"x", "J"})

    def _force(self) -> Vector:
        return -0.5 * self.mass * self.gravity

    def conservative(self, s: LoopState) -> Vector:
        """J_iᵀ (−½ m g) on each arm."""
        f = self._force()
        return _pair(s, f, f)

    def storage(self, s: LoopState) -> float:
        """m gᵀ x_a [J]."""
        return self.mass * float(self.gravity @ (0.5 * (s.x[0] + s.x[1])))

    def storage_samples(self, samples: Samples) -> Vector:
        """m gᵀ x_a along the samples [J]."""
        return self.mass * ((0.5 * (samples.x[0] + samples.x[1])) @ self.gravity)

    def primitives(self, system: DualArm) -> tuple[HandForceBlock]:
        """A constant force −½ m g on each hand."""
        n = 2 * len(self.gravity)
        return (HandForceBlock(np.zeros((n, n)), np.zeros((n, n)),
                               np.concatenate([self._force(), self._force()])),)

    @classmethod
    def example(cls, system: DualArm) -> ObjectGravityCompensation:
        """0.5 kg under a gravity vector with a component in every task axis."""
        return cls(0.5, np.array([1.0, -9.81, -2.0])[: system.task_dim])


@register_term
@dataclass(frozen=True, eq=False)
class HandOrientation(Term):
    r"""Spring-damper on one hand's orientation: moment μ = −K_o φ − D_o ω, φ = log(R R_dᵀ).

    φ and ω are world-frame (``LOCAL_WORLD_ALIGNED``); since φᵀ J_log(φ)⁻¹ = φᵀ, the storage
    ½ K_o ‖φ‖² has time derivative K_o φᵀ ω exactly, and τ = J_ωᵀ μ is its exact gradient.
    While the grasp is welded, the hand's orientation is the object's times a constant.

    Parameters
    ----------
    side : int
        0 left, 1 right.
    Ko : float
        Rotational stiffness [N·m/rad], ≥ 0.
    Do : float
        Rotational damping [N·m·s/rad], ≥ 0.
    R_d : ndarray, shape (3, 3)
        Desired hand orientation, world frame.
    """

    side: int
    Ko: float
    Do: float
    R_d: Matrix
    kind: ClassVar[str] = "carry_hand_orientation"
    _data: Any = field(default=None, repr=False, init=False, compare=False)

    def __post_init__(self) -> None:
        """Name the term's side."""
        object.__setattr__(self, "part", ("left", "right")[self.side])

    def _frame(self, s: LoopState) -> tuple[Vector, Matrix]:
        """(φ (3,), J_ω (3, n_side)) of the hand at s.q."""
        system = s.system
        model = system.model
        data = self._data
        if data is None or getattr(self, "_model_id", None) != id(model):
            data = model.createData()
            object.__setattr__(self, "_data", data)
            object.__setattr__(self, "_model_id", id(model))
        f = system.ee_frame_ids[self.side]
        J = pin.computeFrameJacobian(model, data, s.q, f, pin.LOCAL_WORLD_ALIGNED)
        R = pin.updateFramePlacement(model, data, f).rotation
        phi = pin.log3(R @ self.R_d.T)
        return phi, J[3:, system.v_slices[self.side]]

    def conservative(self, s: LoopState) -> Vector:
        """J_ωᵀ (−K_o φ) on the hand's arm."""
        phi, Jw = self._frame(s)
        return stacked(s.system, self.side, -self.Ko * (Jw.T @ phi))

    def dissipative(self, s: LoopState) -> Vector:
        """J_ωᵀ (−D_o ω)."""
        _, Jw = self._frame(s)
        return stacked(s.system, self.side, -self.Do * (Jw.T @ (Jw @ s.v_of(self.side))))

    def storage(self, s: LoopState) -> float:
        """½ K_o ‖φ‖² [J]."""
        phi, _ = self._frame(s)
        return 0.5 * self.Ko * float(phi @ phi)

    def dissipation(self, s: LoopState) -> float:
        """D_o ‖ω‖² [W]."""
        _, Jw = self._frame(s)
        w = Jw @ s.v_of(self.side)
        return self.Do * float(w @ w)

    def storage_samples(self, samples: Samples) -> Vector:
        """½ K_o ‖φ‖² along the samples [J] (forward kinematics only)."""
        system = samples.system
        model, data = system.model, system.model.createData()
        f = system.ee_frame_ids[self.side]
        out = np.empty(len(samples.t))
        for j, q in enumerate(samples.q):
            pin.forwardKinematics(model, data, q)
            phi = pin.log3(pin.updateFramePlacement(model, data, f).rotation @ self.R_d.T)
            out[j] = 0.5 * self.Ko * float(phi @ phi)
        return out

    def primitives(self, system: DualArm) -> tuple[HandOrientationBlock]:
        """The engine's orientation spring-damper."""
        return (HandOrientationBlock(self.side, float(self.Ko), float(self.Do),
                                     np.asarray(self.R_d, dtype=float)),)

    def conditions(self, terms: Sequence[Term] = (), system: DualArm | None = None
                   ) -> tuple[Condition, ...]:
        """K_o ≥ 0, D_o ≥ 0."""
        ok = self.Ko >= 0 and self.Do >= 0
        return (Condition("K_o ≥ 0, D_o ≥ 0", ok, "" if ok else
                          f"K_o = {self.Ko}, D_o = {self.Do}", "use non-negative gains"),)

    @classmethod
    def example(cls, system: DualArm) -> HandOrientation:
        """The left hand held near its orientation at q = 0."""
        pin.forwardKinematics(system.model, system.data, np.zeros(system.nq))
        R0 = pin.updateFramePlacement(system.model, system.data,
                                      system.ee_frame_ids[0]).rotation
        return cls(0, 3.0, 0.5, R0 @ pin.utils.rotate("z", 0.3))


@dataclass(frozen=True)
class CarryGains:
    """The gains of the cooperative controller (units in each field).

    Attributes
    ----------
    Ka : float
        Absolute stiffness K_a = Ka I [N/m].
    Da : float
        Absolute damping D_a = Da I [N·s/m].
    Kr, Dr : float
        Relative stiffness [N/m] and damping [N·s/m].
    squeeze : float
        Commanded internal force s [N] (> 0 compresses the object).
    Kd : tuple of float
        Joint damping of each arm [N·m·s/rad].
    Ko, Do : float
        Hand orientation stiffness [N·m/rad] and damping [N·m·s/rad] (welded grasps only).
    """

    Ka: float
    Da: float
    Kr: float
    Dr: float
    squeeze: float
    Kd: tuple[float, ...]
    Ko: float = 0.0
    Do: float = 0.0

    def __post_init__(self) -> None:
        """Refuse gains of the wrong type (``Kd="x"``) or non-finite values.

        Raises
        ------
        WrongTypeError
            A scalar gain that is not a real number, or ``Kd`` that is not a sequence of
            real numbers (one per joint of an arm).
        DimensionError
            A gain that is not finite, or an empty or nested ``Kd``.
        """
        for name in ("Ka", "Da", "Kr", "Dr", "squeeze", "Ko", "Do"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise WrongTypeError(f"CarryGains.{name} must be a number; received "
                                     f"{repr(value)[:60]} ({type(value).__name__})")
            if not np.isfinite(value):
                raise DimensionError(f"CarryGains.{name} must be finite; received {value!r}")
        Kd = self.Kd
        if isinstance(Kd, (str, bytes)) or not isinstance(Kd, (Sequence, np.ndarray)) or any(
                isinstance(k, bool) or not isinstance(k, numbers.Real) for k in Kd):
            raise WrongTypeError(f"CarryGains.Kd must be a sequence of numbers (joint damping "
                                 f"of each arm's joints [N·m·s/rad], e.g. (0.5, 0.2)); received "
                                 f"{repr(Kd)[:60]} ({type(Kd).__name__})")
        if len(Kd) == 0 or not np.all(np.isfinite(np.asarray(Kd, dtype=float))):
            raise DimensionError(f"CarryGains.Kd must hold one finite damping per joint; "
                                 f"received {tuple(Kd)!r}")


def carry_loop(arms: DualArm, gains: CarryGains, x_d: Any, x_r_d: Any, mass: float,
               gravity: Any, R_d: tuple[Matrix, Matrix] | None = None,
               extra: Sequence[Term] = ()) -> ClosedLoop:
    """The cooperative controller as a closed loop of terms on the arms.

    τ = Σ_i (g_i(q) − K_d v_i) + absolute spring-damper + relative spring-damper + squeeze
    + object gravity compensation (+ both hands' orientation springs if ``R_d`` is given)
    + ``extra`` (e.g. a synchronisation coupling of SPEC §3.2).

    Parameters
    ----------
    arms : DualArm
    gains : CarryGains
    x_d : array_like, shape (k,)
        Target of the object's centre of mass, world frame [m].
    x_r_d : array_like, shape (k,)
        Held relative position x_R − x_L [m].
    mass : float
        The object's mass [kg].
    gravity : array_like, shape (3,)
        Gravity vector, world frame [m/s²].
    R_d : (ndarray (3, 3), ndarray (3, 3)), optional
        Desired hand orientations (left, right), world frame.
    """
    k = arms.task_dim
    Kd = np.diag(np.asarray(gains.Kd, dtype=float))
    g = np.asarray(gravity, dtype=float)[:k]
    terms: list[Term] = []
    if not arms.planar:
        terms += [GravityCompensation(0), GravityCompensation(1)]
    terms += [JointDamping.create(arms, i, Kd) for i in (0, 1)]
    terms += [AbsoluteSpringDamper.create(k, gains.Ka, gains.Da, x_d),
              RelativeSpringDamper.create(k, gains.Kr, gains.Dr, x_r_d),
              Squeeze(float(gains.squeeze)), ObjectGravityCompensation(float(mass), g)]
    if R_d is not None:
        terms += [HandOrientation(i, gains.Ko, gains.Do, np.asarray(R_d[i], dtype=float))
                  for i in (0, 1)]
    return ClosedLoop(arms, [*terms, *extra])
