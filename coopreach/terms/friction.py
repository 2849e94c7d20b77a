r"""Joint friction of the plant (SPEC §6.2): viscous b_j v_j and smoothed Coulomb f_j tanh(v_j/ε).

These are **plant terms** (``plant = True``): forces of the arm's own joints, not of the
controller. They act continuously on the plant, a sampled controller never computes them,
and their dissipation enters the power balance like a controller damper's:

.. math::

    \tau_j = -b_j v_j - f_j \tanh(v_j / \varepsilon), \qquad
    \text{dissipation} = \sum_j b_j v_j^2 + f_j v_j \tanh(v_j/\varepsilon) \ge 0

(v tanh(v/ε) ≥ 0 for every v). The coefficients come from the URDF's
``<dynamics damping="b" friction="f"/>`` (Pinocchio reads them into ``model.damping`` and
``model.friction``; its ABA ignores them, hence these terms) or are given by the user; see
:func:`plant_friction_terms`.

Viscous friction is linear in v and compiles (a :class:`~.primitives.LinearJointBlock` with
B = D = diag(b)); Coulomb friction compiles as a :class:`~.primitives.JointTanhBlock`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._checks import Vector
from ..exceptions import DimensionError, GainError, OptionError
from .arm_term import ArmTerm, resolve_side
from .base import SIDES, LoopState, stacked
from .primitives import JointTanhBlock, LinearJointBlock, arm_block
from .registry import register_term

if TYPE_CHECKING:
    from ..system.dual_arm import DualArm

COULOMB_SMOOTHING = 1e-2
r"""ε [rad/s] of f tanh(v/ε). At 5 ε = 0.05 rad/s (3°/s) the friction is within 0.02 % of
f sign(v), well below the speeds of a reaching motion, while the slope at v = 0, f/ε, stays
a damping an explicit step can follow: RK4 at step h is stable for h f/(ε I) ≲ 2.8, i.e.
h ≲ 2.8 ε I / f = 28 µs for f = 1 N·m on a light link (I = 1e-3 kg·m²). A smaller ε is a
closer sign function and a stiffer equation."""


def _nonnegative(value: Any, n: int, name: str, side: int) -> Vector:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise DimensionError(f"{name} of the {SIDES[side]} arm has shape {arr.shape}, expected "
                             f"({n},) = its n joints; give {n} finite numbers")
    if np.any(arr < 0):
        raise GainError(f"{name} of the {SIDES[side]} arm must be >= 0 (a friction removes "
                        f"energy); received {arr.tolist()}; use non-negative coefficients")
    return arr


@register_term
@dataclass(frozen=True, eq=False)
class JointViscousFriction(ArmTerm):
    """τ_side = −diag(b) v_side; dissipation Σ b_j v_j² [W]. A plant term.

    Parameters
    ----------
    side : int
        0 left, 1 right.
    b : ndarray, shape (n,)
        Viscous friction of each joint [N·m·s/rad], >= 0.
    """

    side: int
    b: Vector
    kind: ClassVar[str] = "joint_viscous_friction"
    plant: ClassVar[bool] = True

    @classmethod
    def create(cls, system: DualArm, side: Any, b: Any) -> JointViscousFriction:
        """Check that b has one entry >= 0 per joint of arm ``side``."""
        side = resolve_side(side)
        n = (system.left, system.right)[side].nv
        return cls(side, _nonnegative(b, n, "viscous joint friction b [N·m·s/rad]", side))

    def dissipative(self, s: LoopState) -> Vector:
        """−b ⊙ v_side."""
        return stacked(s.system, self.side, -self.b * s.v_of(self.side))

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """τ_side −= b ⊙ v_side."""
        sl = s.system.v_slices[self.side]
        tau[sl] -= self.b * s.v[sl]

    def dissipation(self, s: LoopState) -> float:
        """Σ b_j v_j² [W]."""
        v = s.v[s.system.v_slices[self.side]]
        return float(self.b @ (v * v))

    def primitives(self, system: DualArm) -> tuple[LinearJointBlock]:
        """B = D = diag(b) on the arm's block."""
        nv, sl = system.nv, system.v_slices[self.side]
        B = arm_block(nv, sl, np.diag(self.b))
        return (LinearJointBlock(np.zeros((nv, nv)), B, np.zeros(nv), B),)

    @classmethod
    def example(cls, system: DualArm) -> JointViscousFriction:
        """Unequal friction on the right arm's joints."""
        return cls.create(system, 1, np.linspace(0.3, 0.05, system.right.nv))


@register_term
@dataclass(frozen=True, eq=False)
class JointCoulombFriction(ArmTerm):
    r"""τ_side = −f ⊙ tanh(v_side/ε); dissipation Σ f_j v_j tanh(v_j/ε) [W]. A plant term.

    Parameters
    ----------
    side : int
        0 left, 1 right.
    f : ndarray, shape (n,)
        Coulomb friction torque of each joint [N·m], >= 0.
    eps : float
        Smoothing velocity ε [rad/s], > 0 (:data:`COULOMB_SMOOTHING` says why 1e-2).
    """

    side: int
    f: Vector
    eps: float = COULOMB_SMOOTHING
    kind: ClassVar[str] = "joint_coulomb_friction"
    plant: ClassVar[bool] = True

    @classmethod
    def create(cls, system: DualArm, side: Any, f: Any, eps: float = COULOMB_SMOOTHING
               ) -> JointCoulombFriction:
        """Check f (one entry >= 0 per joint) and ε > 0."""
        side = resolve_side(side)
        n = (system.left, system.right)[side].nv
        if not (np.isfinite(eps) and eps > 0):
            raise OptionError(f"the Coulomb smoothing ε must be > 0 [rad/s]; received {eps!r}; "
                              f"use e.g. {COULOMB_SMOOTHING}")
        return cls(side, _nonnegative(f, n, "Coulomb joint friction f [N·m]", side), float(eps))

    def dissipative(self, s: LoopState) -> Vector:
        """−f ⊙ tanh(v_side/ε)."""
        return stacked(s.system, self.side, -self.f * np.tanh(s.v_of(self.side) / self.eps))

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """τ_side −= f ⊙ tanh(v_side/ε)."""
        sl = s.system.v_slices[self.side]
        tau[sl] -= self.f * np.tanh(s.v[sl] / self.eps)

    def dissipation(self, s: LoopState) -> float:
        """Σ f_j v_j tanh(v_j/ε) [W], >= 0."""
        v = s.v[s.system.v_slices[self.side]]
        return float(self.f @ (v * np.tanh(v / self.eps)))

    def primitives(self, system: DualArm) -> tuple[JointTanhBlock]:
        """f on the arm's joints (0 elsewhere), ε on every joint."""
        f = np.zeros(system.nv)
        f[system.v_slices[self.side]] = self.f
        return (JointTanhBlock(f, np.full(system.nv, self.eps)),)

    @classmethod
    def example(cls, system: DualArm) -> JointCoulombFriction:
        """Friction on the left arm, smoothed over 0.2 rad/s (a non-stiff contract run)."""
        return cls.create(system, 0, np.linspace(0.2, 0.02, system.left.nv), eps=0.2)

    def describe(self) -> str:
        """``joint_coulomb_friction(side)``."""
        return f"{self.kind}({SIDES[self.side]})"


FRICTION_FORMS = ("None", '"urdf"', "a number (every joint)",
                  "a list of n numbers (each joint, both arms)",
                  "a list of 2n numbers (left joints, then right)")
"""What ``joint_damping`` and ``joint_friction`` accept."""


def friction_coefficients(system: DualArm, value: Any, which: str) -> tuple[Vector, Vector] | None:
    """Per-arm coefficients (left (n_L,), right (n_R,)) of ``value``, or ``None``.

    Parameters
    ----------
    value : None, "urdf", float or sequence of float
        ``None``: no friction. ``"urdf"``: the arms' URDF ``<dynamics>`` (0 where absent).
        A number: every joint. n numbers: each joint of both arms. 2n numbers: the left
        arm's joints, then the right's.
    which : str
        ``"damping"`` (viscous b [N·m·s/rad]) or ``"friction"`` (Coulomb f [N·m]); another
        name (e.g. ``"armature"``) takes the same per-joint forms without ``"urdf"``.

    Raises
    ------
    DimensionError
        A list of another length than n or 2n: more (or fewer) joints than the arms have.
    GainError
        A negative coefficient.
    OptionError
        A string other than ``"urdf"``.
    """
    if value is None:
        return None
    arms = (system.left, system.right)
    name = f"joint_{which}" if which in ("damping", "friction") else which
    if isinstance(value, str):
        if value != "urdf" or name == which:
            raise OptionError(f"{name} {value!r} is unknown; give one of "
                              f"{', '.join(FRICTION_FORMS)}")
        return tuple(np.array(a.urdf_damping if which == "damping" else a.urdf_friction)
                     for a in arms)  # type: ignore[return-value]
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    n_l, n_r = arms[0].nv, arms[1].nv
    if arr.size == 1:
        out = (np.full(n_l, arr[0]), np.full(n_r, arr[0]))
    elif arr.shape == (n_l,) and n_l == n_r:
        out = (arr.copy(), arr.copy())
    elif arr.shape == (n_l + n_r,):
        out = (arr[:n_l].copy(), arr[n_l:].copy())
    else:
        raise DimensionError(
            f"{name} has {arr.size} entries, but the arms have {n_l} joints each "
            f"({n_l + n_r} in all); give one number, {n_l} numbers (each joint, both arms) or "
            f"{n_l + n_r} (left then right)")
    for i, c in enumerate(out):
        _nonnegative(c, len(c), name, i)
    return out


def plant_friction_terms(system: DualArm, damping: Any = None, friction: Any = None,
                         eps: float = COULOMB_SMOOTHING) -> list[ArmTerm]:
    """The plant's joint-friction terms for both arms (none where every coefficient is 0).

    Parameters
    ----------
    damping, friction :
        Viscous b [N·m·s/rad] and Coulomb f [N·m]; see :func:`friction_coefficients`.
    eps : float
        ε [rad/s] of the Coulomb smoothing.
    """
    terms: list[ArmTerm] = []
    for cls, value, which in ((JointViscousFriction, damping, "damping"),
                              (JointCoulombFriction, friction, "friction")):
        coeffs = friction_coefficients(system, value, which)
        if coeffs is None:
            continue
        for side, c in enumerate(coeffs):
            if np.any(c > 0):
                terms.append(cls.create(system, side, c) if cls is JointViscousFriction
                             else cls.create(system, side, c, eps))
    return terms
