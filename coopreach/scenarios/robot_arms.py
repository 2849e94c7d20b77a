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

import numpy as np

from .. import robots
from ..dual_arm import DualArm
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


ROBOT_GAINS: dict[str, RobotGains] = {
    "talos": RobotGains(60.0, (4.0, 4.0, 2.0, 2.0, 0.4, 0.4, 0.4), 0.1),
    "baxter": RobotGains(60.0, (6.0, 6.0, 3.0, 3.0, 0.6, 0.6, 0.4), 0.1),
    "panda_pair": RobotGains(60.0, (5.0, 5.0, 3.0, 3.0, 0.6, 0.6, 0.3), 0.1),
}
"""Gains of each robot scenario."""

_ARMS = {"talos": "Talos, two 7-DOF arms", "baxter": "Baxter, two 7-DOF arms",
         "panda_pair": "two 7-DOF Panda arms side by side"}


def _builder(robot: str) -> Callable[[bool], DualArm]:
    def build(with_visuals: bool = False) -> DualArm:
        return robots.build_dual_arm(robot, with_visuals=with_visuals)

    build.cache_key = ("robot", robot)  # type: ignore[attr-defined]
    return build


def _robot_scenario(name: str, robot: str) -> Scenario:
    spec = robots.get_robot(robot)
    gains = ROBOT_GAINS[robot]
    return Scenario(
        name=name,
        description=(f"{_ARMS[robot]} reach {np.round(spec.x_target, 2).tolist()} m on the "
                     "sagittal plane in 3-D under gravity (g(q) compensated); mirror spring"),
        source="beyond the decks (seed 001's future work: real redundant bimanual arms)",
        arms=_ARMS[robot],
        build_system=_builder(robot),
        x_d=np.array(spec.x_target, dtype=float),
        Kp=gains.kp * np.eye(3),
        Kd=np.diag(np.asarray(gains.Kd, dtype=float)),
        q0_left=np.array(spec.q_start_left, dtype=float),
        q0_right=np.array(spec.q_start_right, dtype=float),
        lam=gains.lam,
        Lambda=5.0,
        sign_map=robots.sign_map(robot),
        default_coupling="mirror",
        t_final=15.0,
        robot=robot,
        question="Does the mirror coupling make the redundant arms end mirrored, and do the "
                 "torques stay within the URDF's effort limits?",
    )


@register("talos-arms")
def talos_arms() -> Scenario:
    """Talos's two arms, legs, torso and head locked at half_sitting."""
    return _robot_scenario("talos-arms", "talos")


@register("baxter-arms")
def baxter_arms() -> Scenario:
    """Baxter's two arms, head and grippers locked."""
    return _robot_scenario("baxter-arms", "baxter")


@register("panda-pair")
def panda_pair() -> Scenario:
    """Two Panda arms 0.6 m apart, fingers locked."""
    return _robot_scenario("panda-pair", "panda_pair")
