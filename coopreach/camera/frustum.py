r"""A camera's frustum in the world: its optical centre and its image's corners at a depth.

The pixel p = (u, v) seen at depth Z (along the optical axis) is the world point

.. math::

    x = t_c + Z \, R_c \begin{pmatrix} (u - c_u)/s \\ (v - c_v)/s \\ 1 \end{pmatrix},
    \qquad s = f/\rho,

the inverse of :meth:`Camera.project <coopreach.camera.Camera.project>` on the plane Z. The
frustum is the pyramid from the optical centre t_c (its apex) to the four image corners
(0, 0), (w, 0), (w, h), (0, h) [px] at Z, drawn by the viewer
(:mod:`coopreach.visualization.frustums`). Nothing here needs meshcat.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._checks import Matrix
from ..exceptions import CameraError
from .pinhole import Camera


def image_corners(camera: Camera) -> Matrix:
    """The image's corners (4, 2) [px]: top left, top right, bottom right, bottom left.

    u points right and v down, so (0, 0) is the top left and (w, h) the bottom right.
    """
    w, h = camera.image_size
    return np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])


def back_project(camera: Camera, pixels: Any, depth: float) -> Matrix:
    """World points (n, 3) [m] seen at ``pixels`` (n, 2) [px] at depth Z = ``depth`` [m].

    Raises
    ------
    CameraError
        ``depth`` is not a finite number > 0 (a point at or behind the optical centre).
    """
    Z = float(depth)
    if not (np.isfinite(Z) and Z > 0):
        raise CameraError(f"a frustum's depth must be finite and > 0 [m] (in front of "
                          f"{camera.name}); received {depth!r}")
    p = np.atleast_2d(np.asarray(pixels, dtype=float))
    rays = np.column_stack([(p - camera.principal_point) / camera.scale, np.ones(len(p))])
    return camera.position + Z * rays @ camera.rotation.T


def frustum_corners(camera: Camera, depth: float) -> Matrix:
    """The image's corners (4, 2) back-projected to depth ``depth`` [m]: (4, 3), world [m].

    In the order of :func:`image_corners`; the apex is ``camera.position``.
    """
    return back_project(camera, image_corners(camera), depth)


def frustum_segments(camera: Camera, depth: float) -> Matrix:
    """End points (16, 3) [m] of the frustum's 8 edges, in pairs (for line segments).

    Rows 2i and 2i + 1 are one edge: first apex to each corner, then corner to corner
    around the image rectangle at ``depth``.
    """
    corners = frustum_corners(camera, depth)
    apex = np.asarray(camera.position, dtype=float)
    sides = [(apex, c) for c in corners]
    sides += [(corners[i], corners[(i + 1) % 4]) for i in range(4)]
    return np.array([p for pair in sides for p in pair])


def camera_pose(camera: Camera) -> Matrix:
    """The camera's 4x4 pose in the world: columns u, v, optical axis and t_c [m]."""
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = camera.rotation, camera.position
    return T
