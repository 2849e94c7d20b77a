"""Where meshcat's camera goes so that both arms' reach fills the view."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .._checks import Matrix, Vector
from ..system.dual_arm import DualArm
from ._common import _Y_TO_Z, SIDES
from .frames import frame_transforms, reference_configuration

FIELD_OF_VIEW_DEG = 75.0
"""Vertical field of view of meshcat's default camera (``create_camera`` in its index.js)."""
CAMERA_MARGIN = 1.15
"""The framed box is this much larger than the arms' reach, for the links' thickness."""
VIEW_DIRECTION_3D = (1.0, 0.55, 0.45)
"""Direction from the scene centre to the camera for spatial arms (front, right, above)."""


def arm_reach(system: DualArm, side: str) -> float:
    """Upper bound of the distance from the arm's first joint to its end point [m]."""
    model = system.model
    sl = system.q_slices[SIDES.index(side)]
    joints = [j for j in range(1, model.njoints) if sl.start <= model.idx_qs[j] < sl.stop]
    fid = system.ee_frame_ids[SIDES.index(side)]
    return float(sum(np.linalg.norm(model.jointPlacements[j].translation) for j in joints[1:])
                 + np.linalg.norm(model.frames[fid].placement.translation))


def scene_box(system: DualArm, points: Any = None) -> tuple[Vector, Vector]:
    """Corners (lo, hi) of the box holding both arms' reach balls and ``points`` (M, 3) [m]."""
    frames = frame_transforms(system, reference_configuration(system))
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for side in SIDES:
        c, r = frames[f"{side}/base"][:3, 3], arm_reach(system, side)
        lo, hi = np.minimum(lo, c - r), np.maximum(hi, c + r)
    if points is not None and np.size(points):
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        lo, hi = np.minimum(lo, p.min(axis=0)), np.maximum(hi, p.max(axis=0))
    if system.planar:  # the arms move in a plane z = const: no depth to frame
        z = np.mean([frames[f"{side}/base"][2, 3] for side in SIDES])
        lo[2], hi[2] = z, z
    return lo, hi


@dataclass(frozen=True)
class CameraPlacement:
    """Where meshcat's default camera goes so that the scene fills the view.

    meshcat's camera is ``/Cameras/default/rotated/<object>``: ``/Cameras/default`` is a
    free transform and ``rotated`` turns three.js's y-up into z-up (+90° about x). Its
    orbit controls (three.js r132) always look at the *world* origin, so a translation of
    ``/Cameras/default`` moves the camera without moving the point it looks at. The scene
    is therefore shifted instead: ``/meshcat`` (every coopreach object), ``/Grid`` and
    ``/Axes`` get :attr:`scene_transform`, a translation by −:attr:`centre`, and the
    camera orbits the centre of the framed box.

    Attributes
    ----------
    centre : ndarray, shape (3,)
        The point looked at, world frame [m].
    transform : ndarray, shape (4, 4)
        For ``/Cameras/default`` (identity: the view direction lives in ``position``).
    position : ndarray, shape (3,)
        For the ``position`` property of ``/Cameras/default/rotated/<object>``: the camera's
        offset from the centre in the ``rotated`` frame [m].
    scene_transform : ndarray, shape (4, 4)
        For ``/meshcat``, ``/Grid`` and ``/Axes``.
    """

    centre: Vector
    transform: Matrix
    position: Vector
    scene_transform: Matrix

    @property
    def world_position(self) -> Vector:
        """The camera's position, world frame (before the scene shift) [m]."""
        return self.centre + _Y_TO_Z[:3, :3] @ self.position


def camera_placement(system: DualArm, points: Any = None) -> CameraPlacement:
    """Place the camera so that it frames both arms' reach and ``points`` (M, 3) [m].

    The framed box is :func:`scene_box`. Planar arms are seen from above, looking down −z
    with x to the right and y up; the distance fits the box's x-y extent. Spatial arms are
    seen along :data:`VIEW_DIRECTION_3D`; the distance fits the box's bounding sphere. Both
    use the vertical field of view :data:`FIELD_OF_VIEW_DEG` and assume a window at least
    as wide as high.
    """
    lo, hi = scene_box(system, points)
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * CAMERA_MARGIN
    half_fov = np.radians(FIELD_OF_VIEW_DEG) / 2
    if system.planar:
        offset = np.array([0.0, 0.0, max(half[0], half[1]) / np.tan(half_fov)])
    else:
        direction = np.asarray(VIEW_DIRECTION_3D) / np.linalg.norm(VIEW_DIRECTION_3D)
        offset = direction * np.linalg.norm(half) / np.sin(half_fov)
    shift = np.eye(4)
    shift[:3, 3] = -centre
    return CameraPlacement(centre, np.eye(4), _Y_TO_Z[:3, :3].T @ offset, shift)

