r"""Arimoto's reaching law on what a camera sees (SPEC §6.3): τ_i = −J_iᵀ Ĵ_sᵀ K_s (s − s_d).

Cheah, Hirano, Kawamura and Arimoto (2003): the end point's features s (pixels, and depth
for an RGB-D camera; :mod:`coopreach.camera.rig`) are driven to the target's s_d, both
measured by the same cameras, through the Jacobian Ĵ_s that the controller estimates from
its calibration. No inverse kinematics and no exact calibration: the law converges under
conditions on the calibration error.

**Storage and supply.** With exact calibration Ĵ_s = J_s = ∂s/∂x and the task force
J_sᵀ K_s (s − s_d) is the gradient of ½ ‖s(x) − s_d‖²_K. With errors it is not: near the
target it is A Δx (Δx = x − x_d) with A = Ĵ_sᵀ K_s J_s at the target, symmetric only when
the calibration is exact. The term's storage keeps the exact part and the symmetric part of
the error,

.. math::

    V = \tfrac12 \|s(x) - s_d\|^2_{K_s} + \tfrac12 \Delta x^T (A_s - B) \Delta x, \qquad
    A_s = \tfrac12 (A + A^T), \quad B = J_s^T K_s J_s \text{ at the target}

(Hessian A_s at the target; V = ½ ‖s − s_d‖²_K when exact; V = ½ Δxᵀ A_s Δx for the planar
camera, whose projection is linear). The conservative torque is −J_iᵀ ∇V, and the rest of
the torque (the skew part A − A_s, and what the projection's curvature adds) is **supply**:
power w·τ_rest that no theorem balances, reported by the loop as ``supply_work_J`` with
V + ∫ dissipation − V(0) = ∫ supply. The conditions: A_s positive definite (a gain
condition: for the planar camera with rotation error Δφ, A_s = ŝ s k cos Δφ I, so
``|Δφ|`` < 90°), and enough damping to dominate the supply (recorded as a hypothesis when the
skew part is not zero; :mod:`coopreach.studies.camera` computes the exact local bound).

The target x_d enters only the storage, which is the analysis's: the torque reads the
measured s and s_d alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from .._checks import Matrix, Vector, check_positive_definite
from ..exceptions import DimensionError
from .arm_term import ArmTerm, resolve_side
from .base import SIDES, Condition, LoopState, Samples, stacked
from .primitives import ImageSpringBlock
from .registry import register_term

SKEW_TOL = 1e-9
"""Relative size of A's skew part below which it counts as symmetric (round-off of the
interaction matrix, ~1e-15, with margin)."""

if TYPE_CHECKING:
    from ..camera.rig import CameraRig
    from ..system.dual_arm import DualArm


@register_term
@dataclass(frozen=True, eq=False)
class ImageSpaceSpring(ArmTerm):
    """τ_side = −J_sideᵀ Ĵ_sᵀ K_s (s − s_d); storage V [J] (module docstring), the rest supply.

    Parameters
    ----------
    side : int
        0 left, 1 right.
    rig : CameraRig
        The cameras (true and believed).
    Ks : ndarray, shape (m, m)
        Feature stiffness [N·m/px² on pixel rows, N/m on a depth row], SPD.
    s_d : ndarray, shape (m,)
        The target's features, as the cameras measured it.
    x_d : ndarray, shape (k,)
        The target, world frame [m]: for the storage only (the torque never reads it).
    A : ndarray, shape (k, k)
        Ĵ_sᵀ K_s J_s at the target [N/m] (:meth:`create` computes it).
    C : ndarray, shape (k, k)
        A_s − B, the storage's correction [N/m] (:meth:`create` computes it).
    """

    side: int
    rig: CameraRig
    Ks: Matrix
    s_d: Vector
    x_d: Vector
    A: Matrix = field(repr=False)
    C: Matrix = field(repr=False)
    kind: ClassVar[str] = "image_spring"
    needs: ClassVar[frozenset[str]] = frozenset({"x", "J"})

    @classmethod
    def create(cls, system: DualArm, side: Any, rig: CameraRig, Ks: Any, x_d: Any,
               s_d: Any = None) -> ImageSpaceSpring:
        """Check shapes; s_d defaults to the rig's exact measurement of x_d.

        Raises
        ------
        DimensionError
            K_s not (m, m), x_d not (k,), or a rig for another task dimension than the arms'.
        GainError
            K_s not symmetric positive definite.
        CameraError
            The target is not visible.
        """
        side = resolve_side(side)
        if rig.k != system.task_dim:
            raise DimensionError(f"a {rig.kind!r} camera rig measures {rig.k}-D points, but "
                                 f"the arms' end points are {system.task_dim}-D; use "
                                 f"{'top' if system.task_dim == 2 else 'fixed or stereo'}")
        Ks = np.asarray(Ks, dtype=float)
        Ks = np.diag(np.broadcast_to(Ks, (rig.m,))) if Ks.ndim <= 1 else Ks
        if Ks.shape != (rig.m, rig.m):
            raise DimensionError(f"the feature stiffness K_s must be ({rig.m}, {rig.m}) for a "
                                 f"{rig.kind!r} rig; received shape {Ks.shape}")
        check_positive_definite(Ks, "K_s (feature stiffness)")
        x_d = np.asarray(x_d, dtype=float)
        if x_d.shape != (rig.k,):
            raise DimensionError(f"x_d must have {rig.k} entries; received {x_d.shape}")
        rig.check_visible(x_d, "target", 0.0)
        s_d = rig.features(x_d) if s_d is None else np.asarray(s_d, dtype=float)
        J_s = rig.jacobian(x_d)
        A = rig.estimated_jacobian(rig.features(x_d)).T @ Ks @ J_s
        return cls(side, rig, Ks, s_d, x_d, A, 0.5 * (A + A.T) - J_s.T @ Ks @ J_s)

    @property
    def A_s(self) -> Matrix:
        """½ (A + Aᵀ) (k, k) [N/m]: the stiffness of the storage."""
        return 0.5 * (self.A + self.A.T)

    def measured(self, s: LoopState) -> Vector | None:
        """s (m,): the camera's measurement as the controller holds it.

        The ideal camera's projection of x when the loop has no camera pipeline, or
        ``None`` before a sampled controller's first frame arrives.
        """
        if s.features is not None:
            return s.features[self.side]
        return self.rig.features(s.x[self.side])

    def force(self, s: LoopState) -> Vector:
        """Ĵ_sᵀ K_s (s − s_d) (k,) [N]: the task force the law applies (with a minus)."""
        meas = self.measured(s)
        if meas is None:
            return np.zeros(self.rig.k)
        return self.rig.estimated_jacobian(meas).T @ (self.Ks @ (meas - self.s_d))

    def torque(self, s: LoopState) -> Vector:
        """−Jᵀ Ĵ_sᵀ K_s (s − s_d)."""
        return stacked(s.system, self.side, -(s.J[self.side].T @ self.force(s)))

    def add_torque(self, s: LoopState, tau: Vector) -> None:
        """τ_side −= Jᵀ Ĵ_sᵀ K_s (s − s_d)."""
        tau[s.system.v_slices[self.side]] -= s.J[self.side].T @ self.force(s)

    def gradient(self, x: Vector) -> Vector:
        """∇V at the end point x (k,) [N]: J_s(x)ᵀ K_s (s(x) − s_d) + (A_s − B) Δx."""
        return (self.rig.jacobian(x).T @ (self.Ks @ (self.rig.features(x) - self.s_d))
                + self.C @ (x - self.x_d))

    def conservative(self, s: LoopState) -> Vector:
        """−Jᵀ ∇V: minus the storage's gradient."""
        return stacked(s.system, self.side, -(s.J[self.side].T @ self.gradient(s.x[self.side])))

    def dissipative(self, s: LoopState) -> Vector:
        """The rest, τ − conservative: its power is the supply (it dissipates nothing)."""
        return self.torque(s) - self.conservative(s)

    def supply(self, s: LoopState) -> float:
        """w · (τ − conservative) [W]: the skew part's and the nonlinearity's power."""
        return float(s.v @ self.dissipative(s))

    def supply_samples(self, samples: Samples) -> Vector:
        """:meth:`supply` at every sample [W]."""
        return np.array([self.supply(samples.state(j)) for j in range(len(samples.t))])

    def potential(self, x: Vector) -> float:
        """V at the end point x (k,) [J] (true cameras: the analysis's storage)."""
        e, dx = self.rig.features(x) - self.s_d, x - self.x_d
        return 0.5 * float(e @ self.Ks @ e + dx @ self.C @ dx)

    def storage(self, s: LoopState) -> float:
        """V [J] (module docstring)."""
        return self.potential(s.x[self.side])

    def storage_samples(self, samples: Samples) -> Vector:
        """V at every sample [J]."""
        return np.array([self.potential(x) for x in samples.x[self.side]])

    def conditions(self, terms: Any = (), system: Any = None) -> tuple[Condition, ...]:
        """A_s ≻ 0 (gain), and damping that dominates the skew part (hypothesis)."""
        eig = np.linalg.eigvalsh(self.A_s)
        skew = float(np.abs(self.A - self.A.T).max()) / 2
        side = SIDES[self.side]
        pd = Condition(
            f"Ĵ_sᵀ K_s J_s at the target has a positive definite symmetric part ({side})",
            bool(eig[0] > 0),
            f"the {side} arm's calibrated stiffness Ĵ_sᵀ K_s J_s at the target has "
            f"symmetric-part eigenvalues {np.round(eig, 6).tolist()} N/m, not all > 0: the "
            "calibration error turns the spring away from the target",
            "calibrate the camera better (for the planar camera, a rotation error below 90°)")
        damp = Condition(
            f"the joint damping dominates the skew stiffness {skew:.4g} N/m ({side})",
            skew <= SKEW_TOL * max(1.0, float(np.abs(self.A).max())),
            f"the {side} arm's calibrated stiffness has a skew part "
            f"{skew:.4g} N/m: its supply must be dominated by damping (local bound: "
            "coopreach.studies.camera)", gain=False)
        return (pd, damp)

    def primitives(self, system: DualArm) -> tuple[ImageSpringBlock]:
        """The engine's image spring (coopreach/_native/camera.cpp)."""
        return (ImageSpringBlock(self.side, self.rig, self.Ks, self.s_d),)

    def describe(self) -> str:
        """``image_spring(side, rig)``."""
        return f"{self.kind}({SIDES[self.side]}, {self.rig.kind})"

    @classmethod
    def example(cls, system: DualArm) -> ImageSpaceSpring:
        """A miscalibrated camera (20° rotation, +10 % focal length) over the left arm."""
        from ..camera import fixed_camera, top_camera
        from ..camera.rig import CameraRig

        x0 = system.end_points(np.zeros(system.nq))[0]
        x_d = 0.9 * x0
        if system.task_dim == 2:
            rig = CameraRig.create("top", [top_camera(x_d, 1.5)])
            scale = rig.cameras[0].scale / 1.5
            Ks = np.full(2, 40.0 / scale**2)
        else:
            cam = fixed_camera(x_d + np.array([1.5, 0.3, 0.8]), x_d)
            rig = CameraRig.create("fixed", [cam])
            scale = cam.scale / cam.depth(x_d)
            Ks = np.array([40.0 / scale**2, 40.0 / scale**2, 40.0])
        return cls.create(system, 0, rig.with_errors(20.0, 0.1, 5.0), Ks, x_d)
