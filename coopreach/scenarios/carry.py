r"""Named carrying scenarios, registered with the tag ``"carry"``.

A bar between two planar arms, a box between two Pandas, a box between Talos's hands.

They are in the one registry (:func:`coopreach.scenarios.get` builds them,
``coopreach.scenarios.names("carry")`` lists them), tagged ``"carry"``: a reaching
:class:`~coopreach.scenarios.Scenario` is two arms, one end-point target and a coupling
label, while a carrying run has a third body, two constraints and a different state
(nq ≠ nv), so it has its own record (:class:`CarryScenario`) and run
(:func:`~coopreach.sim.carry.simulate_carry`). :data:`SETTABLE` are the parameters it
takes from ``--set``; every other parameter name is refused.

Every scenario **starts grasped**: the hands are closed on the object at rest, and the
controller then lifts and moves it. Reaching first and grasping later would need an impact
model at the instant of grasp (velocities jump to satisfy J_c v = 0) and a switched
dynamics; reaching on its own is what the reaching scenarios already show.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np
import pinocchio as pin

from .._checks import Vector
from ..carry.chain import BaumgarteGains, ClosedChain
from ..carry.control import CarryGains, carry_loop
from ..carry.object import CarriedObject
from ..carry.trajectory import CarryTrajectory, statics_error
from ..exceptions import ScenarioError
from ..robots.catalogue import build_dual_arm, get_robot, sign_map
from ..sim.carry import simulate_carry
from ..system.arm import load_arm
from ..system.dual_arm import DualArm, MirrorPlane
from ..terms import Term
from .registry import get as _get_any
from .registry import names as _names_of
from .registry import register as _register_any

SETTABLE = ("t_final",)
"""The parameters of :data:`coopreach.scenarios.settings.PARAMETERS` a carrying scenario
takes (``--set t_final=2``); the run settings it takes are ``dt_out``. The gains, targets and
couplings of the free-arm scenarios have no meaning on the closed chain."""
SETTABLE_RUN = ("dt_out",)

FRONTAL_PLANE = pin.SE3(pin.utils.rotate("y", -np.pi / 2), np.zeros(3))
"""Placement of the planar arms' plane: their x axis (the reach) points up (world +z), their
y axis stays world y. The plane is vertical, so the bar has a weight to carry (in the
horizontal plane of SPEC §2 the object's planar joint would carry it)."""
SHOULDER_OFFSET = 0.15
"""Half the shoulder distance of seed 001's pair (SPEC §4) [m]."""



@dataclass(frozen=True, eq=False)
class CarryScenario:
    """Two arms holding one object: arms, object, grasp posture, target, gains.

    Attributes
    ----------
    name, description, source, arms : str
    build_arms : callable
        ``(with_visuals: bool) -> DualArm``.
    obj : CarriedObject
    q0_arms : callable
        ``(DualArm) -> ndarray (nq_arms,)``: the grasp posture, hands on the grasp points.
    x_d : ndarray, shape (k,)
        Target of the object's centre of mass, world frame [m].
    gains : CarryGains
    baumgarte : BaumgarteGains
    plane : pin.SE3 or None
        The planar arms' plane (a pinned bar), or None (a welded box in space).
    t_final : float
        Default duration [s].
    start : str
        How the run starts, and why.
    """

    name: str
    description: str
    source: str
    arms: str
    build_arms: Callable[[bool], DualArm]
    obj: CarriedObject
    q0_arms: Callable[[DualArm], Vector]
    x_d: Vector
    gains: CarryGains
    baumgarte: BaumgarteGains = field(default_factory=BaumgarteGains)
    plane: pin.SE3 | None = None
    t_final: float = 10.0
    start: str = "grasped at rest (see coopreach.carry.scenarios)"

    @cached_property
    def system(self) -> DualArm:
        """The two arms (no object)."""
        return self.build_arms(False)

    def viewer_system(self) -> DualArm:
        """The two arms with their visual geometry, for the meshcat viewer (q as :attr:`system`)."""
        return self.build_arms(True)

    @cached_property
    def chain_and_start(self) -> tuple[ClosedChain, Vector]:
        """(chain, q0): the hands closed on the object at the grasp posture."""
        return ClosedChain.grasp(self.system, self.obj, self.q0_arms(self.system),
                                 plane=self.plane, gains=self.baumgarte)

    @property
    def chain(self) -> ClosedChain:
        """The closed chain."""
        return self.chain_and_start[0]

    def closed_loop(self, extra: Sequence[Term] = ()) -> Any:
        """The cooperative controller (:func:`~coopreach.carry.control.carry_loop`).

        The relative position and the hands' orientations are held at the grasp.
        """
        chain, q0 = self.chain_and_start
        qa = q0[: chain.nq_arms]
        xl, xr = self.system.end_points(qa)
        R_d = None
        if not chain.planar:
            m, d = self.system.model, self.system.data
            pin.forwardKinematics(m, d, qa)
            R_d = tuple(pin.updateFramePlacement(m, d, f).rotation.copy()
                        for f in self.system.ee_frame_ids)
        return carry_loop(self.system, self.gains, self.x_d, xr - xl, self.obj.mass,
                          chain.gravity, R_d, extra)  # type: ignore[arg-type]

    def hold_statics_error(self) -> float:
        """The statics check at the grasp: hold the object where it is, compare the hands.

        With the target at the object's centre the chain is at rest (a = 0); each hand must
        carry half the weight plus ± the squeeze along the grasp axis, with no moment.
        Returns the largest deviation [N, N·m] (:func:`~coopreach.carry.trajectory.statics_error`).
        """
        chain, q0 = self.chain_and_start
        k = self.system.task_dim
        hold = replace(self, x_d=chain.object_placement(q0).translation[:k].copy())
        qa = q0[: chain.nq_arms]
        tau = hold.closed_loop().torques(0.0, qa, np.zeros(chain.nv_arms))
        chain.acceleration(q0, np.zeros(chain.nv), tau)
        return statics_error(chain, q0, chain.hand_forces_world(q0), self.gains.squeeze)

    def final_statics_error(self, traj: CarryTrajectory) -> float:
        """The statics check at the run's last sample [N, N·m] (near rest at the target)."""
        forces = (traj.hand_forces[-1, 0], traj.hand_forces[-1, 1])
        return statics_error(self.chain, traj.q[-1], forces, self.gains.squeeze)

    def simulate(self, t_final: float | None = None, extra: Sequence[Term] = (),
                 **kwargs: Any) -> CarryTrajectory:
        """Run it from rest; keyword arguments go to :func:`simulate_carry`."""
        chain, q0 = self.chain_and_start
        info = dict(kwargs.pop("info", {}))
        return simulate_carry(chain, self.closed_loop(extra), q0, np.zeros(chain.nv),
                              self.t_final if t_final is None else t_final, info=info,
                              **kwargs)


def register(name: str) -> Callable[[Callable[[], CarryScenario]], Callable[[], CarryScenario]]:
    """Decorator registering a carrying scenario factory under ``name`` (once), tag ``carry``."""
    return _register_any(name, tags=("carry",))


def names() -> list[str]:
    """Registered carrying scenarios, in registration order (``scenarios.names("carry")``)."""
    return _names_of("carry")


def get(name: str, **overrides: Any) -> CarryScenario:
    """Build the carrying scenario ``name``; keyword arguments replace its fields.

    Raises
    ------
    ScenarioError
        Unknown name, or a scenario of another tag (the message lists the carrying ones).
    """
    if not isinstance(name, str) or name not in names():
        raise ScenarioError(f"no carry scenario {name!r}; registered: {names()}")
    return _get_any(name, **overrides)


# ---- the planar bar --------------------------------------------------------------------
def two_link_ik(x: float, y: float, l1: float, l2: float, elbow: float) -> Vector:
    """Joint angles (q1, q2) [rad] of a 2-link arm placing its tip at (x, y) [m], arm frame.

    ``elbow`` = +1 or −1 picks the sign of q2.
    """
    c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if abs(c2) > 1.0:
        raise ScenarioError(f"({x}, {y}) m is out of reach of a ({l1}, {l2}) m arm")
    q2 = elbow * float(np.arccos(c2))
    q1 = float(np.arctan2(y, x) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2)))
    return np.array([q1, q2])


BAR_LENGTH = 0.30
"""Seed 001's shoulder distance: the bar's ends are straight in front of the shoulders."""
BAR_START_HEIGHT = 0.35
"""Reach of the hands at the start, along the arms' x axis (world up) [m]."""


def _planar_frontal_pair(with_visuals: bool = True) -> DualArm:
    arms = []
    for side, y in (("left", -SHOULDER_OFFSET), ("right", SHOULDER_OFFSET)):
        base = pin.SE3(FRONTAL_PLANE.rotation, np.array([0.0, y, 0.0]))
        arms.append(load_arm("planar_2link_b", "end_point", name=side, base_placement=base,
                             with_visuals=True))
    return DualArm.from_arms(arms[0], arms[1], MirrorPlane(normal=(0.0, 1.0, 0.0)))


def _bar_grasp_posture(system: DualArm) -> Vector:
    # hands straight in front of the shoulders, elbows out (seed 001's mirror posture)
    q_left = two_link_ik(BAR_START_HEIGHT, 0.0, 0.28, 0.28, +1.0)
    q_right = two_link_ik(BAR_START_HEIGHT, 0.0, 0.28, 0.28, -1.0)
    return system.join(q_left, q_right, "q")


@register("planar2-shoulders-carry")
def planar2_shoulders_carry() -> CarryScenario:
    """Seed 001's 2-link arms B lift a 0.30 m, 0.5 kg bar by 0.10 m and shift it 0.05 m."""
    return CarryScenario(
        name="planar2-shoulders-carry",
        description=("2-link arms B at shoulders y = ∓0.15 m, in the vertical frontal plane, "
                     "lift a 0.30 m, 0.5 kg bar pinned at its ends by 0.10 m and shift it "
                     "0.05 m sideways; 5 N squeeze"),
        source="beyond the decks (SPEC §6.4: holding one object with both hands)",
        arms="2 x planar 2-link B",
        build_arms=_planar_frontal_pair,
        obj=CarriedObject.bar(BAR_LENGTH, 0.5, radius=0.015),
        q0_arms=_bar_grasp_posture,
        x_d=np.array([0.0, 0.05, BAR_START_HEIGHT + 0.10]),
        gains=CarryGains(Ka=200.0, Da=30.0, Kr=200.0, Dr=20.0, squeeze=5.0,
                         Kd=(0.5, 0.2)),
        baumgarte=BaumgarteGains.critical(20.0),
        plane=FRONTAL_PLANE,
        t_final=10.0,
    )


# ---- a box between two 7-DOF arms -------------------------------------------------------
IK_TOLERANCE = 1e-12
"""Position error [m] at which the grasp-posture solve stops (far below GRASP_TOLERANCE)."""
IK_DAMPING = 1e-6
"""Damping of the least-squares steps [m²]: regularises near singular postures only."""


def mirrored_grasp_posture(system: DualArm, sign_map: Vector, x_right: Vector,
                           q_guess: Vector) -> Vector:
    """Both arms' posture with the right hand at ``x_right`` and the left its mirror image.

    Damped least squares on the right arm's position from ``q_guess``; the left arm is
    S q_R, whose hand is the mirror image of the right's (the robot's checked mirror map),
    so the hands sit symmetrically about the sagittal plane.
    """
    arm, q = system.right, np.array(q_guess, dtype=float)
    for _ in range(200):
        e = arm.end_point(q) - x_right
        if np.linalg.norm(e) < IK_TOLERANCE:
            break
        J = arm.jacobian(q)
        q = q - J.T @ np.linalg.solve(J @ J.T + IK_DAMPING * np.eye(3), e)
    else:
        raise ScenarioError(f"no posture puts the right hand at {x_right.tolist()} m "
                            f"(residual {np.linalg.norm(e):.2e} m); move the box")
    return system.join(sign_map * q, q, "q")


@dataclass(frozen=True)
class BoxCarry:
    """One box-carrying scenario on a bimanual robot of :mod:`coopreach.robots`.

    Attributes
    ----------
    name, robot, arms : str
        Scenario name, robot record, the arms in words.
    box_size : tuple of float
        Edges (x, y, z) [m]; y is the hands' distance.
    mass : float
        [kg].
    start : tuple of float
        The box's centre at the grasp, world frame [m] (on the sagittal plane).
    move : tuple of float
        Displacement of its centre to the target [m].
    Kd : tuple of float
        Joint damping, shoulder to wrist [N·m·s/rad] (the reaching scenarios' values).
    """

    name: str
    robot: str
    arms: str
    box_size: tuple[float, float, float]
    mass: float
    start: tuple[float, float, float]
    move: tuple[float, float, float]
    Kd: tuple[float, ...]


BOX_CARRIES = (
    BoxCarry("panda-pair-carry", "panda_pair", "two 7-DOF Panda arms side by side",
             (0.15, 0.30, 0.15), 1.0, (0.45, 0.0, 0.30), (0.05, 0.0, 0.15),
             (5.0, 5.0, 3.0, 3.0, 0.6, 0.6, 0.3)),
    BoxCarry("talos-carry", "talos", "Talos, two 7-DOF arms",
             (0.15, 0.25, 0.15), 1.0, (0.35, 0.0, 0.0), (0.0, 0.0, 0.15),
             (4.0, 4.0, 2.0, 2.0, 0.4, 0.4, 0.4)),
)
"""The box scenarios. Gains (all scenarios): K_a = 300 N/m with D_a = 60 N·s/m (about
critical for the ~3 kg the hands move), the relative position held by 300 N/m, 30 N·s/m,
the hands' orientations by 20 N·m/rad, 2 N·m·s/rad, and a 10 N squeeze."""


def _box_scenario(bc: BoxCarry) -> CarryScenario:
    spec = get_robot(bc.robot)
    start = np.array(bc.start, dtype=float)
    half = 0.5 * bc.box_size[1]

    def build(with_visuals: bool = False) -> DualArm:
        return build_dual_arm(bc.robot, with_visuals=with_visuals)

    def posture(system: DualArm) -> Vector:
        return mirrored_grasp_posture(system, sign_map(bc.robot),
                                      start + np.array([0.0, -half, 0.0]),
                                      np.array(spec.q_start_right))

    return CarryScenario(
        name=bc.name,
        description=(f"{bc.arms} lift a {bc.mass:g} kg box "
                     f"{np.round(bc.box_size, 2).tolist()} m welded between the hands by "
                     f"{np.round(bc.move, 2).tolist()} m in 3-D under gravity; 10 N squeeze"),
        source="beyond the decks (SPEC §6.4: holding one object with both hands)",
        arms=bc.arms,
        build_arms=build,
        obj=CarriedObject.box(bc.box_size, bc.mass, left_side=1.0),
        q0_arms=posture,
        x_d=start + np.array(bc.move, dtype=float),
        gains=CarryGains(Ka=300.0, Da=60.0, Kr=300.0, Dr=30.0, squeeze=10.0, Kd=bc.Kd,
                         Ko=20.0, Do=2.0),
        baumgarte=BaumgarteGains.critical(20.0),
        t_final=10.0,
    )


for _bc in BOX_CARRIES:
    register(_bc.name)(lambda bc=_bc: _box_scenario(bc))
