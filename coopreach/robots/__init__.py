"""Real bimanual robots (Talos, Baxter, a pair of Pandas) and their mirror maps S.

Modules: :mod:`~.catalogue` (:class:`BimanualRobot` records, :func:`get_robot`,
:func:`build_dual_arm`, :func:`derive_mirror_map`).
"""

from .catalogue import (
    PANDA_PAIR_HALF_SPACING,
    ROBOTS,
    SAGITTAL_PLANE,
    BasePose,
    BimanualRobot,
    build_dual_arm,
    get_robot,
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
