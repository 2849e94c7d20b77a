"""Real bimanual robots (Talos, Baxter, a pair of Pandas) and their mirror maps S.

Modules: :mod:`~.catalogue` (:class:`BimanualRobot` records, :func:`get_robot`,
:func:`build_dual_arm`, :func:`derive_mirror_map`).
"""

from .catalogue import (  # noqa: F401  (the old module's names)
    LEFT_PREFIX,
    MIRROR_ORIENTATION_TOLERANCE,
    PANDA_PAIR_HALF_SPACING,
    RIGHT_PREFIX,
    ROBOTS,
    SAGITTAL_PLANE,
    BasePose,
    BimanualRobot,
    DualArm,
    MirrorPlane,
    build_dual_arm,
    check_mirror_map,
    derive_mirror_map,
    get_robot,
    joint_id,
    load_arm,
    load_robot_model,
    mirror_orientation_residual,
    names,
    sign_map,
)

__all__ = [
    "BasePose",
    "BimanualRobot",
    "PANDA_PAIR_HALF_SPACING",
    "ROBOTS",
    "SAGITTAL_PLANE",
    "build_dual_arm",
    "get_robot",
    "names",
    "sign_map",
]
