"""Scenarios on real bimanual robots in 3-D under gravity: Talos, Baxter, a Panda pair.

Each uses the robot's record from :mod:`coopreach.robots` (joints, hands, mirror map,
start posture, target on the sagittal plane) and Arimoto's law with exact gravity
compensation g(q), so the storage functions keep their planar form.

Gains. K_p = k_p I [N/m] is a soft task spring: k_p times the start distance (≈ 0.3-0.5 m)
stays well inside the shoulders' effort limits. K_d [N·m·s/rad] per joint is about
2 √(k_p ℓ² M_jj) for the joint's lever ℓ ≈ 0.5 m to the hand, rounded, so every joint is
near critically damped at the start posture. The coupling gain λ is small, K_c = k_p λ I,
so that the synchronisation torques on the light wrists stay within their limits.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np

from ..robots import catalogue as robots
from ..system.dual_arm import DualArm
from .registry import Scenario, register


@dataclass(frozen=True)
class RobotGains:
    """The gains of one robot scenario (see the module docstring for the reasoning).

    Attributes
    ----------
    kp : float
        Isotropic task stiffness k_p, K_p = k_p I [N/m].
    Kd : tuple of float
        Joint damping per joint, shoulder to wrist [N·m·s/rad].
    lam : float
        Coupling gain λ_LR = λ_RL, K_c = k_p λ I [-].
    """

    kp: float
    Kd: tuple[float, ...]
    lam: float


@dataclass(frozen=True)
class RobotScenario:
    """One robot scenario: its name, the robot record it runs, the arms in words, the gains.

    Attributes
    ----------
    name : str
        Scenario name (``coopreach list``).
    robot : str
        Name of the record in :mod:`coopreach.robots` (model, joints, start, target).
    arms : str
        The arms in words, for tables.
    gains : RobotGains
    """

    name: str
    robot: str
    arms: str
    gains: RobotGains


ROBOT_SCENARIOS = (
    RobotScenario("talos-arms", "talos", "Talos, two 7-DOF arms",
                  RobotGains(60.0, (4.0, 4.0, 2.0, 2.0, 0.4, 0.4, 0.4), 0.1)),
    RobotScenario("baxter-arms", "baxter", "Baxter, two 7-DOF arms",
                  RobotGains(60.0, (6.0, 6.0, 3.0, 3.0, 0.6, 0.6, 0.4), 0.1)),
    RobotScenario("panda-pair", "panda_pair", "two 7-DOF Panda arms side by side",
                  RobotGains(60.0, (5.0, 5.0, 3.0, 3.0, 0.6, 0.6, 0.3), 0.1)),
)
"""The robot scenarios: a new robot is a record in :mod:`coopreach.robots` and a line here."""


def _builder(robot: str) -> Callable[[bool], DualArm]:
    def build(with_visuals: bool = False) -> DualArm:
        return robots.build_dual_arm(robot, with_visuals=with_visuals)

    build.cache_key = ("robot", robot)  # type: ignore[attr-defined]
    return build


def _robot_scenario(rs: RobotScenario) -> Scenario:
    spec = robots.get_robot(rs.robot)
    gains = rs.gains
    return Scenario(
        name=rs.name,
        description=(f"{rs.arms} reach {np.round(spec.x_target, 2).tolist()} m on the "
                     "sagittal plane in 3-D under gravity (g(q) compensated); mirror spring"),
        source="beyond the decks (seed 001's future work: real redundant bimanual arms)",
        arms=rs.arms,
        build_system=_builder(rs.robot),
        x_d=np.array(spec.x_target, dtype=float),
        Kp=gains.kp * np.eye(3),
        Kd=np.diag(np.asarray(gains.Kd, dtype=float)),
        q0_left=np.array(spec.q_start_left, dtype=float),
        q0_right=np.array(spec.q_start_right, dtype=float),
        lam=gains.lam,
        Lambda=5.0,
        sign_map=robots.sign_map(rs.robot),
        default_coupling="mirror",
        t_final=15.0,
        robot=rs.robot,
        question="Does the mirror coupling make the redundant arms end mirrored, and do the "
                 "torques stay within the URDF's effort limits?",
    )


for _rs in ROBOT_SCENARIOS:
    register(_rs.name)(partial(_robot_scenario, _rs))
