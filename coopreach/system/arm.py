"""One arm's view at (q, v): end point, Jacobian and the terms of M(q) a + C(q, v) v + g(q) = τ.

An :class:`Arm` owns its Pinocchio model and its own ``pin.Data`` (never shared). All
positions are in the world frame and the Jacobian uses world-aligned axes
(``pin.LOCAL_WORLD_ALIGNED``) at the end-point frame's origin.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from .._checks import Matrix, Vector, check_vector
from ..exceptions import ModelError, UnreachableTargetError
from ..model.robot_model import RobotModel, frame_id, load_robot_model

PLANAR_TOLERANCE = 1e-12
"""Tolerance on a joint axis's deviation from world z when deciding that an arm is planar."""


def is_planar(model: pin.Model) -> bool:
    """True if every joint is a revolute joint whose axis is the world z axis at every q.

    That holds when each joint is a z-revolute and every joint placement (and so the base)
    rotates only about z: then the arm moves in planes z = const and g(q) = 0.
    """
    for j in range(1, model.njoints):
        if model.joints[j].shortname() != "JointModelRZ":
            return False
        R = model.jointPlacements[j].rotation
        if abs(R[2, 2] - 1.0) > PLANAR_TOLERANCE:
            return False
    return True


class Arm:
    """A serial arm with an end-point frame, seen at a state (q, v).

    Parameters
    ----------
    robot : RobotModel
        The loaded model (see :func:`coopreach.model.load_robot_model`).
    ee_frame : str
        Name of the end-point frame.
    name : str, optional
        Label used in messages (``"left"``, ``"right"``); defaults to the model name.
    task_dim : int, optional
        k, the number of task coordinates: 2 (x, y) for planar arms, 3 in space. ``None``
        picks 2 when :func:`is_planar` holds, else 3.

    Raises
    ------
    ModelError
        If ``task_dim`` is not 2, 3 or ``None``.
    FrameNotFoundError
        If ``ee_frame`` is not a frame of the model.

    Notes
    -----
    Positions are in the world frame [m]; ``J`` has world-aligned axes
    (``LOCAL_WORLD_ALIGNED``) and shape (k, nv) [m/rad].
    """

    def __init__(self, robot: RobotModel, ee_frame: str, name: str | None = None,
                 task_dim: int | None = None) -> None:
        self.robot = robot
        self.model: pin.Model = robot.model
        self.data: pin.Data = self.model.createData()
        self.ee_frame = ee_frame
        self.ee_frame_id = frame_id(self.model, ee_frame)
        self.name = name or robot.name
        self.planar = is_planar(self.model)
        numeric = isinstance(task_dim, (int, float, np.integer)) and not isinstance(task_dim, bool)
        if task_dim is not None and not (numeric and task_dim in (2, 3)):
            raise ModelError(
                f"task_dim for arm {self.name!r} is {task_dim!r}; expected 2 (x, y: planar "
                "arms), 3 (x, y, z) or None (chosen from the geometry)")
        self.task_dim = int(task_dim) if task_dim is not None else (2 if self.planar else 3)
        self.nq = int(self.model.nq)
        self.nv = int(self.model.nv)
        self._reach_kept: tuple[Any, Vector, float] | None = None

    def __repr__(self) -> str:
        return (f"Arm({self.name!r}, model={self.model.name!r}, nq={self.nq}, "
                f"ee_frame={self.ee_frame!r}, k={self.task_dim})")

    # ---- checks ------------------------------------------------------------------------
    def check_q(self, q: Any) -> Vector:
        """``q`` as a finite vector of shape (nq,), or a :class:`DimensionError`."""
        return check_vector(q, self.nq, f"q for arm {self.name!r}", f"nq of {self.model.name!r}")

    def check_v(self, v: Any, what: str = "v") -> Vector:
        """``v`` (or ``a``, ``tau``) as a finite vector of shape (nv,)."""
        return check_vector(v, self.nv, f"{what} for arm {self.name!r}",
                            f"nv of {self.model.name!r}")

    # ---- kinematics --------------------------------------------------------------------
    def placement(self, q: Any) -> pin.SE3:
        """Placement of the end-point frame in the world frame (``transform_ee_to_world``)."""
        q = self.check_q(q)
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.ee_frame_id).copy()

    def end_point(self, q: Any) -> Vector:
        """End-point position x(q), shape (k,), world frame [m]."""
        return self.placement(q).translation[: self.task_dim].copy()

    def joint_positions(self, q: Any) -> Matrix:
        """Origins of every joint and the end point, world frame [m], shape (nj + 1, 3).

        For stick figures: row 0 is the first joint (the shoulder), the last row the end point.
        """
        q = self.check_q(q)
        pin.forwardKinematics(self.model, self.data, q)
        pts = [self.data.oMi[j].translation.copy() for j in range(1, self.model.njoints)]
        pts.append(pin.updateFramePlacement(self.model, self.data,
                                            self.ee_frame_id).translation.copy())
        return np.array(pts)

    def jacobian(self, q: Any) -> Matrix:
        """Translational Jacobian of the end point, shape (k, nv), world-aligned axes [m/rad]."""
        q = self.check_q(q)
        J = pin.computeFrameJacobian(self.model, self.data, q, self.ee_frame_id,
                                     pin.LOCAL_WORLD_ALIGNED)
        return J[: self.task_dim].copy()

    # ---- dynamics ----------------------------------------------------------------------
    def mass_matrix(self, q: Any) -> Matrix:
        """Joint-space inertia M(q), shape (nv, nv) [kg·m²] (CRBA, symmetrised)."""
        M = pin.crba(self.model, self.data, self.check_q(q))
        return np.triu(M) + np.triu(M, 1).T

    def nonlinear_effects(self, q: Any, v: Any) -> Vector:
        """h(q, v) = C(q, v) v + g(q), shape (nv,) [N·m]."""
        return pin.nonLinearEffects(self.model, self.data, self.check_q(q), self.check_v(v)).copy()

    def gravity(self, q: Any) -> Vector:
        """Gravity torque g(q), shape (nv,) [N·m]."""
        return pin.computeGeneralizedGravity(self.model, self.data, self.check_q(q)).copy()

    def coriolis_matrix(self, q: Any, v: Any) -> Matrix:
        """Coriolis matrix C(q, v), shape (nv, nv), with Ṁ − 2C skew-symmetric [kg·m²/s]."""
        return pin.computeCoriolisMatrix(self.model, self.data, self.check_q(q),
                                         self.check_v(v)).copy()

    def forward_dynamics(self, q: Any, v: Any, tau: Any) -> Vector:
        """Joint accelerations a = M⁻¹(τ − h), shape (nv,) [rad/s²] (ABA)."""
        return pin.aba(self.model, self.data, self.check_q(q), self.check_v(v),
                       self.check_v(tau, "tau")).copy()

    def inverse_dynamics(self, q: Any, v: Any, a: Any) -> Vector:
        """Joint torques τ = M a + h, shape (nv,) [N·m] (RNEA)."""
        return pin.rnea(self.model, self.data, self.check_q(q), self.check_v(v),
                        self.check_v(a, "a")).copy()

    def kinetic_energy(self, q: Any, v: Any) -> float:
        """½ vᵀ M(q) v [J]."""
        return float(pin.computeKineticEnergy(self.model, self.data, self.check_q(q),
                                              self.check_v(v)))

    def integrate(self, q: Any, dq: Any) -> Vector:
        """Q ⊕ dq on the configuration manifold (``pin.integrate``)."""
        return pin.integrate(self.model, self.check_q(q), self.check_v(dq, "dq"))

    def random_configuration(self, rng: np.random.Generator) -> Vector:
        """A configuration drawn uniformly within the joint limits (clipped to ±π) [rad]."""
        lo = np.maximum(self.model.lowerPositionLimit, -np.pi)
        hi = np.minimum(self.model.upperPositionLimit, np.pi)
        return rng.uniform(lo, hi)

    def reach_bound(self) -> tuple[Vector, float]:
        """:func:`reach_bound` of this arm, computed once and kept (a copy is returned).

        Kept with the end frame and task dimension it was computed for, so a changed
        ``ee_frame_id`` or ``task_dim`` computes it again.
        """
        key = (self.ee_frame_id, self.task_dim)
        if self._reach_kept is None or self._reach_kept[0] != key:
            origin, reach = _reach_bound(self)
            self._reach_kept = (key, origin.copy(), reach)
        return self._reach_kept[1].copy(), self._reach_kept[2]

    def scaled(self, factor: float) -> Arm:
        """A copy of this arm with every link's mass and inertia multiplied by ``factor``."""
        from dataclasses import replace

        from ..model.robot_model import scaled_inertias

        robot = replace(self.robot, model=scaled_inertias(self.model, factor))
        return Arm(robot, self.ee_frame, name=self.name, task_dim=self.task_dim)

    def with_armature(self, armature: Any) -> Arm:
        """A copy of this arm whose motors add armature I_a (nv,) [kg·m²] to M's diagonal.

        The rotor inertia reflected through the gear, ½ I_a,j v_j² of kinetic energy per joint:
        Pinocchio's CRBA and ABA read ``model.armature``.
        """
        from dataclasses import replace

        model = self.model.copy()
        model.armature = check_vector(armature, self.nv, f"armature of {self.name!r} [kg·m²]")
        robot = replace(self.robot, model=model)
        return Arm(robot, self.ee_frame, name=self.name, task_dim=self.task_dim)

    @property
    def effort_limit(self) -> Vector:
        """Joint effort limits from the URDF, shape (nv,) [N·m]."""
        return np.array(self.model.effortLimit, dtype=float)

    @property
    def urdf_damping(self) -> Vector:
        """Viscous joint friction b from the URDF ``<dynamics damping>``, shape (nv,) [N·m·s/rad].

        0 where the URDF gives none; Pinocchio's dynamics ignore it (see
        :mod:`coopreach.terms.friction`).
        """
        return np.array(self.model.damping, dtype=float)

    @property
    def urdf_friction(self) -> Vector:
        """Coulomb joint friction f from the URDF ``<dynamics friction>``, shape (nv,) [N·m]."""
        return np.array(self.model.friction, dtype=float)


def load_arm(
    source: str | os.PathLike[str],
    ee_frame: str,
    *,
    name: str | None = None,
    base_placement: Any = None,
    active_joints: Sequence[str] | None = None,
    locked_joints: Mapping[str, float] | None = None,
    task_dim: int | None = None,
    with_visuals: bool = False,
) -> Arm:
    """Load one arm: a URDF path, a built-in planar arm or an example-robot-data name.

    Parameters
    ----------
    source : str or path
        See :func:`coopreach.model.load_robot_model`.
    ee_frame : str
        End-point frame name (e.g. ``"end_point"`` for the built-in arms, ``"panda_hand"``).
    name : str, optional
        Label of the arm in messages.
    base_placement : pin.SE3 or ndarray (4, 4) or (3,), optional
        Placement of the arm's root in the world frame [m].
    active_joints, locked_joints :
        Reduce the model to a subset of joints (see :func:`load_robot_model`).
    task_dim : int, optional
        2 or 3; ``None`` chooses from the geometry.
    with_visuals : bool
        Also load the visual geometry (viewer).

    Examples
    --------
    >>> arm = load_arm("planar_2link_a", "end_point")
    >>> arm.end_point([0.0, 0.0])
    array([0.4, 0. ])
    """
    robot = load_robot_model(source, base_placement=base_placement, active_joints=active_joints,
                             locked_joints=locked_joints, with_visuals=with_visuals)
    return Arm(robot, ee_frame, name=name, task_dim=task_dim)


def reach_bound(arm: Any) -> tuple[Vector, float]:
    """Origin of the first joint (world, first k axes) and an upper bound of the reach [m].

    The bound sums the distances between successive joint origins and the end-point offset
    along the chain from the first joint to the end-point frame. An :class:`Arm` keeps it
    (like its ``planar`` and ``task_dim``, it is read from the model once): every closed loop
    of a sweep checks its targets against it.
    """
    if isinstance(arm, Arm):
        return arm.reach_bound()
    return _reach_bound(arm)


def _reach_bound(arm: Any) -> tuple[Vector, float]:
    """:func:`reach_bound`, computed from the model."""
    model = arm.model
    frame = model.frames[arm.ee_frame_id]
    chain = []
    j = frame.parentJoint
    while j > 0:
        chain.append(j)
        j = model.parents[j]
    chain.reverse()
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    origin = data.oMi[chain[0]].translation[: arm.task_dim].copy() if chain else \
        np.zeros(arm.task_dim)
    reach = sum(float(np.linalg.norm(model.jointPlacements[c].translation)) for c in chain[1:])
    reach += float(np.linalg.norm(frame.placement.translation))
    return origin, reach


def check_reachable(arm: Any, x_d: Vector) -> None:
    """Raise :class:`UnreachableTargetError` if ‖x_d − first joint‖ exceeds the reach bound."""
    origin, reach = reach_bound(arm)
    d = np.asarray(x_d, dtype=float) - origin
    size = float(np.max(np.abs(d), initial=0.0))  # scaled: ‖d‖² of a 1e308 m target overflows
    dist = size * float(np.linalg.norm(d / size)) if size > 0 else 0.0
    if dist > reach * (1 + 1e-9):
        shown = [float(f"{x:.4g}") for x in np.asarray(x_d, dtype=float)]  # np.round(1e308)=inf
        raise UnreachableTargetError(
            f"target x_d = {shown} m is {dist:.4f} m from the first joint "
            f"of arm {arm.name!r} at {np.round(origin, 4).tolist()} m, but the arm reaches at "
            f"most {reach:.4f} m; move the target closer"
        )
