"""A scenario's cameras in the meshcat scene: each camera's frustum, true and as calibrated.

Each camera of a :class:`~coopreach.camera.CameraRig` is drawn under ``camera/<i>``:

- ``camera/<i>/true``: its frustum (:func:`coopreach.camera.frustum.frustum_segments`), the
  pyramid from the optical centre to the image's corners at the target's depth, in
  :data:`FRUSTUM_COLORS` ``["true"]``;
- ``camera/<i>/believed``: the same for the camera as calibrated (:attr:`CameraRig.believed
  <coopreach.camera.CameraRig.believed>`), in ``["believed"]``, so a calibration error shows
  as a second, turned or scaled or shifted pyramid (WebGL draws every line 1 px wide and
  meshcat has no dashed material: the two differ by colour);
- ``camera/<i>/axes``: a triad at the true pose (red u, green v, blue optical axis).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._checks import Matrix
from ..camera import CameraRig
from ..camera.frustum import camera_pose, frustum_corners, frustum_segments
from ._common import _meshcat

CAMERA_PATH = "camera"
"""The meshcat path under which the cameras are drawn."""
FRUSTUM_COLORS = {"true": 0x2CA02C, "believed": 0x9467BD}
"""Green for the true cameras, purple for the cameras as calibrated (0xRRGGBB)."""
AXES_LENGTH = 0.1
"""Length of each camera's triad [m]."""


def frustum_depths(rig: CameraRig, x_d: Any, fallback: Any) -> list[float]:
    """Depth [m] to draw each camera's frustum at: the target's, else ``fallback``'s.

    ``x_d`` (3,) is the target, world frame [m] (``None``: none); ``fallback`` (3,) a point
    in view (the scene's centre) used when there is no target or it is behind a camera.
    """
    out = []
    for cam in rig.cameras:
        Z = cam.depth(x_d) if x_d is not None else 0.0
        out.append(Z if Z > 0 else max(cam.depth(fallback), AXES_LENGTH))
    return out


def frustum_points(rig: CameraRig, depths: list[float]) -> Matrix:
    """Every apex and corner (M, 3) of the true and believed frustums, world [m] (framing)."""
    pts = [np.vstack([c.position, frustum_corners(c, Z)])
           for cams in (rig.cameras, rig.believed)
           for c, Z in zip(cams, depths, strict=True)]
    return np.vstack(pts)


def draw_frustums(vis: Any, rig: CameraRig, depths: list[float], believed: bool = True
                  ) -> list[str]:
    """Draw ``rig``'s frustums at ``depths`` [m] (one per camera); return the paths drawn.

    ``believed``: also the frustums of the cameras as calibrated. ``vis`` is a meshcat
    visualizer (or the HTML recorder, or a stand-in with ``__getitem__`` and
    ``set_object``/``set_transform``).
    """
    mg = _meshcat().geometry
    drawn = []
    for i, Z in enumerate(depths):
        kinds = [("true", rig.cameras[i])] + ([("believed", rig.believed[i])] if believed
                                              else [])
        for kind, cam in kinds:
            points = frustum_segments(cam, Z).T.astype(np.float32)  # (3, 16)
            path = f"{CAMERA_PATH}/{i}/{kind}"
            vis[path].set_object(mg.LineSegments(
                mg.PointsGeometry(points.copy()),
                mg.LineBasicMaterial(color=FRUSTUM_COLORS[kind], linewidth=2)))
            drawn.append(path)
        path = f"{CAMERA_PATH}/{i}/axes"
        vis[path].set_object(mg.triad(AXES_LENGTH))
        vis[path].set_transform(camera_pose(rig.cameras[i]))
        drawn.append(path)
    return drawn
