"""Two arms in one world: one Pinocchio model for both, the stacked state and its split/join.

The stacked configuration ``q`` (nq_L + nq_R,) and velocity ``v`` follow the combined model's
joint order; :meth:`DualArm.split` and :meth:`DualArm.join` convert to and from the
per-arm vectors. One ``aba`` call on the combined model serves both arms, and the same model
serves the viewer.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from .._checks import Vector, check_vector
from ..exceptions import DimensionError, ModelError, WrongTypeError
from ..model.robot_model import RobotModel, frame_id, joint_id, prefixed, scaled_inertias
from .arm import Arm

LEFT_PREFIX = "left/"
RIGHT_PREFIX = "right/"


@dataclass(frozen=True)
class MirrorPlane:
    """The plane (a line for planar arms) about which the left arm mirrors the right arm.

    Attributes
    ----------
    point : ndarray, shape (3,)
        A point of the plane, world frame [m].
    normal : ndarray, shape (3,)
        Unit normal of the plane, world frame.
    """

    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    normal: tuple[float, float, float] = (0.0, 1.0, 0.0)

    def reflect(self, x: Vector) -> Vector:
        """Mirror image of the point ``x`` (shape (k,), k = 2 or 3) about the plane [m]."""
        k = x.shape[-1]
        p = np.asarray(self.point[:k])
        n = np.asarray(self.normal[:k], dtype=float)
        n = n / np.linalg.norm(n)
        return x - 2.0 * np.dot(x - p, n)[..., None] * n if x.ndim > 1 else \
            x - 2.0 * float(np.dot(x - p, n)) * n


class DualArm:
    """Two arms, left and right, placed in one world frame.

    Build one with :meth:`from_arms` (two separate arms, e.g. two copies of one URDF) or
    :meth:`from_robot` (both arms of a bimanual robot's reduced model).

    Attributes
    ----------
    model : pinocchio.Model
        The combined model (both arms); ``data`` is its own ``pin.Data``.
    left, right : Arm
        Each arm on its own (its own model and data), for single-arm quantities.
    q_slices, v_slices : tuple of slice
        Where each arm's coordinates sit in the stacked ``q`` and ``v``.
    ee_frame_ids : tuple of int
        End-point frame indices (left, right) in the combined model.
    task_dim : int
        k, common to both arms.
    mirror_plane : MirrorPlane
        The plane the mirror couplings refer to (world frame).
    """

    def __init__(self, model: pin.Model, left: Arm, right: Arm, left_joints: Sequence[str],
                 right_joints: Sequence[str], left_ee: str, right_ee: str,
                 mirror_plane: MirrorPlane | None = None, visual_model: Any = None,
                 package_dirs: Sequence[str] = ()) -> None:
        if left.task_dim != right.task_dim:
            raise ModelError(
                f"left arm has k = {left.task_dim} task coordinates and right arm "
                f"k = {right.task_dim}; both arms must have the same task dimension"
            )
        self.model = model
        self.data = model.createData()
        self.joint_names = (tuple(left_joints), tuple(right_joints))
        self.left, self.right = left, right
        self.task_dim = left.task_dim
        self.q_slices = (self._slice(left_joints, "q"), self._slice(right_joints, "q"))
        self.v_slices = (self._slice(left_joints, "v"), self._slice(right_joints, "v"))
        for side, arm, sl in (("left", left, self.v_slices[0]), ("right", right, self.v_slices[1])):
            if sl.stop - sl.start != arm.nv:
                raise ModelError(f"the {side} joints of the combined model do not match the "
                                 f"{side} arm's nv = {arm.nv}")
        if model.nv != left.nv + right.nv:
            raise ModelError(
                f"the combined model has nv = {model.nv} but the arms have {left.nv} + "
                f"{right.nv}; lock every joint that belongs to neither arm"
            )
        self.ee_frame_ids = (frame_id(model, left_ee), frame_id(model, right_ee))
        self.ee_frames = (left_ee, right_ee)
        self.mirror_plane = mirror_plane or MirrorPlane()
        self.visual_model = visual_model
        self.package_dirs = list(package_dirs)
        self.nq = int(model.nq)
        self.nv = int(model.nv)
        self.planar = left.planar and right.planar
        ids = [[joint_id(model, j) for j in js] for js in self.joint_names]
        # each arm's root joint: its subtree holds exactly that arm's moving bodies
        self._arm_roots = tuple(next(j for j in arm if model.parents[j] not in arm)
                                for arm in ids)

    def _slice(self, joints: Sequence[str], kind: str) -> slice:
        idx = []
        for j in joints:
            jid = joint_id(self.model, j)
            start = self.model.idx_qs[jid] if kind == "q" else self.model.idx_vs[jid]
            count = self.model.nqs[jid] if kind == "q" else self.model.nvs[jid]
            idx.extend(range(start, start + count))
        idx.sort()
        if not idx or idx != list(range(idx[0], idx[-1] + 1)):
            raise ModelError(f"joints {list(joints)} are not contiguous in the combined model")
        return slice(idx[0], idx[-1] + 1)

    def __repr__(self) -> str:
        return f"DualArm(left={self.left!r}, right={self.right!r})"

    # ---- construction ------------------------------------------------------------------
    @classmethod
    def from_arms(cls, left: Arm, right: Arm, mirror_plane: MirrorPlane | None = None) -> DualArm:
        """Combine two separately loaded arms (each already placed in the world).

        Joint and frame names get the prefixes ``left/`` and ``right/``, so two copies of the
        same URDF work.

        Raises
        ------
        WrongTypeError
            ``left`` or ``right`` is not an :class:`~coopreach.arm.Arm`.
        """
        for side, arm in (("left", left), ("right", right)):
            if not isinstance(arm, Arm):
                raise WrongTypeError(
                    f"DualArm.from_arms needs two Arm objects (coopreach.load_arm(...)); the "
                    f"{side} arm is {repr(arm)[:60]} ({type(arm).__name__})")
        ml, mr = prefixed(left.model, LEFT_PREFIX), prefixed(right.model, RIGHT_PREFIX)
        vl, vr = left.robot.visual_model, right.robot.visual_model
        if vl is not None and vr is not None:
            gl, gr = _prefixed_geoms(vl, LEFT_PREFIX), _prefixed_geoms(vr, RIGHT_PREFIX)
            model, visual = pin.appendModel(ml, mr, gl, gr, 0, pin.SE3.Identity())
        else:
            model, visual = pin.appendModel(ml, mr, 0, pin.SE3.Identity()), None
        model.name = f"{left.model.name}+{right.model.name}"
        lj = [LEFT_PREFIX + n for n in list(left.model.names)[1:]]
        rj = [RIGHT_PREFIX + n for n in list(right.model.names)[1:]]
        dirs = list(dict.fromkeys(left.robot.package_dirs + right.robot.package_dirs))
        return cls(model, left, right, lj, rj, LEFT_PREFIX + left.ee_frame,
                   RIGHT_PREFIX + right.ee_frame, mirror_plane, visual, dirs)

    @classmethod
    def from_robot(cls, robot: RobotModel, left_joints: Sequence[str],
                   right_joints: Sequence[str], left_ee: str, right_ee: str,
                   mirror_plane: MirrorPlane | None = None, task_dim: int | None = None
                   ) -> DualArm:
        """Both arms of one bimanual robot whose reduced model keeps exactly these joints.

        Each single :class:`Arm` is the same model with the other arm locked at its
        reference posture, so it sees the same base placement as in the robot.
        """
        q_ref = robot.q_reference
        arms = []
        for side, mine in (("left", left_joints), ("right", right_joints)):
            lock = [joint_id(robot.model, j) for j in list(robot.model.names)[1:]
                    if j not in mine]
            single = pin.buildReducedModel(robot.model, lock, q_ref) if lock else robot.model
            single.name = f"{robot.name}_{side}"
            sub = RobotModel(model=single, name=single.name, urdf_path=robot.urdf_path,
                             package_dirs=robot.package_dirs,
                             q_reference=np.array([q_ref[robot.model.idx_qs[joint_id(
                                 robot.model, j)]] for j in mine]))
            arms.append(Arm(sub, left_ee if side == "left" else right_ee, name=side,
                            task_dim=task_dim))
        return cls(robot.model, arms[0], arms[1], left_joints, right_joints, left_ee, right_ee,
                   mirror_plane, robot.visual_model, robot.package_dirs)

    def scaled(self, left: float = 1.0, right: float = 1.0) -> DualArm:
        """A copy with every link of each arm's mass and inertia multiplied by a factor.

        Seed 001's mismatched arms ("M_L, I_L = 5 M_L, 5 I_L"): centres of mass stay put.
        """
        model = self.model
        for names, factor in zip(self.joint_names, (left, right), strict=True):
            model = scaled_inertias(model, factor, [joint_id(model, j) for j in names])
        return DualArm(model, self.left.scaled(left), self.right.scaled(right),
                       self.joint_names[0], self.joint_names[1], self.ee_frames[0],
                       self.ee_frames[1], self.mirror_plane, self.visual_model,
                       self.package_dirs)

    def with_armature(self, left: Any, right: Any) -> DualArm:
        """A copy whose joints carry motor armature I_a [kg·m²] (left (n_L,), right (n_R,)).

        Armature adds I_a,j to M_jj (Pinocchio's CRBA and ABA read ``model.armature``), so
        the plant, its kinetic storage ½ vᵀ M v and the compiled engine all see it.

        Raises
        ------
        DimensionError
            A vector not of the arm's n joints, or an entry that is negative or not finite.
        """
        model = self.model.copy()
        arm_values = []
        for side, arm, value in (("left", self.left, left), ("right", self.right, right)):
            a = check_vector(value, arm.nv, f"armature of the {side} arm [kg·m²]")
            if not np.all(np.isfinite(a)) or np.any(a < 0):
                raise DimensionError(f"armature of the {side} arm must be finite and >= 0 "
                                     f"[kg·m²]; received {a.tolist()}")
            model.armature[self.v_slices[0 if side == "left" else 1]] = a
            arm_values.append(a)
        return DualArm(model, self.left.with_armature(arm_values[0]),
                       self.right.with_armature(arm_values[1]), self.joint_names[0],
                       self.joint_names[1], self.ee_frames[0], self.ee_frames[1],
                       self.mirror_plane, self.visual_model, self.package_dirs)

    # ---- stacked state -----------------------------------------------------------------
    def split(self, x: Any, kind: str = "v") -> tuple[Vector, Vector]:
        """Split a stacked vector into (left, right); ``kind`` is ``"q"`` or ``"v"``."""
        sl = self._slices(kind)
        x = np.asarray(x)
        size = self.nq if kind == "q" else self.nv
        if x.ndim == 0 or x.shape[-1] != size:
            raise DimensionError(
                f"stacked {kind} has shape {x.shape}, expected (..., {size}) = n{kind}_left + "
                f"n{kind}_right of {self.model.name!r}"
            )
        return x[..., sl[0]], x[..., sl[1]]

    def _slices(self, kind: str) -> tuple[slice, slice]:
        if kind not in ("q", "v"):
            raise DimensionError(f"kind must be 'q' or 'v'; received {kind!r}")
        return self.q_slices if kind == "q" else self.v_slices

    def join(self, left: Any, right: Any, kind: str = "v") -> Vector:
        """Stack (left, right) into the combined model's order; ``kind`` is ``"q"`` or ``"v"``."""
        arms = (self.left, self.right)
        slices = self._slices(kind)
        out = np.empty(self.nq if kind == "q" else self.nv)
        for side, arm, sl, part in zip(("left", "right"), arms, slices, (left, right),
                                       strict=True):
            n = arm.nq if kind == "q" else arm.nv
            out[sl] = check_vector(part, n, f"{kind} for arm {side!r}", f"n{kind} of {arm.name!r}")
        return out

    def check_q(self, q: Any) -> Vector:
        """Stacked ``q`` checked against the combined model's nq."""
        return check_vector(q, self.nq, "stacked q", f"nq_left + nq_right of {self.model.name!r}")

    def check_v(self, v: Any, what: str = "stacked v") -> Vector:
        """Stacked ``v`` (or ``tau``) checked against the combined model's nv."""
        return check_vector(v, self.nv, what, f"nv_left + nv_right of {self.model.name!r}")

    # ---- quantities of the combined model ----------------------------------------------
    def end_points(self, q: Any) -> tuple[Vector, Vector]:
        """End points (x_left, x_right), each shape (k,), world frame [m]."""
        q = self.check_q(q)
        pin.forwardKinematics(self.model, self.data, q)
        k = self.task_dim
        return tuple(  # type: ignore[return-value]
            pin.updateFramePlacement(self.model, self.data, f).translation[:k].copy()
            for f in self.ee_frame_ids
        )

    def jacobians(self, q: Any) -> tuple[Any, Any]:
        """Translational Jacobians (J_left (k, nv_L), J_right (k, nv_R)), world-aligned."""
        q = self.check_q(q)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        out = []
        for f, sl in zip(self.ee_frame_ids, self.v_slices, strict=True):
            J = pin.getFrameJacobian(self.model, self.data, f, pin.LOCAL_WORLD_ALIGNED)
            out.append(J[: self.task_dim, sl].copy())
        return out[0], out[1]

    def mass_matrix(self, q: Any) -> Any:
        """M(q) of both arms, shape (nv, nv) [kg·m²]; block-diagonal when the arms are apart."""
        M = pin.crba(self.model, self.data, self.check_q(q))
        return np.triu(M) + np.triu(M, 1).T

    def nonlinear_effects(self, q: Any, v: Any) -> Vector:
        """h = C v + g of both arms, shape (nv,) [N·m]."""
        return pin.nonLinearEffects(self.model, self.data, self.check_q(q), self.check_v(v)).copy()

    def gravity(self, q: Any) -> Vector:
        """g(q) of both arms, shape (nv,) [N·m]."""
        return pin.computeGeneralizedGravity(self.model, self.data, self.check_q(q)).copy()

    def gravity_potentials(self, q: Any) -> tuple[float, float]:
        r"""Gravity potentials (P_left, P_right) [J], world frame, zero at the world origin.

        .. math:: P_i(q) = -\sum_{b \in i} m_b \, g \cdot c_b(q)

        summed over the bodies moved by arm i's joints (c_b the centre of mass in world), so
        ∂P_i/∂q = g_i(q): the subtree mass and centre of mass of the arm's root joint
        (``pin.centerOfMass``). Planar arms move perpendicular to gravity: P is constant and
        returned as 0. Bodies that no arm joint moves have constant potential and are left out.
        """
        if self.planar:
            return 0.0, 0.0
        q = self.check_q(q)
        # subtree masses and centres of mass; com[r] is in joint r's frame (oMi[r] to world)
        pin.centerOfMass(self.model, self.data, q, True)
        grav = np.asarray(self.model.gravity.linear)
        data = self.data
        return tuple(-data.mass[r] * float(grav @ data.oMi[r].act(data.com[r]))  # type: ignore
                     for r in self._arm_roots)

    def forward_dynamics(self, q: Any, v: Any, tau: Any) -> Vector:
        """a = M⁻¹(τ − h) of both arms (one ABA call), shape (nv,) [rad/s²]."""
        return pin.aba(self.model, self.data, self.check_q(q), self.check_v(v),
                       self.check_v(tau, "stacked tau")).copy()

    def integrate(self, q: Vector, dq: Vector) -> Vector:
        """q ⊕ dq on the combined configuration manifold (``pin.integrate``)."""
        return pin.integrate(self.model, self.check_q(q), self.check_v(dq, "stacked dq"))

    @property
    def euclidean(self) -> bool:
        """True if every joint has nq = nv and integrates by addition (revolute, prismatic)."""
        return self.nq == self.nv and all(
            self.model.joints[j].shortname().startswith(("JointModelR", "JointModelP"))
            and "Unbounded" not in self.model.joints[j].shortname()
            for j in range(1, self.model.njoints)
        )


def _prefixed_geoms(geoms: Any, prefix: str) -> Any:
    out = pin.GeometryModel(geoms)
    for g in out.geometryObjects:
        g.name = prefix + g.name
    return out
