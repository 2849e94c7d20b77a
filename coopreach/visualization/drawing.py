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
from ..plotting.figures import ARM_COLORS
from ..system.dual_arm import DualArm
from ._common import _Y_TO_Z, PARTS, SIDES, ViewerInputError, _meshcat
from .camera import body_points, camera_placement, robot_view, scene_box
from .carried import OBJECT_COLOR, OBJECT_PATH, CarriedBody
from .frames import _kinematics, frame_transforms
from .frustums import draw_frustums, frustum_depths, frustum_points
from .motion import path_indices

_TABLEAU = {"tab:blue": 0x1F77B4, "tab:orange": 0xFF7F0E, "tab:green": 0x2CA02C,
            "tab:red": 0xD62728, "tab:purple": 0x9467BD, "tab:brown": 0x8C564B}
"""matplotlib's tableau colours as 0xRRGGBB (the viewer does not import matplotlib)."""
PATH_COLORS = {side: _TABLEAU[ARM_COLORS[side]] for side in SIDES}
"""Each arm's colour in the plots (:data:`coopreach.plotting.ARM_COLORS`): blue left, orange
right; the end-point paths, and the links of robots drawn from meshes, are drawn in it."""
ARM_RGBA = {side: np.array([((c >> 16) & 255) / 255, ((c >> 8) & 255) / 255, (c & 255) / 255,
                            1.0]) for side, c in PATH_COLORS.items()}
"""The links' colour per side in the robot view (:func:`~.camera.robot_view`; arms of
primitive shapes keep their URDF's grey)."""
TARGET_COLOR = 0xD62728
BACKGROUND_3D = ((0.97, 0.97, 0.98), (0.80, 0.82, 0.86))
"""Top and bottom colours of a spatial scene's backdrop: light greys, against which the blue
and orange arms stand out (meshcat's default sky blue hides the blue arm)."""
TARGET_TOLERANCE_M = 0.02
"""Radius of the translucent sphere about the target [m]: an end point inside it is within
2 cm, which reads at a glance at the scale of a robot arm (the solid core marks x_d)."""
TARGET_TOLERANCE_OPACITY = 0.3
PATH_TUBE_RADIUS = 0.003
"""Radius of the end-point path tubes as a fraction of the scene's size (3 mm on a 1 m
scene: about 3 pixels wide in an 800 × 600 view; WebGL draws meshcat's lines 1 px wide)."""
PATH_TUBE_SIDES = 6
PATH_TUBE_POINTS = 600
"""Most points along a path tube (the paths' lines keep up to MAX_PATH_POINTS)."""
_MESHES: dict[tuple[str, tuple[float, ...]], tuple[np.ndarray, np.ndarray]] = {}
"""Triangle meshes (vertices float32, faces uint32) by mesh file and scale, read once."""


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
    if hasattr(g, "num_vertices") and g.num_vertices > 0 and g.num_tris > 0:
        return [(mg.TriangularMeshGeometry(*_triangles(geometry_object)), np.eye(4))]
    path = _mesh_file(geometry_object.meshPath, package_dirs)
    loaders = {".stl": mg.StlMeshGeometry, ".dae": mg.DaeMeshGeometry, ".obj": mg.ObjMeshGeometry}
    suffix = Path(path).suffix.lower() if path else ""
    if suffix in loaders:
        return [(loaders[suffix].from_file(path),
                 np.diag([*np.asarray(geometry_object.meshScale, dtype=float), 1.0]))]
    return []


def _triangles(geometry_object: Any) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) float32 and faces (F, 3) uint32 of a mesh pinocchio has loaded.

    coal's BVH model holds the vertices already scaled by ``meshScale``, so the mesh is
    drawn with an identity transform; a mirroring scale (negative determinant) reverses each
    face so that its normal still points out. Sending these arrays (binary float32 and
    uint32, 24 bytes a vertex and face pair) instead of the mesh file (Collada text) is what
    keeps a Panda page small; three.js computes the normals.
    """
    scale = tuple(float(c) for c in np.asarray(geometry_object.meshScale).ravel())
    key = (str(geometry_object.meshPath), scale)
    if key not in _MESHES:
        g = geometry_object.geometry
        v = np.asarray(g.vertices(), dtype=np.float32)
        f = np.array([[t[0], t[1], t[2]] for t in (g.tri_indices(i) for i in range(g.num_tris))],
                     dtype=np.uint32)
        if np.prod(np.sign(scale)) < 0:
            f = f[:, ::-1].copy()
        _MESHES[key] = (v, f)
    return _MESHES[key]


def _color(rgba: Any) -> int:
    r, g, b = (int(round(255 * float(np.clip(c, 0.0, 1.0)))) for c in rgba[:3])
    return (r << 16) | (g << 8) | b


def _draw_scene(vis: Any, system: DualArm, q: Vector, *, show: Collection[str] = PARTS,
                x_d: Any = None, paths: tuple[Any, Any] | None = None,
                colors: Mapping[str, Any] | None = None, points: Any = None,
                carried: CarriedBody | None = None, carried_at: Matrix | None = None,
                camera: CameraRig | None = None, framed_qs: Any = None) -> None:
    """Send the objects, their placement at ``q`` and the camera to ``vis``.

    ``carried`` (a carrying run's object) is drawn at ``carried_at`` (4, 4), by default its
    first placement. ``camera`` (a scenario's rig) is drawn as frustums at the target's
    depth, true and as calibrated, and framed with the rest. Robots drawn from meshes
    (:func:`~.camera.robot_view`) are framed by their geometry at ``framed_qs`` (K, nq)
    (default: ``q`` alone; a replay passes a few configurations of its run) with
    ``points``, and drawn in their side's colour (:data:`ARM_RGBA`) unless ``colors`` says
    otherwise; other arms are framed by their reach.
    """
    mg = _meshcat().geometry
    unknown = set(show) - set(PARTS)
    if unknown:
        raise ViewerInputError(f"cannot show {sorted(unknown)}; the parts are {list(PARTS)}")
    kin = _kinematics(system)
    frames = frame_transforms(system, q)
    robot = robot_view(system)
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
            default = ARM_RGBA.get(side, g.meshColor) if robot else g.meshColor
            rgba = np.asarray((colors or {}).get(side, default), dtype=float)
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
        _draw_paths(vis, *paths, tube_radius=PATH_TUBE_RADIUS * scale)
    if "object" in show and carried is not None:
        _draw_carried(vis, carried, carried.placements[0] if carried_at is None else carried_at)
    if "camera" in show and camera is not None:
        centre = 0.5 * (lo + hi)
        depths = frustum_depths(camera, None if x_d is None else np.asarray(x_d), centre)
        draw_frustums(vis, camera, depths)
        seen = frustum_points(camera, depths)
        points = seen if points is None or not np.size(points) else np.vstack(
            [np.asarray(points, dtype=float).reshape(-1, 3), seen])
    body = body_points(system, q if framed_qs is None else framed_qs) if robot else None
    view = camera_placement(system, points, body=body)
    for root in ("/meshcat", "/Grid", "/Axes"):
        vis[root].set_transform(view.scene_transform)
    if robot:  # coloured arms on a light backdrop (the primitive arms' view keeps its own)
        vis["/Grid"].set_property("visible", False)  # a 20 m grid: a wall of lines in 3-D
        vis["/Axes"].set_property("visible", "frames" in show)
        for key, rgb in (("top_color", BACKGROUND_3D[0]), ("bottom_color", BACKGROUND_3D[1])):
            vis["/Background"].set_property(key, list(rgb))
    vis["/Cameras/default"].set_transform(view.transform)
    vis["/Cameras/default/rotated/<object>"].set_property("position", view.position.tolist())


def _draw_target(vis: Any, x_d: Any, radius: float) -> None:
    """Draw the target: a solid red sphere of ``radius`` [m] in a translucent one.

    The translucent sphere (``target/tolerance``) has radius :data:`TARGET_TOLERANCE_M`.
    """
    mg = _meshcat().geometry
    vis["target"].set_object(mg.Sphere(radius), mg.MeshPhongMaterial(color=TARGET_COLOR))
    vis["target"]["tolerance"].set_object(
        mg.Sphere(max(TARGET_TOLERANCE_M, 1.5 * radius)),
        mg.MeshPhongMaterial(color=TARGET_COLOR, opacity=TARGET_TOLERANCE_OPACITY,
                             transparent=True, depthWrite=False))
    T = np.eye(4)
    T[:3, 3] = x_d
    vis["target"].set_transform(T)


def _draw_carried(vis: Any, carried: CarriedBody, placement: Matrix) -> None:
    mg = _meshcat().geometry
    vis[OBJECT_PATH]["shape"].set_object(carried.geometry(mg),
                                         mg.MeshPhongMaterial(color=OBJECT_COLOR))
    vis[OBJECT_PATH].set_transform(np.asarray(placement, dtype=float))


def _draw_paths(vis: Any, x_left: Any, x_right: Any, tube_radius: float | None = None) -> None:
    """Draw each arm's end-point path as a line and, with ``tube_radius`` [m], a tube.

    The line is ``<side>/path``, the tube of that radius around it ``<side>/path_tube``:
    WebGL draws lines 1 px wide whatever their ``linewidth``, so the tube is what makes the
    path visible.
    """
    mg = _meshcat().geometry
    for side, x in zip(SIDES, (x_left, x_right), strict=True):
        x = np.asarray(x, dtype=np.float32).reshape(-1, 3)
        x = x[path_indices(len(x))]  # at most MAX_PATH_POINTS
        if len(x) >= 2:
            vis[f"{side}/path"].set_object(mg.Line(mg.PointsGeometry(x.T.copy()),
                                                   mg.LineBasicMaterial(color=PATH_COLORS[side])))
        tube = None if tube_radius is None else path_tube(x, tube_radius)
        if tube is not None:
            vis[f"{side}/path_tube"].set_object(mg.TriangularMeshGeometry(*tube),
                                                mg.MeshLambertMaterial(color=PATH_COLORS[side]))


def path_tube(x: Any, radius: float, sides: int = PATH_TUBE_SIDES,
              max_points: int = PATH_TUBE_POINTS) -> tuple[np.ndarray, np.ndarray] | None:
    """Vertices (V, 3) and faces (F, 3) of a tube of ``radius`` [m] along the polyline x.

    Points closer than ``radius / 2`` to the last kept one are dropped (a settled arm's
    tail adds nothing), then at most ``max_points`` are kept, evenly, the last included.
    ``None`` when fewer than two points remain (an arm that did not move).
    """
    x = np.asarray(x, dtype=float).reshape(-1, 3)
    if len(x) < 2 or not np.all(np.isfinite(x)):
        return None
    keep = [0]
    for i in range(1, len(x)):  # the paths are at most MAX_PATH_POINTS long
        if np.linalg.norm(x[i] - x[keep[-1]]) >= 0.5 * radius:
            keep.append(i)
    x = x[keep]
    if len(x) < 2:
        return None
    if len(x) > max_points:
        x = x[np.unique(np.linspace(0, len(x) - 1, max_points).round().astype(np.intp))]
    tangent = np.gradient(x, axis=0)
    step = np.diff(x, axis=0)  # ≥ radius / 2 long: a fallback where the path turns back
    flat = np.linalg.norm(tangent, axis=1) < 1e-3 * radius
    tangent[flat] = np.vstack([step, step[-1:]])[flat]
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.empty_like(x)  # parallel transport: no twist along the tube
    ref = np.array([0.0, 0.0, 1.0]) if abs(tangent[0, 2]) < 0.9 else np.array([1.0, 0, 0])
    n = np.cross(tangent[0], ref)
    for i, t in enumerate(tangent):
        n = n - (n @ t) * t
        norm = np.linalg.norm(n)
        if norm < 1e-9:  # a reversal: start a fresh normal
            n = np.cross(t, ref if abs(t @ ref) < 0.9 else np.array([0.0, 1.0, 0.0]))
            norm = np.linalg.norm(n)
        n = n / norm
        normal[i] = n
    binormal = np.cross(tangent, normal)
    angle = 2 * np.pi * np.arange(sides) / sides
    ring = (np.cos(angle)[None, :, None] * normal[:, None, :]
            + np.sin(angle)[None, :, None] * binormal[:, None, :])
    vertices = (x[:, None, :] + radius * ring).reshape(-1, 3).astype(np.float32)
    i = np.arange(len(x) - 1)[:, None] * sides
    j = np.arange(sides)[None, :]
    a, b = i + j, i + (j + 1) % sides
    c, d = a + sides, b + sides
    faces = np.concatenate([np.stack([a, b, d], -1), np.stack([a, d, c], -1)]).reshape(-1, 3)
    return vertices, faces.astype(np.uint32)

