"""Cameras for visual feedback (SPEC §6.3): pinhole models, rigs and their calibration.

:class:`Camera` projects world points to pixels (:mod:`~.pinhole`); a :class:`CameraRig`
(:mod:`~.rig`) turns an end point into the feature vector s the image-space reaching law
(:class:`coopreach.terms.ImageSpaceSpring`) drives, and estimates its Jacobian from a
calibration with errors. :mod:`~.frustum` gives a camera's frustum in the world, for the
viewer.
"""

from .frustum import frustum_corners, frustum_segments
from .pinhole import Camera, check_rotation, fixed_camera, look_at, top_camera
from .rig import FEATURE_DIM, RIGS, CameraRig

__all__ = ["FEATURE_DIM", "RIGS", "Camera", "CameraRig", "check_rotation", "fixed_camera",
           "frustum_corners", "frustum_segments", "look_at", "top_camera"]
