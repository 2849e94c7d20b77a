r"""MuJoCo as a second plant: the robot's own URDF in an engine nobody on this project wrote.

:func:`mujoco_model` compiles, with MuJoCo's URDF importer, the same URDF file that
:func:`coopreach.robots.build_dual_arm` loads into Pinocchio, changed only as Pinocchio's
reduced model changes it:

- every locked joint becomes a fixed joint at its locked value (a revolute joint locked at θ
  about its axis a: origin ∘ Rot(a, θ); a prismatic one at d: origin ∘ Trans(d a)), which
  is what ``pin.buildReducedModel`` does;
- every ``<visual>`` and ``<collision>`` element is dropped (contacts are off, MuJoCo cannot
  read Collada meshes), and the compiler takes the inertias from the ``<inertial>`` tags
  only (``inertiafromgeom="false"``, ``balanceinertia="false"``) and keeps fixed links as
  bodies (``fusestatic="false"``), so the hands are bodies to read the end points from;
- two separate arms (the Panda pair) are two prefixed copies (``left/``, ``right/``) fixed
  to one root link at the record's base poses.

:class:`MujocoPlant` holds the compiled model with the coopreach plant's settings: RK4,
Pinocchio's gravity, contacts, limits, equality constraints and friction loss off, armature
from Pinocchio's model (Talos' rotors), and joint damping ``dof_damping`` from the loop's
:class:`~coopreach.terms.JointViscousFriction` terms (0 without them; the URDF's own
``<dynamics damping>`` that MuJoCo imports is overwritten). A plant term MuJoCo cannot
represent natively (the smoothed Coulomb friction f tanh(v/ε)) is refused.
Its :class:`JointMap` pairs coopreach's stacked q, v (Pinocchio order) with MuJoCo's
``qpos``, ``qvel`` by joint name.

:func:`simulate_mujoco` is :func:`coopreach.sampled.simulate_sampled` with MuJoCo as the
plant: at each t_k = k T_s it reads MuJoCo's state, calls ``controller.step(t, q, v)``, holds
the torque in ``qfrc_applied`` and takes T_s/h MuJoCo RK4 steps of h. Both plants then take
classical RK4 steps of the same ODE with the same held torque, so their runs differ by
round-off in the two engines' dynamics (ABA against CRB and LDLᵀ), amplified along the
run, while each differs from the exact solution by O(h⁴) (tests/test_mujoco_plant.py
measures both).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.integrate import simpson

from .._checks import Vector, check_positive_float
from ..budget import RunBudget
from ..closed_loop import ClosedLoop
from ..exceptions import GainError, ModelError, OptionalDependencyError, OptionError
from ..model.robot_model import RobotModel, load_robot_model
from ..model.urdf_guard import check_urdf
from ..robots.catalogue import BimanualRobot, get_robot
from ..sampled.controller import Encoders, SampledController
from ..system.dual_arm import LEFT_PREFIX, RIGHT_PREFIX, DualArm
from ..terms import JointViscousFriction
from ..trajectory import Trajectory
from .common import finite, output_times, run_metadata
from .pipeline import Outcome, RunPlan, run, sign_map_of, trajectory_of
from .sampled import audit, check_rate, controller_of, inner_steps, sampled_cost

MUJOCO_INSTALL = 'pip install "coopreach[mujoco]"'
ROOT_LINK = "coopreach_world"
"""The root link two separate arms are fixed to (the world frame)."""
COMPILER = dict(angle="radian", discardvisual="true", fusestatic="false",
                inertiafromgeom="false", balanceinertia="false")
"""MuJoCo compiler settings put into the URDF (see the module docstring)."""
AGREEMENT_RTOL = 1e-6
"""Relative difference of M(0), and of the end points at q = 0 [m], above which the MuJoCo model
is not the loop's system (another robot, mass scales ≠ 1). Both engines run exact rigid-body
algorithms; what differs is MuJoCo's principal-axis form of each URDF inertia tensor: 1e-14
relative with mujoco 4.1, ~6e-7 per link (3e-8 in M) with mujoco 3.2."""


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError as exc:
        raise OptionalDependencyError(
            f"the MuJoCo plant needs mujoco, which could not be imported ({exc}); install it "
            f"with: {MUJOCO_INSTALL}") from None
    return mujoco


# --------------------------------------------------------------------------------------
# The URDF MuJoCo reads
# --------------------------------------------------------------------------------------
def _numbers(el: ET.Element | None, attr: str, default: tuple[float, ...]) -> Vector:
    text = None if el is None else el.get(attr)
    return np.array(default if text is None else [float(x) for x in text.split()])


def _text(x: Any) -> str:
    return " ".join(repr(float(v)) for v in x)


def _fix(joint: ET.Element, values: tuple[float, ...]) -> None:
    """Turn ``joint`` into a fixed joint at ``values`` (its coordinates in the full q)."""
    kind, name = joint.get("type"), joint.get("name")
    origin = joint.find("origin")
    T = pin.SE3(pin.rpy.rpyToMatrix(_numbers(origin, "rpy", (0.0, 0.0, 0.0))),
                _numbers(origin, "xyz", (0.0, 0.0, 0.0)))
    a = _numbers(joint.find("axis"), "xyz", (1.0, 0.0, 0.0))
    a = a / np.linalg.norm(a)
    if kind == "revolute" and len(values) == 1:
        T = T * pin.SE3(pin.exp3(values[0] * a), np.zeros(3))
    elif kind == "continuous" and len(values) == 2:  # Pinocchio's (cos θ, sin θ)
        T = T * pin.SE3(pin.exp3(np.arctan2(values[1], values[0]) * a), np.zeros(3))
    elif kind == "prismatic" and len(values) == 1:
        T = T * pin.SE3(np.eye(3), values[0] * a)
    else:
        raise ModelError(f"cannot lock joint {name!r} of type {kind!r} at {list(values)} for "
                         "MuJoCo; expected a revolute, continuous or prismatic joint; leave "
                         "it free or make it fixed in the URDF")
    for child in list(joint):
        if child.tag not in ("parent", "child"):
            joint.remove(child)
    ET.SubElement(joint, "origin", xyz=_text(T.translation),
                  rpy=_text(pin.rpy.matrixToRpy(T.rotation)))
    joint.set("type", "fixed")


def locked_tree(robot: RobotModel, prefix: str = "") -> ET.Element:
    """The URDF of ``robot`` as its reduced model sees it, names prefixed with ``prefix``.

    Locked joints are fixed at ``robot.locked_values``; visuals and collisions are dropped.
    """
    root = ET.fromstring(check_urdf(robot.urdf_path))
    for el in list(root):
        if el.tag not in ("link", "joint"):
            root.remove(el)  # materials, transmissions, gazebo plug-ins
    for link in root.findall("link"):
        for el in link.findall("visual") + link.findall("collision"):
            link.remove(el)
        link.set("name", prefix + link.get("name", ""))
    for joint in root.findall("joint"):
        name = joint.get("name", "")
        if name in robot.locked_values:
            _fix(joint, robot.locked_values[name])
        joint.set("name", prefix + name)
        for end in ("parent", "child"):
            el = joint.find(end)
            if el is not None:
                el.set("link", prefix + el.get("link", ""))
    return root


def _robot_models(spec: BimanualRobot) -> list[RobotModel]:
    """The Pinocchio models :func:`~coopreach.robots.build_dual_arm` reduces (with locks)."""
    locked = dict(spec.locked_joints)
    if spec.base_poses is not None:
        return [load_robot_model(spec.source, locked_joints=locked)] * 2
    active = spec.left_joints + spec.right_joints if spec.lock_others else None
    return [load_robot_model(spec.source, active_joints=active, locked_joints=locked)]


def mujoco_urdf(robot: str | BimanualRobot) -> str:
    """The URDF text :func:`mujoco_model` compiles for a registered robot (or a record)."""
    spec = get_robot(robot)
    out = ET.Element("robot", name=spec.name)
    ET.SubElement(ET.SubElement(out, "mujoco"), "compiler", **COMPILER)
    models = _robot_models(spec)
    if spec.base_poses is None:
        out.extend(locked_tree(models[0]))
    else:
        ET.SubElement(out, "link", name=ROOT_LINK)
        for prefix, pose, model in zip((LEFT_PREFIX, RIGHT_PREFIX), spec.base_poses, models,
                                       strict=True):
            tree = locked_tree(model, prefix)
            children = {j.find("child").get("link") for j in tree.findall("joint")}  # type: ignore[union-attr]
            base = [lk.get("name") for lk in tree.findall("link") if lk.get("name") not in children]
            joint = ET.SubElement(out, "joint", name=prefix + "base", type="fixed")
            ET.SubElement(joint, "parent", link=ROOT_LINK)
            ET.SubElement(joint, "child", link=str(base[0]))
            ET.SubElement(joint, "origin", xyz=_text(pose.xyz), rpy=_text(pose.rpy))
            out.extend(tree)
    return ET.tostring(out, encoding="unicode")


def mujoco_model(robot: str | BimanualRobot) -> Any:
    """Compile a robot's URDF with MuJoCo (``mujoco.MjModel``), as described above.

    The model is as MuJoCo's importer makes it (its URDF damping, limits, default options);
    :class:`MujocoPlant` sets the plant's options.

    Raises
    ------
    OptionalDependencyError
        mujoco is not installed.
    UnknownNameError
        Unknown robot name.
    ModelError
        A locked joint MuJoCo cannot fix, or MuJoCo refuses the URDF.
    """
    mujoco = _mujoco()
    text = mujoco_urdf(robot)
    try:
        return mujoco.MjModel.from_xml_string(text)
    except ValueError as exc:
        raise ModelError(f"MuJoCo could not compile the URDF of {get_robot(robot).name!r}: "
                         f"{str(exc)[:300]}; check mujoco_urdf()'s text") from None


# --------------------------------------------------------------------------------------
# Joint map and plant
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class JointMap:
    """Where each coordinate of coopreach's stacked q, v sits in MuJoCo's qpos, qvel.

    Attributes
    ----------
    names : tuple of str
        Joint names, coopreach's stacked order (left then right, Pinocchio order).
    qpos, dof : ndarray of int, shape (nq,), (nv,)
        MuJoCo's ``data.qpos[qpos[i]]`` is coopreach's q[i] and ``data.qvel[dof[i]]`` its v[i].
    """

    names: tuple[str, ...]
    qpos: np.ndarray
    dof: np.ndarray

    @classmethod
    def create(cls, system: DualArm, model: Any) -> JointMap:
        """Pair the joints of ``system`` and of the MjModel ``model`` by name.

        Raises
        ------
        ModelError
            A joint of one model missing in the other, or of another type or size.
        """
        mujoco = _mujoco()
        pm = system.model
        mine = list(pm.names)[1:]
        theirs = [model.joint(i).name for i in range(model.njnt)]
        missing = [j for j in mine if j not in theirs]
        extra = [j for j in theirs if j not in mine]
        if missing or extra:
            raise ModelError(
                f"the MuJoCo model's joints {theirs} do not match the coopreach system's "
                f"{mine}: missing in MuJoCo {missing}, not in coopreach {extra}; build both "
                "from the same robot record (same locked joints)")
        kinds = {"hinge": mujoco.mjtJoint.mjJNT_HINGE, "slide": mujoco.mjtJoint.mjJNT_SLIDE}
        qpos, dof = np.zeros(pm.nq, dtype=int), np.zeros(pm.nv, dtype=int)
        for jid, name in enumerate(mine, start=1):
            short = pm.joints[jid].shortname()
            want = "slide" if short.startswith("JointModelP") else "hinge"
            mj = model.joint(name)
            if pm.nqs[jid] != 1 or pm.nvs[jid] != 1 or int(mj.type[0]) != kinds[want]:
                raise ModelError(f"joint {name!r} is {short} in coopreach (nq = {pm.nqs[jid]}) "
                                 f"and of MuJoCo type {int(mj.type[0])}; the MuJoCo plant maps "
                                 "revolute (hinge) and prismatic (slide) joints only")
            qpos[pm.idx_qs[jid]] = model.jnt_qposadr[mj.id]
            dof[pm.idx_vs[jid]] = model.jnt_dofadr[mj.id]
        return cls(tuple(mine), qpos, dof)


def _viscous(term: JointViscousFriction, system: DualArm, damping: Vector) -> None:
    damping[system.v_slices[term.side]] += term.b


PLANT_TERMS = {JointViscousFriction: _viscous}
"""The plant terms MuJoCo represents natively, and how (viscous friction: ``dof_damping``)."""


class MujocoPlant:
    """A MuJoCo model of a coopreach system, with the coopreach plant's options.

    Parameters
    ----------
    system : DualArm
        The coopreach system (its joints, armature, gravity and, as a check, M and end points).
    model : mujoco.MjModel
        From :func:`mujoco_model` of the same robot; its options, damping, friction loss,
        stiffness and armature are set in place.
    damping : ndarray, shape (nv,), optional
        Viscous joint friction b >= 0 [N·m·s/rad], coopreach order (default 0).

    Raises
    ------
    GainError
        A negative damping.
    ModelError
        The joints do not match (:meth:`JointMap.create`), or M(0) or the end points at
        q = 0 differ by more than :data:`AGREEMENT_RTOL`: another robot, or mass scales ≠ 1.
    """

    def __init__(self, system: DualArm, model: Any, damping: Any = None) -> None:
        mujoco = self.mujoco = _mujoco()
        self.system, self.model = system, model
        self.map = JointMap.create(system, model)
        dof = self.map.dof
        off = mujoco.mjtDisableBit
        model.opt.disableflags |= (off.mjDSBL_CONTACT | off.mjDSBL_CONSTRAINT | off.mjDSBL_LIMIT
                                   | off.mjDSBL_EQUALITY | off.mjDSBL_FRICTIONLOSS)
        model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        model.opt.gravity[:] = system.model.gravity.linear
        model.dof_frictionloss[:] = 0.0
        model.jnt_stiffness[:] = 0.0
        model.dof_armature[:] = 0.0
        model.dof_armature[dof] = np.asarray(system.model.armature, dtype=float)
        model.dof_damping[:] = 0.0
        if damping is not None:
            b = system.check_v(damping, "viscous joint friction b [N·m·s/rad]")
            if np.any(b < 0):
                raise GainError(f"viscous joint friction b must be >= 0 (a friction removes "
                                f"energy); received {b.tolist()}; use non-negative numbers")
            model.dof_damping[dof] = b
        self.data = mujoco.MjData(model)
        self.ee_bodies = tuple(model.body(f).id for f in system.ee_frames)
        self._check_same_robot()

    @classmethod
    def for_loop(cls, loop: ClosedLoop, robot: str | BimanualRobot) -> MujocoPlant:
        """The plant of ``loop``'s system with its plant terms (friction) set in MuJoCo.

        Raises
        ------
        OptionError
            A plant term MuJoCo cannot represent (see :data:`PLANT_TERMS`).
        """
        system = loop.system
        damping = np.zeros(system.nv)
        for term in loop.terms:
            if not term.plant:
                continue
            put = PLANT_TERMS.get(type(term))
            if put is None:
                raise OptionError(
                    f"the MuJoCo plant cannot represent the plant term {term.describe()}; it "
                    f"represents {[c.kind for c in PLANT_TERMS]} (MuJoCo's own friction loss "
                    "is a dry-friction constraint, not coopreach's smoothed f tanh(v/ε)); run "
                    "without it (e.g. joint_friction=None)")
            put(term, system, damping)
        return cls(system, mujoco_model(robot), damping)

    def _check_same_robot(self) -> None:
        q0 = np.zeros(self.system.nq)
        M, M_mj = self.system.mass_matrix(q0), self.mass_matrix(q0)
        x = np.concatenate(self.system.end_points(q0))
        x_mj = np.concatenate(self.end_points(q0))
        dM = float(np.abs(M - M_mj).max() / np.abs(M).max())
        dx = float(np.abs(x - x_mj).max())
        if dM > AGREEMENT_RTOL or dx > AGREEMENT_RTOL:
            raise ModelError(
                f"the MuJoCo model is not the coopreach system {self.system.model.name!r}: at "
                f"q = 0, M differs by {dM:.3g} (relative) and the end points by {dx:.3g} m, "
                f"expected round-off (< {AGREEMENT_RTOL:g}); build both from the same robot "
                "record, at mass scale 1")

    # ---- state in coopreach's order ----------------------------------------------------
    def set_state(self, q: Any, v: Any) -> None:
        """Put the stacked (q, v) into MuJoCo and recompute its derived quantities."""
        self.data.qpos[self.map.qpos] = self.system.check_q(q)
        self.data.qvel[self.map.dof] = self.system.check_v(v)
        self.mujoco.mj_forward(self.model, self.data)

    def state(self) -> tuple[Vector, Vector]:
        """MuJoCo's (q, v), coopreach's stacked order [rad, rad/s]."""
        return self.data.qpos[self.map.qpos].copy(), self.data.qvel[self.map.dof].copy()

    def apply(self, tau: Vector) -> None:
        """Hold the stacked joint torque τ [N·m] as ``qfrc_applied``."""
        self.data.qfrc_applied[:] = 0.0
        self.data.qfrc_applied[self.map.dof] = tau

    def passive(self) -> Vector:
        """MuJoCo's passive joint torque at its state (−b v here), stacked order [N·m]."""
        return self.data.qfrc_passive[self.map.dof].copy()

    def end_points(self, q: Any = None) -> tuple[Vector, Vector]:
        """The hands' body origins (x_left, x_right) in MuJoCo's world [m] (at ``q`` if given)."""
        if q is not None:
            self.data.qpos[self.map.qpos] = self.system.check_q(q)
            self.mujoco.mj_kinematics(self.model, self.data)
        k = self.system.task_dim
        return tuple(self.data.xpos[b][:k].copy() for b in self.ee_bodies)  # type: ignore[return-value]

    def mass_matrix(self, q: Any) -> Vector:
        """MuJoCo's M(q), coopreach's order (nv, nv) [kg·m²] (``mj_mulM`` on unit vectors)."""
        self.set_state(q, np.zeros(self.system.nv))
        nv, dof = self.model.nv, self.map.dof
        M = np.empty((nv, nv))
        col, unit = np.zeros(nv), np.zeros(nv)
        for i in range(nv):
            unit[:] = 0.0
            unit[i] = 1.0
            self.mujoco.mj_mulM(self.model, self.data, col, unit)
            M[:, i] = col
        return M[np.ix_(dof, dof)]

    def bias(self, q: Any, v: Any) -> Vector:
        """MuJoCo's ``qfrc_bias`` = C(q, v) v + g(q), coopreach's order (nv,) [N·m]."""
        self.set_state(q, v)
        return self.data.qfrc_bias[self.map.dof].copy()

    def step(self) -> None:
        """One MuJoCo step of ``model.opt.timestep`` under the held torque."""
        self.mujoco.mj_step(self.model, self.data)


# --------------------------------------------------------------------------------------
# The sampled run on MuJoCo
# --------------------------------------------------------------------------------------
def simulate_mujoco(
    loop: ClosedLoop,
    q0: Any,
    v0: Any,
    t_final: float,
    *,
    robot: str | BimanualRobot | None = None,
    controller: SampledController | None = None,
    rate_hz: float | None = None,
    computation_delay: bool = False,
    velocity_filter_hz: float | None = None,
    encoders: Encoders | None = None,
    dt_out: float = 0.01,
    dt: float | None = None,
    info: dict[str, Any] | None = None,
    sign_map: Any = None,
    plant: MujocoPlant | None = None,
    max_evaluations: int | None = None,
    max_wall_s: float | None = None,
) -> Trajectory:
    """Simulate ``loop``'s sampled controller on the MuJoCo model of ``robot``.

    The arguments are :func:`coopreach.sampled.simulate_sampled`'s, plus ``robot`` (the
    record whose URDF MuJoCo compiles) or ``plant`` (a ready :class:`MujocoPlant` of
    ``loop``'s system; default :meth:`MujocoPlant.for_loop` of ``robot``). ``dt`` is
    MuJoCo's RK4 timestep h, dividing T_s. ``max_evaluations`` and ``max_wall_s`` are the
    run's budget, as for :func:`~coopreach.sampled.simulate_sampled`: MuJoCo's RK4 stages
    (4 per step) are counted before the run starts and its wall time is checked at every
    output sample. The run goes through the one pipeline
    (:func:`coopreach.sim.pipeline.run`): its budget is checked before MuJoCo compiles the
    robot.

    Returns
    -------
    Trajectory
        q, v and τ (held torque plus MuJoCo's passive torque) of the MuJoCo run; x_left,
        x_right are MuJoCo's own hand positions; storage, dissipation and the sampled audit
        of ``info`` are coopreach's terms at MuJoCo's states, the integrals by Simpson's
        rule over each period's inner steps (O(h⁴)). ``info["plant"]`` is ``"mujoco"``.

    Raises
    ------
    OptionError
        As :func:`~coopreach.sampled.simulate_sampled`; neither ``robot`` nor ``plant``; a
        plant term MuJoCo cannot represent.
    SimulationDiverged
        A non-finite or exploding state, or MuJoCo's bad-acceleration warning.
    BudgetExceeded
        More samples or evaluations than the budget (before the start), or over the
        wall-time budget (with the partial trajectory).
    """
    system = loop.system
    q, v = system.check_q(q0), system.check_v(v0, "stacked v0")
    t_final = check_positive_float(t_final, "t_final [s]")
    dt_out = check_positive_float(dt_out, "dt_out [s]")
    controller = controller_of(loop, controller, rate_hz, computation_delay, velocity_filter_hz)
    if getattr(controller, "visual", None) is not None:
        raise OptionError("the MuJoCo plant does not take camera frames; run a camera "
                          "scenario on coopreach's own plant (coopreach.sampled)")
    T_s = controller.period
    per_out, n_samples = check_rate(T_s, dt_out, t_final)
    inner = inner_steps(T_s, dt)
    engine = MujocoRun(loop, controller, encoders, q, v, inner, per_out, n_samples, info,
                       sign_map, robot, plant)
    return run(RunPlan("simulate_mujoco", t_final, dt_out, engine,
                       sizes=[(system.nq, system.nv)], max_evaluations=max_evaluations,
                       max_wall_s=max_wall_s, cost=sampled_cost(T_s, t_final, n_samples, inner)))


class MujocoRun:
    """The pipeline's engine of :func:`simulate_mujoco`: the sampled loop, MuJoCo the plant."""

    def __init__(self, loop: ClosedLoop, controller: SampledController,
                 encoders: Encoders | None, q: Vector, v: Vector, inner: int, per_out: int,
                 n_samples: int, info: dict[str, Any] | None, sign_map: Any,
                 robot: str | BimanualRobot | None, plant: MujocoPlant | None) -> None:
        self.loop, self.controller, self.encoders, self.q, self.v = (loop, controller,
                                                                     encoders, q, v)
        self.inner, self.per_out, self.n_samples = inner, per_out, n_samples
        self.info, self.sign_map, self.robot, self.plant = info, sign_map, robot, plant

    def prepare(self, plan: RunPlan, budget: RunBudget | None) -> None:
        """The MuJoCo plant at the start state, the sensors and controller reset, the arrays.

        Raises
        ------
        OptionError
            Neither ``robot`` nor ``plant``; a plant term MuJoCo cannot represent.
        """
        plant, system = self.plant, self.loop.system
        if plant is None:
            if self.robot is None:
                raise OptionError("give the robot whose URDF MuJoCo compiles (robot="
                                  "'panda_pair', ...) or a ready MujocoPlant (plant=...)")
            plant = self.plant = MujocoPlant.for_loop(self.loop, self.robot)
        plant.model.opt.timestep = self.controller.period / self.inner
        plant.set_state(self.q, self.v)
        self.encoders = self.encoders or Encoders()
        self.encoders.reset()
        self.controller.reset()
        self.t_out = output_times(plan.t_final, plan.dt_out)
        N, k = len(self.t_out), system.task_dim
        self.Q, self.Vv = np.full((N, system.nq), np.nan), np.full((N, system.nv), np.nan)
        self.DE, self.tau_out = np.zeros((N, 2)), np.full((N, system.nv), np.nan)
        self.X = np.full((N, 2, k), np.nan)

    def execute(self, plan: RunPlan, budget: RunBudget | None) -> Outcome:
        """Each period: read MuJoCo, step the controller, hold τ over T_s/h MuJoCo steps."""
        loop, controller, encoders, plant = self.loop, self.controller, self.encoders, \
            self.plant
        assert plant is not None and encoders is not None
        system = loop.system
        T_s, inner, per_out, n_samples = controller.period, self.inner, self.per_out, \
            self.n_samples
        h = T_s / inner
        refs = [(i, t) for t in loop.terms for i in (0, 1)
                if t.reference_velocity(i, 0.0) is not None]
        run_state = loop.start_run()  # the loop's rate state, this run's own

        def rates(t: float, q: Vector, v: Vector, tau: Vector) -> tuple[float, float]:
            w = v.copy()
            for i, term in refs:
                w[system.v_slices[i]] -= term.reference_velocity(i, t)
            inj = float(w @ (tau - controller.continuous_torque(t, q, v)))
            return loop.dissipation_rate(t, q, v, run=run_state), inj

        Q, Vv, DE, tau_out, X = self.Q, self.Vv, self.DE, self.tau_out, self.X
        z = np.zeros(2)
        filled, t_bad, why = len(self.t_out), None, None
        bad_qacc = plant.mujoco.mjtWarning.mjWARN_BADQACC
        with np.errstate(all="ignore"):
            for n in range(n_samples + 1):
                t = n * T_s
                q, v = plant.state()
                tau = controller.step(t, *encoders.read(q, v))
                if n % per_out == 0:
                    i = n // per_out
                    plant.mujoco.mj_forward(plant.model, plant.data)
                    Q[i], Vv[i], DE[i], X[i] = q, v, z, plant.end_points()
                    tau_out[i] = tau + plant.passive()
                    if budget is not None and n < n_samples:
                        why = budget.check(0, t)
                        if why is not None:
                            filled = i + 1
                            break
                if n == n_samples:
                    break
                plant.apply(tau)
                r = np.empty((inner + 1, 2))
                r[0] = rates(t, q, v, tau)
                for j in range(1, inner + 1):
                    plant.step()
                    r[j] = rates(t + j * h, *plant.state(), tau)
                z = z + simpson(r, dx=h, axis=0)
                q, v = plant.state()
                if not finite(q, v) or plant.data.warning[bad_qacc].number:
                    filled, t_bad = n // per_out + 1, (n + 1) * T_s
                    break
        return Outcome(filled, t_bad, why)

    def assemble(self, plan: RunPlan, outcome: Outcome) -> Trajectory:
        """The trajectory: MuJoCo's states and hands, coopreach's storage and audit."""
        controller, encoders, plant = self.controller, self.encoders, self.plant
        assert plant is not None and encoders is not None
        meta = run_metadata(self.loop, "rk4", "mujoco", self.info,
                            dt=controller.period / self.inner)
        meta.update(sampled=True, plant="mujoco", mujoco_version=plant.mujoco.__version__,
                    **controller.describe(), encoder_resolution_rad=encoders.resolution,
                    encoder_noise_rad=encoders.noise, encoder_seed=encoders.seed,
                    controller_steps=controller.n_steps)
        n = outcome.filled
        traj = trajectory_of(self.loop, self.t_out, self.Q, self.Vv, self.DE[:, 0], outcome,
                             meta, None, sign_map_of(self.sign_map), self.tau_out)
        traj.x_left, traj.x_right = self.X[:n, 0].copy(), self.X[:n, 1].copy()
        audit(traj, self.DE[:n, 1])
        return traj


def simulate_scenario(scenario: Any, coupling: str | None = None, t_final: float | None = None,
                      **kwargs: Any) -> Trajectory:
    """Run a robot scenario's sampled controller on MuJoCo (as ``scenario.simulate`` would).

    The loop, controller (:meth:`~coopreach.scenarios.Scenario.sampled_controller`),
    encoders, start state, info and sign map are the scenario's; ``kwargs`` go to
    :func:`simulate_mujoco` (``dt``, ``dt_out``).

    Raises
    ------
    OptionError
        The scenario has no robot record (the planar decks) or no controller rate.
    """
    if not scenario.robot:
        raise OptionError(f"scenario {scenario.name!r} has no robot record; the MuJoCo plant "
                          "compiles a robot's URDF: use a robot scenario (talos-arms, "
                          "baxter-arms, panda-pair)")
    if not scenario.rate_hz > 0:
        raise OptionError(f"scenario {scenario.name!r} has rate_hz = {scenario.rate_hz!r}; the "
                          "MuJoCo plant runs a sampled controller: pass rate_hz > 0, e.g. "
                          "scenarios.get(name, rate_hz=1000.0)")
    label = coupling or scenario.default_coupling
    loop = scenario.closed_loop(label)
    info = scenario.run_info(label)
    info.update(kwargs.pop("info", {}))
    encoders = Encoders(scenario.encoder_resolution_rad, scenario.encoder_noise_rad,
                        scenario.encoder_seed)
    return simulate_mujoco(loop, scenario.q0(), np.zeros(scenario.system.nv),
                           scenario.t_final if t_final is None else t_final,
                           robot=scenario.robot, controller=scenario.sampled_controller(loop),
                           encoders=encoders, info=info, sign_map=scenario.checked_sign_map,
                           **kwargs)


__all__ = [
    "AGREEMENT_RTOL",
    "COMPILER",
    "JointMap",
    "MujocoPlant",
    "PLANT_TERMS",
    "locked_tree",
    "mujoco_model",
    "mujoco_urdf",
    "simulate_mujoco",
    "simulate_scenario",
]
