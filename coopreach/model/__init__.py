"""Robot models: URDF files checked and loaded into Pinocchio, the decks' planar arms, sign maps.

Modules: :mod:`~.robot_model` (:func:`load_robot_model` -> :class:`RobotModel`),
:mod:`~.urdf_guard` (checks of a URDF file before Pinocchio parses it), :mod:`~.planar` (the
decks' planar arms: parameters and URDF), :mod:`~.mirror` (sign maps S, checked numerically).
"""

from .planar import (  # noqa: F401  (the old module's names)
    PLANAR_ARMS,
    URDF_DIR,
    planar_urdf,
)
from .robot_model import (  # noqa: F401  (the old module's names)
    MASS_MATRIX_RTOL,
    RobotModel,
    UrdfLimits,
    as_placement,
    builtin_urdf_path,
    check_mass_matrix,
    check_urdf,
    example_robot_names,
    frame_id,
    joint_id,
    load_robot_model,
    mimic_locks,
    prefixed,
    scaled_inertias,
)

__all__ = [
    "MASS_MATRIX_RTOL",
    "RobotModel",
    "as_placement",
    "builtin_urdf_path",
    "check_mass_matrix",
    "example_robot_names",
    "frame_id",
    "joint_id",
    "load_robot_model",
    "mimic_locks",
    "prefixed",
    "scaled_inertias",
]
