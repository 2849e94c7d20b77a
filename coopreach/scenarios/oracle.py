"""The linear oracle of SPEC §7 as a scenario: two 1-DOF arms, joint regulation, a spring.

Each arm is the built-in ``urdf/linear_1dof.urdf`` (inertia 1 kg·m² about its joint, turning
about world z, so no gravity torque), regulated to q_d = 0 with k_p = 10 N·m/rad and
b = 2 N·m·s/rad, coupled by the plain spring K_c = k_p λ = 20 N·m/rad (λ = 2, S = +1).
With a delay T each way its modes obey λ² + bλ + k_p + K_c (1 ± e^{−λT}) = 0, whose exact
stability boundary :mod:`coopreach.delays.boundary` computes without simulation.
"""

from __future__ import annotations

import numpy as np

from ..model.planar import URDF_DIR
from ..system.arm import load_arm
from ..system.dual_arm import DualArm, MirrorPlane
from .registry import Scenario, register

X_AXIS = MirrorPlane(point=(0.0, 0.0, 0.0), normal=(0.0, 1.0, 0.0))
"""The mirror of the pair: the x axis of the plane (the plane y = 0)."""


def _one_dof_pair(with_visuals: bool = True) -> DualArm:
    path = URDF_DIR / "linear_1dof.urdf"
    left = load_arm(path, "end_point", name="left", with_visuals=True)
    right = load_arm(path, "end_point", name="right", with_visuals=True)
    return DualArm.from_arms(left, right, X_AXIS)


_one_dof_pair.cache_key = ("linear_1dof",)  # type: ignore[attr-defined]


@register("linear-1dof-pair")
def linear_1dof_pair() -> Scenario:
    """SPEC §7: the linear pair whose delayed and sampled boundaries are known exactly."""
    return Scenario(
        name="linear-1dof-pair",
        description="two 1-DOF unit inertias, joint regulation, plain spring coupling "
                    "(the exact oracle of delays)",
        source="seed 000 (joint regulation, 000-eq2) on the linear oracle of SPEC §7",
        arms="2 x 1-DOF unit inertia",
        build_system=_one_dof_pair,
        x_d=np.array([1.0, 0.0]),
        Kp=10.0,
        Kd=2.0,
        q0_left=np.array([0.1]),
        q0_right=np.array([-0.05]),
        lam=2.0,
        sign_map=-1.0,
        default_coupling="joint",
        t_final=60.0,
        law="joint",
        q_d=np.zeros(1),
        question="Where do delays and sampling destabilise a coupled pair, exactly?",
    )
