"""Drawing a scene into a meshcat visualizer: geometry, triads, target, paths, camera.

(The scenario's cameras, drawn with ``show`` holding ``"camera"``, are
:mod:`~coopreach.visualization.frustums`; the *view*'s camera is meshcat's default one.)

Every function here takes the visualizer (live, or the HTML recorder) as ``vis``.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._checks import Matrix, Vector
from ..camera import CameraRig
from ..system.dual_arm import DualArm
from ._common import _Y_TO_Z, PARTS, SIDES, ViewerInputError, _meshcat
from .camera import camera_placement, scene_box
from .carried import OBJECT_COLOR, OBJECT_PATH, CarriedBody
from .frames import _kinematics, frame_transforms
from .frustums import draw_frustums, frustum_depths, frustum_points
from .motion import path_indices

PATH_COLORS = {"left": 0x1F77B4, "right": 0xFF7F0E}
TARGET_COLOR = 0xD62728


def _mesh_file(mesh_path: str, package_dirs: list[str]) -> str | None:
    if mesh_path.startswith("package://"):
        rel = mesh_path[len("package://"):]
        hits = [os.path.join(d, rel) for d in package_dirs if os.path.isfile(os.path.join(d, rel))]
        return hits[0] if hits else None
    return mesh_path if os.path.isfile(mesh_path) else None


def _shapes(mg: Any, geometry_object: Any, package_dirs: list[str]) -> list[tuple[Any, Matrix]]:
    """Return meshcat geometries and their transforms in the object's frame ([] if none)."""
    g, kind = geometry_object.geometry, type(geometry_object.geometry).__name__
    if kind == "Box":
        return [(mg.Box((2.0 * np.asarray(g.halfSide)).tolist()), np.eye(4))]
    if kind == "Sphere":
        return [(mg.Sphere(float(g.radius)), np.eye(4))]
    if kind == "Cylinder":
        return [(mg.Cylinder(2.0 * g.halfLength, float(g.radius)), _Y_TO_Z)]
    if kind == "Cone":  # apex at +z (coal's convention)
        return [(mg.Cylinder(2.0 * g.halfLength, radiusTop=0.0, radiusBottom=float(g.radius)),
                 _Y_TO_Z)]
    if kind == "Capsule":
        caps = [np.eye(4), np.eye(4)]
        caps[0][2, 3], caps[1][2, 3] = g.halfLength, -g.halfLength
        return [(mg.Cylinder(2.0 * g.halfLength, float(g.radius)), _Y_TO_Z),
                *[(mg.Sphere(float(g.radius)), T) for T in caps]]
    path = _mesh_file(geometry_object.meshPath, package_dirs)
    loaders = {".stl": mg.StlMeshGeometry, ".dae": mg.DaeMeshGeometry, ".obj": mg.ObjMeshGeometry}
    suffix = Path(path).suffix.lower() if path else ""
    if suffix in loaders:
        return [(loaders[suffix].from_file(path),
                 np.diag([*np.asarray(geometry_object.meshScale, dtype=float), 1.0]))]
    return []


def _color(rgba: Any) -> int:
    r, g, b = (int(round(255 * float(np.clip(c, 0.0, 1.0)))) for c in rgba[:3])
    return (r << 16) | (g << 8) | b


def _draw_scene(vis: Any, system: DualArm, q: Vector, *, show: Collection[str] = PARTS,
                x_d: Any = None, paths: tuple[Any, Any] | None = None,
                colors: Mapping[str, Any] | None = None, points: Any = None,
                carried: CarriedBody | None = None, carried_at: Matrix | None = None,
                camera: CameraRig | None = None) -> None:
    """Send the objects, their placement at ``q`` and the camera to ``vis``.

    ``carried`` (a carrying run's object) is drawn at ``carried_at`` (4, 4), by default its
    first placement. ``camera`` (a scenario's rig) is drawn as frustums at the target's
    depth, true and as calibrated, and framed with the rest.
    """
    mg = _meshcat().geometry
    unknown = set(show) - set(PARTS)
    if unknown:
        raise ViewerInputError(f"cannot show {sorted(unknown)}; the parts are {list(PARTS)}")
    kin = _kinematics(system)
    frames = frame_transforms(system, q)
    lo, hi = scene_box(system)
    scale = max(float(np.max(hi - lo)), 0.1)  # [m], sizes the triads and the target
    if "robot" in show and system.visual_model is not None:
        for path, g in zip(kin.geometry_paths, system.visual_model.geometryObjects, strict=True):
            shapes = _shapes(mg, g, system.package_dirs)
            if not shapes:
                warnings.warn(f"geometry {g.name!r} ({type(g.geometry).__name__}, "
                              f"{g.meshPath!r}) cannot be drawn; skipped", stacklevel=3)
                continue
            side = path.split("/")[1]
            rgba = np.asarray((colors or {}).get(side, g.meshColor), dtype=float)
            material = mg.MeshPhongMaterial(color=_color(rgba), opacity=float(rgba[3]))
            for i, (shape, T) in enumerate(shapes):
                node = vis[path][f"shape_{i}"]
                node.set_object(shape, material)
                if not np.allclose(T, np.eye(4)):
                    node.set_transform(T)
            vis[path].set_transform(frames[path])
    if "frames" in show:
        for side in SIDES:
            for name, length in (("base", 0.15 * scale), ("ee", 0.08 * scale)):
                vis[f"{side}/{name}"].set_object(mg.triad(length))
                vis[f"{side}/{name}"].set_transform(frames[f"{side}/{name}"])
    if "target" in show and x_d is not None:
        _draw_target(vis, x_d, 0.012 * scale)
    if "paths" in show and paths is not None:
        _draw_paths(vis, *paths)
    if "object" in show and carried is not None:
        _draw_carried(vis, carried, carried.placements[0] if carried_at is None else carried_at)
    if "camera" in show and camera is not None:
        centre = 0.5 * (lo + hi)
        depths = frustum_depths(camera, None if x_d is None else np.asarray(x_d), centre)
        draw_frustums(vis, camera, depths)
        seen = frustum_points(camera, depths)
        points = seen if points is None or not np.size(points) else np.vstack(
            [np.asarray(points, dtype=float).reshape(-1, 3), seen])
    view = camera_placement(system, points)
    for root in ("/meshcat", "/Grid", "/Axes"):
        vis[root].set_transform(view.scene_transform)
    vis["/Cameras/default"].set_transform(view.transform)
    vis["/Cameras/default/rotated/<object>"].set_property("position", view.position.tolist())


def _draw_target(vis: Any, x_d: Any, radius: float) -> None:
    mg = _meshcat().geometry
    vis["target"].set_object(mg.Sphere(radius), mg.MeshPhongMaterial(color=TARGET_COLOR))
    T = np.eye(4)
    T[:3, 3] = x_d
    vis["target"].set_transform(T)


def _draw_carried(vis: Any, carried: CarriedBody, placement: Matrix) -> None:
    mg = _meshcat().geometry
    vis[OBJECT_PATH]["shape"].set_object(carried.geometry(mg),
                                         mg.MeshPhongMaterial(color=OBJECT_COLOR))
    vis[OBJECT_PATH].set_transform(np.asarray(placement, dtype=float))


def _draw_paths(vis: Any, x_left: Any, x_right: Any) -> None:
    mg = _meshcat().geometry
    for side, x in zip(SIDES, (x_left, x_right), strict=True):
        x = np.asarray(x, dtype=np.float32).reshape(-1, 3)
        x = x[path_indices(len(x))]  # at most MAX_PATH_POINTS
        if len(x) >= 2:
            vis[f"{side}/path"].set_object(mg.Line(mg.PointsGeometry(x.T.copy()),
                                                   mg.LineBasicMaterial(color=PATH_COLORS[side])))

