"""The scenarios of the two source decks (SPEC §4).

Seed 000's shared base; seed 001's humanlike shoulders with 2-link and redundant 4-link
arms, equal and mismatched.

>>> from coopreach import scenarios
>>> sc = scenarios.get("planar2-shared-base")
>>> traj = sc.simulate(t_final=1.0)
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..system.arm import load_arm
from ..system.dual_arm import DualArm, MirrorPlane
from .registry import Scenario, register

X_AXIS = MirrorPlane(point=(0.0, 0.0, 0.0), normal=(0.0, 1.0, 0.0))
"""The mirror line of the planar pairs: the world x axis (normal along y)."""


def _planar_pair(arm: str, y_left: float, y_right: float) -> Callable[[bool], DualArm]:
    def build(with_visuals: bool = True) -> DualArm:  # primitives: cheap, always loaded
        left = load_arm(arm, "end_point", name="left", base_placement=[0.0, y_left, 0.0],
                        with_visuals=True)
        right = load_arm(arm, "end_point", name="right", base_placement=[0.0, y_right, 0.0],
                         with_visuals=True)
        return DualArm.from_arms(left, right, X_AXIS)

    build.cache_key = ("planar", arm, y_left, y_right)  # type: ignore[attr-defined]
    return build


@register("planar2-shared-base")
def planar2_shared_base() -> Scenario:
    """Seed 000: two 2-link arms A on one base, mirror spring coupling."""
    return Scenario(
        name="planar2-shared-base",
        description="two 2-link arms on one base reach (0.3, 0) m; mirror spring coupling",
        source="seed 000 (Cooperative Reaching Control for Dual-manipulators)",
        arms="2 x planar 2-link A",
        build_system=_planar_pair("planar_2link_a", 0.0, 0.0),
        x_d=np.array([0.3, 0.0]),
        Kp=np.diag([40.0, 40.0]),
        Kd=np.diag([4.0, 1.0]),
        q0_left=np.radians([-90.0, 0.0]),
        q0_right=np.radians([80.0, 0.0]),
        lam=0.5,
        default_coupling="mirror",
        t_final=60.0,
    )


def _shoulders(name: str, arm: str, n_links: int, heavy: float) -> Scenario:
    two = n_links == 2
    q0_right = np.radians([120.0, -120.0] if two else [120.0, -120.0, -15.0, -15.0])
    what = "non-redundant 2-link arms B" if two else "redundant 4-link arms"
    desc = f"humanlike shoulders at y = -/+0.15 m, {what} reach ({0.40 if two else 0.45}, 0) m"
    if heavy != 1.0:
        desc += f"; left arm x{heavy:g} heavier"
    return Scenario(
        name=name,
        description=desc + "; velocity coupling",
        source="seed 001 (Cooperative reaching control for bimanual robotic system)",
        arms=f"2 x planar {'2-link B' if two else '4-link'}",
        build_system=_planar_pair(arm, -0.15, 0.15),
        x_d=np.array([0.40 if two else 0.45, 0.0]),
        Kp=100.0 * np.eye(2),
        Kd=np.diag([1.5, 0.6] if two else [1.5, 0.6, 0.05, 0.01]),
        q0_left=-q0_right,
        q0_right=q0_right,
        lam=0.5,
        Lambda=5.0,
        default_coupling="velocity",
        t_final=20.0,
        left_mass_scale=heavy,
    )


@register("planar2-shoulders")
def planar2_shoulders() -> Scenario:
    """Seed 001, non-redundant pair with equal arms."""
    return _shoulders("planar2-shoulders", "planar_2link_b", 2, 1.0)


@register("planar2-shoulders-heavy-left")
def planar2_shoulders_heavy_left() -> Scenario:
    """Seed 001, non-redundant pair, left arm five times heavier."""
    return _shoulders("planar2-shoulders-heavy-left", "planar_2link_b", 2, 5.0)


@register("planar4-shoulders")
def planar4_shoulders() -> Scenario:
    """Seed 001, redundant 4-link pair with equal arms."""
    return _shoulders("planar4-shoulders", "planar_4link", 4, 1.0)


@register("planar4-shoulders-heavy-left")
def planar4_shoulders_heavy_left() -> Scenario:
    """Seed 001, redundant 4-link pair, left arm twice as heavy."""
    return _shoulders("planar4-shoulders-heavy-left", "planar_4link", 4, 2.0)
