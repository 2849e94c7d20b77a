r"""Two arms holding one object: the closed kinematic chain and its forward dynamics.

The object is one more body of the Pinocchio model, appended after both arms:

- **planar** (arms turning about one axis, the object a bar): a ``JointModelPlanar`` placed in
  the arms' plane (x, y, θ: nq = 4, nv = 3). It keeps the bar in the plane by construction,
  with no spurious spin about the bar's axis that a free-flyer would leave unconstrained.
  Each hand is **pinned** to an end of the bar: a ``CONTACT_3D`` constraint (the hand point
  and the bar point coincide; the bar turns freely about the pin).
- **spatial** (7-DOF arms, the object a box): a ``JointModelFreeFlyer`` (nq = 7, nv = 6).
  Each hand is **welded** to a face of the box: a ``CONTACT_6D`` constraint.

q and v are stacked (arms, object); the object's coordinates are not Euclidean (nq ≠ nv), so
q moves with ``pin.integrate``. The forward dynamics is Pinocchio's constraint dynamics

.. math::

    M(q) a + h(q, v) = \tau + J_c^T \lambda, \qquad
    J_c a + \dot J_c v = -K_d\, J_c v - K_p\, c(q)

(``initConstraintDynamics`` / ``constraintDynamics``): J_c = J_hand − J_object at the grasp
points, λ the force (wrench for a weld) of the object **on each hand** in the constraint's
frame, and the Baumgarte correction (gains K_p [1/s²], K_d [1/s]) pulls the drift c(q) back.
With c = 0 and J_c v = 0 the constraint forces do no work: λᵀ J_c v = 0.

Pinocchio's constraint dynamics exists from pin 3.4 with RigidConstraintModel; its Python API
changed in pin 4 (``initConstraintDynamics`` takes the constraint datas, the Baumgarte gains
are set with ``setBaumgarteCorrectorParameters``). :func:`constraint_api` detects which one
the installed Pinocchio has; nothing else assumes a version.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from .._checks import Vector, check_vector
from ..exceptions import GraspError, ModelError
from ..system.dual_arm import DualArm
from .object import CarriedObject

GRASP_TOLERANCE = 1e-6
"""Largest mismatch [m] (or [rad] for a weld's direction) between the hands and the object's
grasp points accepted at the start: the drift bound of the runs. A larger one is an
inconsistent grasp, not drift, and is refused (:class:`GraspError`)."""
PLANE_TOLERANCE = 1e-9
"""Largest distance [m] of a hand from the object's plane accepted at the start."""
PROXIMAL_ACCURACY = 1e-12
"""Absolute accuracy of Pinocchio's proximal solver for λ (in acceleration units, m/s²)."""
PROXIMAL_MU = 1e-8
"""Proximal regularisation μ: it makes the planar pins' identically zero out-of-plane rows
solvable (their λ is ~0); each proximal iteration shrinks the error by μ / (σ + μ), σ ~ 1
the Delassus eigenvalues [1/kg], so two or three iterations reach the accuracy."""
PROXIMAL_MAX_ITER = 20
"""Iteration cap of the proximal solver (it needs 2-4)."""
MIN_PIN_VERSION = (3, 4)
"""The first Pinocchio with RigidConstraintModel constraint dynamics in Python."""


@dataclass(frozen=True)
class BaumgarteGains:
    r"""Baumgarte stabilisation of the constraints: c̈ = −K_d ċ − K_p c.

    Attributes
    ----------
    Kp : float
        Position gain [1/s²].
    Kd : float
        Velocity gain [1/s].

    Notes
    -----
    :meth:`critical` (K_p = ω², K_d = 2ω) returns a critically damped corrector of natural
    frequency ω; ω = 20 rad/s corrects in ~0.1 s and stays well resolved by a 1 ms step
    (ω dt = 0.02).
    """

    Kp: float = 400.0
    Kd: float = 40.0

    @classmethod
    def critical(cls, omega: float) -> BaumgarteGains:
        """K_p = ω², K_d = 2ω for ω [rad/s]."""
        return cls(omega * omega, 2.0 * omega)


@dataclass(frozen=True)
class ConstraintApi:
    """What the installed Pinocchio provides for constraint dynamics."""

    version: tuple[int, ...]
    init_takes_datas: bool
    baumgarte_setter: bool


def constraint_api() -> ConstraintApi:
    """Detect the installed Pinocchio's constraint-dynamics API.

    Raises
    ------
    ModelError
        Pinocchio older than 3.4 (no ``RigidConstraintModel`` constraint dynamics).
    """
    version = tuple(int(p) for p in pin.__version__.split(".")[:3] if p.isdigit())
    needed = ("RigidConstraintModel", "initConstraintDynamics", "constraintDynamics",
              "ProximalSettings")
    missing = [n for n in needed if not hasattr(pin, n)]
    if version[:2] < MIN_PIN_VERSION or missing:
        raise ModelError(
            f"closed-chain dynamics needs Pinocchio >= 3.4 with {list(needed)}; installed "
            f"pin {pin.__version__} lacks {missing or 'a recent enough version'}; "
            "upgrade with `pip install -U pin`")
    doc = pin.initConstraintDynamics.__doc__ or ""
    init_takes_datas = "contact_datas" in doc or doc.count("StdVec_") >= 2
    setter = hasattr(pin.RigidConstraintModel, "setBaumgarteCorrectorParameters")
    return ConstraintApi(version, init_takes_datas, setter)


def _set_gains(cm: Any, gains: BaumgarteGains, api: ConstraintApi) -> None:
    if api.baumgarte_setter:
        cm.setBaumgarteCorrectorParameters(pin.BaumgarteCorrectorParameters(gains.Kp, gains.Kd))
    else:  # pin 3.x: corrector.Kp / Kd are vectors of the constraint's size
        cm.corrector.Kp[:] = gains.Kp
        cm.corrector.Kd[:] = gains.Kd


def _gains_of(cm: Any) -> tuple[float, float]:
    bp = getattr(cm, "m_baumgarte_parameters", None) or getattr(cm, "corrector", None)
    return float(np.min(bp.Kp)), float(np.min(bp.Kd))


@dataclass(eq=False)
class ChainRun:
    """The mutable state of one run of a :class:`ClosedChain` (the chain is its model).

    Made by :meth:`ClosedChain.start_run` for each run (:func:`coopreach.sim.simulate_carry`
    does) and passed to :meth:`ClosedChain.acceleration` (``run=``), as
    :class:`~coopreach.closed_loop.RunState` is for a :class:`~coopreach.ClosedLoop`.

    Attributes
    ----------
    n_evaluations : int
        Constraint-dynamics evaluations of this run.
    """

    n_evaluations: int = 0


class ClosedChain:
    """Two arms and the object they hold, as one Pinocchio model closed by two constraints.

    Build one with :meth:`grasp`, which places the object where the hands are.

    Attributes
    ----------
    arms : DualArm
        The two arms on their own (the controller's view: q_arms, v_arms).
    object : CarriedObject
    planar : bool
        True for a bar pinned in the arms' plane, False for a box welded in space.
    model : pinocchio.Model
        Arms then object; ``data`` is its own ``pin.Data``.
    gains : BaumgarteGains
    nq, nv : int
        Of the whole chain; the arms' are ``arms.nq``, ``arms.nv`` (first in q and v).
    """

    def __init__(self, arms: DualArm, obj: CarriedObject, grasp_rotations: tuple[Any, Any],
                 plane: pin.SE3 | None = None, gains: BaumgarteGains | None = None) -> None:
        self.api = constraint_api()
        self.arms, self.object = arms, obj
        self.planar = plane is not None
        self.plane = plane.copy() if plane is not None else None
        self.gains = gains or BaumgarteGains()
        if not (np.isfinite(self.gains.Kp) and np.isfinite(self.gains.Kd)
                and self.gains.Kp >= 0 and self.gains.Kd >= 0):
            raise ModelError(f"Baumgarte gains must be finite and >= 0; received {self.gains}")
        model = pin.Model(arms.model)
        model.name = f"{arms.model.name}+{obj.name}"
        if self.planar:
            joint, placement = pin.JointModelPlanar(), self.plane
        else:
            joint, placement = pin.JointModelFreeFlyer(), pin.SE3.Identity()
        self.object_joint = model.addJoint(0, joint, placement, f"object/{obj.name}")
        model.appendBodyToJoint(self.object_joint,
                                pin.Inertia(obj.mass, np.zeros(3), obj.inertia),
                                pin.SE3.Identity())
        model.addFrame(pin.Frame(f"object/{obj.name}", self.object_joint, pin.SE3.Identity(),
                                 pin.FrameType.BODY))
        self.grasp_placements = tuple(
            pin.SE3(np.asarray(R, dtype=float), g)
            for R, g in zip(grasp_rotations, (obj.grasp_left, obj.grasp_right), strict=True))
        for side, M in zip(("left", "right"), self.grasp_placements, strict=True):
            model.addFrame(pin.Frame(f"object/grasp_{side}", self.object_joint, M,
                                     pin.FrameType.OP_FRAME))
        self.model = model
        self.data = model.createData()
        self.nq, self.nv = int(model.nq), int(model.nv)
        self.nq_arms, self.nv_arms = arms.nq, arms.nv
        if int(model.idx_qs[self.object_joint]) != arms.nq:
            raise ModelError("the object's coordinates must follow the arms' in q")
        kind = pin.ContactType.CONTACT_3D if self.planar else pin.ContactType.CONTACT_6D
        ref = pin.LOCAL_WORLD_ALIGNED if self.planar else pin.LOCAL
        self.constraint_dim = 3 if self.planar else 6
        self.constraint_models = pin.StdVec_RigidConstraintModel()
        for side, ee, M in zip(("left", "right"), arms.ee_frame_ids, self.grasp_placements,
                               strict=True):
            frame = model.frames[ee]
            cm = pin.RigidConstraintModel(kind, model, frame.parentJoint, frame.placement,
                                          self.object_joint, M, ref)
            cm.name = f"grasp_{side}"
            _set_gains(cm, self.gains, self.api)
            self.constraint_models.append(cm)
        self.constraint_datas = pin.StdVec_RigidConstraintData()
        for cm in self.constraint_models:
            self.constraint_datas.append(cm.createData())
        if self.api.init_takes_datas:
            pin.initConstraintDynamics(model, self.data, self.constraint_models,
                                       self.constraint_datas)
        else:
            pin.initConstraintDynamics(model, self.data, self.constraint_models)
        self.prox = pin.ProximalSettings(PROXIMAL_ACCURACY, PROXIMAL_MU, PROXIMAL_MAX_ITER)
        self.gravity = np.array(model.gravity.linear)
        self.lam = np.zeros(2 * self.constraint_dim)
        self._scratch = ChainRun()  # the count of evaluations made outside a run

    def __repr__(self) -> str:
        return (f"ClosedChain({self.model.name!r}, {'pinned bar' if self.planar else 'welded box'}"
                f", nq={self.nq}, nv={self.nv}, Baumgarte Kp={self.gains.Kp:g}, "
                f"Kd={self.gains.Kd:g})")

    def start_run(self) -> ChainRun:
        """A fresh :class:`ChainRun` for one run (no evaluations yet)."""
        return ChainRun()

    @property
    def n_evaluations(self) -> int:
        """Evaluations made without ``run=`` (deprecated: a run counts its own).

        A run's count is ``CarryTrajectory.info["n_evaluations"]`` (or its
        :attr:`ChainRun.n_evaluations`); the chain no longer counts the runs it serves.
        """
        warnings.warn("ClosedChain.n_evaluations counts only the evaluations made outside a "
                      "run (a run's own count is CarryTrajectory.info['n_evaluations'] or "
                      "ChainRun.n_evaluations)", DeprecationWarning, stacklevel=2)
        return self._scratch.n_evaluations

    @n_evaluations.setter
    def n_evaluations(self, value: int) -> None:
        warnings.warn("ClosedChain.n_evaluations is deprecated (a run counts its own "
                      "evaluations: ChainRun.n_evaluations)", DeprecationWarning, stacklevel=2)
        self._scratch.n_evaluations = int(value)

    @property
    def baumgarte_gains_set(self) -> tuple[tuple[float, float], ...]:
        """(K_p, K_d) as Pinocchio holds them, per constraint (to check they were applied)."""
        return tuple(_gains_of(cm) for cm in self.constraint_models)

    # ---- construction -------------------------------------------------------------------
    @classmethod
    def grasp(cls, arms: DualArm, obj: CarriedObject, q_arms: Any, *,
              plane: pin.SE3 | None = None, object_rotation: Any = None,
              gains: BaumgarteGains | None = None) -> tuple[ClosedChain, Vector]:
        """Close the hands on the object at the arms' configuration ``q_arms``.

        The object is placed where the hands are: its centre at their midpoint; a planar bar
        turned to the line between the hands; a box at ``object_rotation`` (world, default
        identity) with each weld keeping the hand's orientation at this instant (the grasp
        freezes it, as a closing gripper does).

        Returns
        -------
        chain : ClosedChain
        q0 : ndarray, shape (nq,)
            The chain's configuration: ``q_arms`` then the object's coordinates.

        Raises
        ------
        GraspError
            The hands are not where the grasp points are: their distance differs from the
            object's grasp distance, (planar) a hand is off the plane, or (box) the hands do
            not lie along the object's grasp axis, by more than :data:`GRASP_TOLERANCE`.
        """
        q_arms = arms.check_q(q_arms)
        pin.forwardKinematics(arms.model, arms.data, q_arms)
        hands = [pin.updateFramePlacement(arms.model, arms.data, f).copy()
                 for f in arms.ee_frame_ids]
        p_l, p_r = hands[0].translation, hands[1].translation
        d_hands = float(np.linalg.norm(p_r - p_l))
        if abs(d_hands - obj.grasp_distance) > GRASP_TOLERANCE:
            raise GraspError(
                f"the hands are {d_hands:.6f} m apart at the start, but the grasp points of "
                f"{obj.name!r} are {obj.grasp_distance:.6f} m apart: the constraint cannot be "
                f"met (mismatch {abs(d_hands - obj.grasp_distance):.2e} m > "
                f"{GRASP_TOLERANCE:g} m); start the arms with the hands "
                f"{obj.grasp_distance:.6f} m apart or size the object to {d_hands:.6f} m")
        centre = 0.5 * (p_l + p_r)
        if plane is not None:
            local = [plane.actInv(p) for p in (p_l, p_r)]
            off = max(abs(float(p[2])) for p in local)
            if off > PLANE_TOLERANCE:
                raise GraspError(f"a hand is {off:.2e} m off the object's plane; planar arms "
                                 "and the bar must share the plane")
            d = local[1] - local[0]
            dg = obj.grasp_right - obj.grasp_left
            theta = float(np.arctan2(d[1], d[0]) - np.arctan2(dg[1], dg[0]))
            c = plane.actInv(centre)
            q_obj = np.array([c[0], c[1], np.cos(theta), np.sin(theta)])
            rotations = (np.eye(3), np.eye(3))
        else:
            R_o = np.eye(3) if object_rotation is None else np.asarray(object_rotation, float)
            if R_o.shape != (3, 3) or not np.allclose(R_o.T @ R_o, np.eye(3), atol=1e-9):
                raise GraspError(f"object_rotation must be a 3x3 rotation matrix; received "
                                 f"{np.round(R_o, 6).tolist()}")
            axis_err = float(np.linalg.norm((p_r - p_l)
                                            - R_o @ (obj.grasp_right - obj.grasp_left)))
            if axis_err > GRASP_TOLERANCE:
                raise GraspError(
                    f"the hands at {np.round(p_l, 4).tolist()} and {np.round(p_r, 4).tolist()} "
                    f"m do not lie along the grasp axis of {obj.name!r} at its start "
                    f"orientation (mismatch {axis_err:.2e} m); pass object_rotation= or "
                    "move the hands")
            rotations = tuple(R_o.T @ h.rotation for h in hands)  # type: ignore[assignment]
            q_obj = pin.SE3ToXYZQUAT(pin.SE3(R_o, centre))
        chain = cls(arms, obj, rotations, plane, gains)  # type: ignore[arg-type]
        return chain, np.concatenate([q_arms, q_obj])

    # ---- state --------------------------------------------------------------------------
    def split(self, x: Vector, kind: str = "q") -> tuple[Vector, Vector]:
        """(arms part, object part) of a chain vector; ``kind`` is ``"q"`` or ``"v"``."""
        n = self.nq_arms if kind == "q" else self.nv_arms
        return x[..., :n], x[..., n:]

    def check_q(self, q: Any) -> Vector:
        """``q`` checked against the chain's nq."""
        return check_vector(q, self.nq, "chain q", f"nq of {self.model.name!r} (arms + object)")

    def check_v(self, v: Any) -> Vector:
        """``v`` checked against the chain's nv."""
        return check_vector(v, self.nv, "chain v", f"nv of {self.model.name!r} (arms + object)")

    def integrate(self, q: Vector, dq: Vector) -> Vector:
        """q ⊕ dq on the chain's configuration manifold."""
        return pin.integrate(self.model, q, dq)

    # ---- dynamics -----------------------------------------------------------------------
    def acceleration(self, q: Vector, v: Vector, tau_arms: Vector, run: ChainRun | None = None
                     ) -> Vector:
        """a (nv,) of the closed chain under arm torques ``tau_arms`` (nv_arms,) [N·m].

        The constraint forces λ are left in :attr:`lam` (2 × constraint_dim,): the force
        (planar: N, world axes) or wrench (weld: N and N·m, hand frame) of the object on the
        left hand, then on the right hand. Counted in ``run.n_evaluations`` (the chain's own
        count of evaluations outside a run when ``None``).
        """
        (self._scratch if run is None else run).n_evaluations += 1
        tau = np.zeros(self.nv)
        tau[: self.nv_arms] = tau_arms
        a = pin.constraintDynamics(self.model, self.data, q, v, tau, self.constraint_models,
                                   self.constraint_datas, self.prox)
        self.lam = np.array(self.data.lambda_c)
        return np.array(a)

    def constraint_jacobian(self) -> Any:
        """J_c (2 constraint_dim, nv) at the last :meth:`acceleration` call."""
        return pin.getConstraintsJacobian(self.model, self.data, self.constraint_models,
                                          self.constraint_datas)

    def constraint_power(self, v: Vector) -> float:
        """λᵀ J_c v [W] at the last :meth:`acceleration` call: the constraint forces' power."""
        return float(self.lam @ (self.constraint_jacobian() @ v))

    def drift(self, q: Vector) -> tuple[float, float]:
        """Constraint violation at q: the largest distance and rotation error.

        Returns (largest hand-to-grasp-point distance [m], largest weld rotation error
        [rad], 0 for pins).
        """
        pin.forwardKinematics(self.model, self.data, q)
        pos, rot = 0.0, 0.0
        for cm in self.constraint_models:
            M1 = self.data.oMi[cm.joint1_id] * cm.joint1_placement
            M2 = self.data.oMi[cm.joint2_id] * cm.joint2_placement
            pos = max(pos, float(np.linalg.norm(M1.translation - M2.translation)))
            if not self.planar:
                rot = max(rot, float(np.linalg.norm(pin.log3(M1.rotation.T @ M2.rotation))))
        return pos, rot

    def mechanical_energy(self, q: Vector, v: Vector) -> float:
        """Kinetic plus gravity potential energy of arms and object [J] (zero at the origin)."""
        return float(pin.computeKineticEnergy(self.model, self.data, q, v)
                     + pin.computePotentialEnergy(self.model, self.data, q))

    def object_kinetic_energy(self, q: Vector, v: Vector) -> float:
        """½ vᵀ M v of the object alone [J]."""
        pin.forwardKinematics(self.model, self.data, q, v)
        j = self.object_joint
        vel = self.data.v[j]
        return 0.5 * float(vel.vector @ (self.model.inertias[j].matrix() @ vel.vector))

    def object_placement(self, q: Vector) -> pin.SE3:
        """Placement of the object's frame (its centre of mass) in the world."""
        pin.forwardKinematics(self.model, self.data, q)
        return self.data.oMi[self.object_joint].copy()

    def hand_forces_world(self, q: Vector) -> tuple[Vector, Vector]:
        """(left, right) wrench of each hand **on the object**, world axes, at the hand point.

        Rows: force [N] (3), then moment [N·m] (3, zero for pins). It is −λ, rotated to world
        axes for the welds (λ is in the hand frame there).
        """
        out = []
        pin.forwardKinematics(self.model, self.data, q)
        d = self.constraint_dim
        for i, cm in enumerate(self.constraint_models):
            lam = -self.lam[i * d:(i + 1) * d]
            if self.planar:
                out.append(np.concatenate([lam, np.zeros(3)]))
            else:
                R = (self.data.oMi[cm.joint1_id] * cm.joint1_placement).rotation
                out.append(np.concatenate([R @ lam[:3], R @ lam[3:]]))
        return out[0], out[1]
