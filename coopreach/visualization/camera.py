"""Where meshcat's camera goes so that both arms' reach (or, in 3-D, their motion) fills the view.

Planar arms are framed by their reach (:func:`scene_box`), seen from above. Spatial arms
are framed by what they occupy over the run: :func:`body_points` bounds every visual
geometry at a few sampled configurations, and :func:`camera_placement` given those points
(``body=``) puts the camera just far enough for them and the target to fit the view.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._checks import Matrix, Vector
from ..system.dual_arm import DualArm
from ._common import _Y_TO_Z, SIDES
from .frames import _kinematics, frame_transforms, reference_configuration

FIELD_OF_VIEW_DEG = 75.0
"""Vertical field of view of meshcat's default camera (``create_camera`` in its index.js)."""
CAMERA_MARGIN = 1.15
"""The framed box is this much larger than the arms' reach, for the links' thickness."""
VIEW_DIRECTION_3D = (1.0, 0.55, 0.45)
"""Direction from the scene centre to the camera for spatial arms (front, right, above)."""
BODY_MARGIN = 1.08
"""A spatial scene framed by its bodies (``body=``) is this much larger than their extent,
so the outermost link does not touch the window's edge."""
FRAMED_ASPECT = 4.0 / 3.0
"""A spatial scene framed by its bodies fits a window at least this much wider than high
(800 × 600; a notebook's iframe is wider still); a narrower one crops its sides."""
BODY_SAMPLES = 12
"""Configurations of a run sampled for :func:`body_points` (the view holds the whole motion)."""

_BOXES: weakref.WeakKeyDictionary[DualArm, list[Matrix]] = weakref.WeakKeyDictionary()


def _local_corners(geometry: Any) -> Matrix:
    """The 8 corners (8, 3) of a visual geometry's bounding box in its own frame [m].

    Meshes (coal BVH models: pinocchio has loaded the vertices, scaled) by their vertices;
    boxes, spheres, cylinders, cones and capsules by their size; anything else is its origin.
    """
    kind = type(geometry).__name__
    if hasattr(geometry, "num_vertices") and geometry.num_vertices > 0:
        v = np.asarray(geometry.vertices(), dtype=float)
        lo, hi = v.min(axis=0), v.max(axis=0)
    elif kind == "Box":
        hi = np.asarray(geometry.halfSide, dtype=float)
        lo = -hi
    elif kind == "Sphere":
        hi = np.full(3, float(geometry.radius))
        lo = -hi
    elif kind in ("Cylinder", "Cone", "Capsule"):
        r, h = float(geometry.radius), float(geometry.halfLength)
        h += r if kind == "Capsule" else 0.0
        hi = np.array([r, r, h])
        lo = -hi
    else:
        lo = hi = np.zeros(3)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                     for z in (lo[2], hi[2])])


def body_points(system: DualArm, qs: Any) -> Matrix:
    """Points (M, 3) bounding both arms' moving visual geometry at every configuration of ``qs``.

    Each geometry's bounding box (its 8 corners, :func:`_local_corners`) is placed where the
    configuration puts it; geometry fixed to the world (a robot's torso, pedestal or head) is
    left out, so the view frames the arms; their base and end frames are always in (and stand
    in for the geometry without a visual model).
    ``qs`` is (K, nq) [rad]; the result is in the world frame [m].
    """
    qs = np.atleast_2d(np.asarray(qs, dtype=float))
    kin = _kinematics(system)
    if system not in _BOXES:
        objs = system.visual_model.geometryObjects if system.visual_model is not None else []
        # what moves: geometry fixed to the world (a torso, a pedestal, a head) is left out
        _BOXES[system] = [_local_corners(g.geometry) if g.parentJoint != 0 else None
                          for g in objs]
    boxes = _BOXES[system]
    out = []
    for q in qs:
        frames = frame_transforms(system, q)
        for path, corners in zip(kin.geometry_paths, boxes, strict=True):
            if corners is None:
                continue
            T = frames[path]
            out.append(corners @ T[:3, :3].T + T[:3, 3])
        out.append(np.array([frames[f"{side}/{name}"][:3, 3] for side in SIDES
                             for name in ("base", "ee")]))
    return np.concatenate(out)


def robot_view(system: DualArm) -> bool:
    """Whether ``system`` gets the robot view: spatial arms drawn from meshes.

    Such arms (Panda, Talos, Baxter) are framed by their geometry over the run
    (:func:`body_points`), coloured by side, on a light backdrop without meshcat's grid;
    arms of primitive shapes (the planar URDFs, also when a carrying scene stands them in
    a vertical plane) keep their URDF colours, the reach framing and meshcat's backdrop.
    """
    if system.planar or system.visual_model is None:
        return False
    return any(getattr(g.geometry, "num_vertices", 0) > 0
               for g in system.visual_model.geometryObjects)


def sampled_configurations(q: Any, count: int = BODY_SAMPLES) -> Matrix:
    """At most ``count`` rows of ``q`` (N, nq), evenly spread, first and last included."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    idx = np.unique(np.linspace(0, len(q) - 1, min(count, len(q))).round().astype(np.intp))
    return q[idx]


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


def camera_placement(system: DualArm, points: Any = None, *, body: Any = None
                     ) -> CameraPlacement:
    """Place the camera so that it frames both arms' reach and ``points`` (M, 3) [m].

    The framed box is :func:`scene_box`. Planar arms are seen from above, looking down −z
    with x to the right and y up; the distance fits the box's x-y extent. Spatial arms are
    seen along :data:`VIEW_DIRECTION_3D`; the distance fits the box's bounding sphere. Both
    use the vertical field of view :data:`FIELD_OF_VIEW_DEG` and assume a window at least
    as wide as high.

    ``body`` (spatial arms only; (K, 3) [m], e.g. :func:`body_points` over a run) frames
    what the arms occupy instead of their reach: the view centres the box of ``body`` and
    ``points`` and stands just far enough for every one of those points, enlarged by
    :data:`BODY_MARGIN` about the centre, to project inside the view (a far tighter view
    than the reach's bounding sphere: the arms fill the picture).
    """
    if body is not None and np.size(body) and not system.planar:
        return _fit_points(np.concatenate([np.asarray(body, dtype=float).reshape(-1, 3)] + (
            [np.asarray(points, dtype=float).reshape(-1, 3)] if points is not None
            and np.size(points) else [])))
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



def _fit_points(p: Matrix) -> CameraPlacement:
    """The placement along :data:`VIEW_DIRECTION_3D` whose view just holds every point of p.

    A point at offset r from the centre, depth ``r·d`` towards the camera (d the unit view
    direction), projects inside a view of half-angle h (vertical; horizontal for a window
    :data:`FRAMED_ASPECT` times as wide) when the camera stands at a distance
    ≥ ``r·d + max(|r·up|, |r·right| / aspect) / tan h``. The centre is then moved (twice)
    to the middle of the points' projection, so the picture is not lopsided.
    """
    d = np.asarray(VIEW_DIRECTION_3D, dtype=float) / np.linalg.norm(VIEW_DIRECTION_3D)
    right = np.cross(-d, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, -d)
    tan_half = np.tan(np.radians(FIELD_OF_VIEW_DEG) / 2)
    centre = 0.5 * (p.min(axis=0) + p.max(axis=0))
    for _ in range(3):
        rel = (p - centre) * BODY_MARGIN
        need = rel @ d + np.maximum(np.abs(rel @ up),
                                    np.abs(rel @ right) / FRAMED_ASPECT) / tan_half
        distance = max(float(np.max(need)), 1e-3)
        depth = distance - rel @ d
        u, v = (rel @ right) / depth, (rel @ up) / depth  # tangents of the view angles
        centre = centre + distance / BODY_MARGIN * (0.5 * (u.min() + u.max()) * right
                                                    + 0.5 * (v.min() + v.max()) * up)
    rel = (p - centre) * BODY_MARGIN
    need = rel @ d + np.maximum(np.abs(rel @ up), np.abs(rel @ right) / FRAMED_ASPECT) / tan_half
    distance = max(float(np.max(need)), 1e-3)
    shift = np.eye(4)
    shift[:3, 3] = -centre
    return CameraPlacement(centre, np.eye(4), _Y_TO_Z[:3, :3].T @ (d * distance), shift)
