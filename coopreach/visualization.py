"""Optional meshcat viewer of a dual arm: live display, replay, and self-contained HTML.

The scene is a pure function of the stacked configuration: :func:`frame_transforms` maps
``q`` to the 4×4 world transform of every meshcat path (tested without a browser), and
every way of showing it (a live :class:`Viewer`, :class:`LiveView` during a simulation,
:func:`export_html`, :func:`notebook_html`) sends those transforms through meshcat's path
tree, e.g. ``vis["robot/left/link1_0"]``. meshcat is imported only inside the functions
that draw; without it they raise :class:`~coopreach.exceptions.OptionalDependencyError`
naming ``pip install "coopreach[viz]"`` and the rest of coopreach is unaffected.

Nothing here needs the network: the HTML inlines meshcat's own ``main.min.js`` and the
live server listens on 127.0.0.1 only.
"""

from __future__ import annotations

import atexit
import base64
import html as html_lib
import importlib
import os
import subprocess
import sys
import tempfile
import time
import warnings
import weakref
from collections.abc import Collection, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ._checks import Matrix, Vector, check_positive_float
from ._io import atomic_write
from .dual_arm import LEFT_PREFIX, RIGHT_PREFIX, DualArm
from .exceptions import CoopreachError, DimensionError, OptionalDependencyError, ScenarioError

VIZ_INSTALL = 'pip install "coopreach[viz]"'
LOCALHOST = "127.0.0.1"
SIDES = ("left", "right")
PARTS = ("robot", "target", "paths", "frames")
"""What a scene can show: arm geometry, target sphere, end-point paths, base/end triads."""
PATH_COLORS = {"left": 0x1F77B4, "right": 0xFF7F0E}
TARGET_COLOR = 0xD62728
FIELD_OF_VIEW_DEG = 75.0
"""Vertical field of view of meshcat's default camera (``create_camera`` in its index.js)."""
CAMERA_MARGIN = 1.15
"""The framed box is this much larger than the arms' reach, for the links' thickness."""
VIEW_DIRECTION_3D = (1.0, 0.55, 0.45)
"""Direction from the scene centre to the camera for spatial arms (front, right, above)."""
_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
"""Rotation about x by +90°: three.js cylinders lie along y, URDF cylinders along z."""


class ViewerInputError(CoopreachError, ValueError):
    """A viewer argument is invalid: an unknown part to show, or a missing system.

    (Kept here rather than in :mod:`coopreach.exceptions` while the viewer is the only user.)
    """


def _meshcat() -> Any:
    """Import meshcat and the submodules used here, or raise OptionalDependencyError."""
    try:
        import meshcat
        import meshcat.animation
        import meshcat.geometry
    except ImportError as exc:
        raise OptionalDependencyError(
            f"the coopreach viewer needs meshcat, which could not be imported ({exc}); "
            f"install it with: {VIZ_INSTALL}"
        ) from None
    return meshcat


# ---- the scene as (path, 4x4) frames ---------------------------------------------------
@dataclass
class _Kinematics:
    data: pin.Data
    geometry_data: Any
    geometry_paths: list[str]
    dynamic: frozenset[str]


_CACHE: weakref.WeakKeyDictionary[DualArm, _Kinematics] = weakref.WeakKeyDictionary()


def _side_of_joint(system: DualArm, joint: int) -> str:
    if joint > 0:
        iq = system.model.idx_qs[joint]
        for side, sl in zip(SIDES, system.q_slices, strict=True):
            if sl.start <= iq < sl.stop:
                return side
    return "body"


def _kinematics(system: DualArm) -> _Kinematics:
    if system not in _CACHE:
        paths: list[str] = []
        dynamic = {f"{side}/ee" for side in SIDES}
        gdata = None
        if system.visual_model is not None:
            gdata = pin.GeometryData(system.visual_model)
            for g in system.visual_model.geometryObjects:
                # The folder is the arm the part belongs to: by the name prefix of
                # DualArm.from_arms, else by the joint that moves it ("body": none).
                moved_by = _side_of_joint(system, g.parentJoint)
                side, name = moved_by, g.name
                for prefix_side, prefix in zip(SIDES, (LEFT_PREFIX, RIGHT_PREFIX), strict=True):
                    if name.startswith(prefix):
                        side, name = prefix_side, name[len(prefix):]
                path = base = f"robot/{side}/{name.replace('/', '_')}"
                while path in paths:
                    path = f"{base}_{len(paths)}"
                paths.append(path)
                if moved_by != "body":
                    dynamic.add(path)
        _CACHE[system] = _Kinematics(system.model.createData(), gdata, paths, frozenset(dynamic))
    return _CACHE[system]


def _first_joint(system: DualArm, side: str) -> int:
    start = system.q_slices[SIDES.index(side)].start
    return next(j for j in range(1, system.model.njoints) if system.model.idx_qs[j] == start)


def frame_transforms(system: DualArm, q: Any) -> dict[str, Matrix]:
    """World transform of every meshcat path of the scene at the stacked configuration q.

    Parameters
    ----------
    system : DualArm
        The two arms; geometry paths exist only when ``system.visual_model`` is set.
    q : ndarray, shape (nq,)
        Stacked configuration in the combined model's order [rad].

    Returns
    -------
    dict of str to ndarray, shape (4, 4)
        Paths relative to meshcat's root ``/meshcat``: ``robot/<side>/<geometry>`` for each
        visual geometry object (its placement ``oMg`` from ``pin.updateGeometryPlacements``;
        side is ``left``, ``right`` or ``body`` for parts fixed to the world),
        ``<side>/base`` (the arm's first joint frame at zero angle) and ``<side>/ee`` (the
        end-point frame). Translations in metres, world frame.
    """
    q = system.check_q(q)
    kin = _kinematics(system)
    model, data = system.model, kin.data
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    out: dict[str, Matrix] = {}
    if system.visual_model is not None:
        pin.updateGeometryPlacements(model, data, system.visual_model, kin.geometry_data)
        for path, placement in zip(kin.geometry_paths, kin.geometry_data.oMg, strict=True):
            out[path] = placement.homogeneous.copy()
    for side, fid in zip(SIDES, system.ee_frame_ids, strict=True):
        j = _first_joint(system, side)
        base = data.oMi[model.parents[j]] * model.jointPlacements[j]
        out[f"{side}/base"] = base.homogeneous.copy()
        out[f"{side}/ee"] = data.oMf[fid].homogeneous.copy()
    return out


def reference_configuration(system: DualArm) -> Vector:
    """Return the stacked reference posture of both arms (SRDF or neutral) [rad]."""
    return system.join(system.left.robot.q_reference, system.right.robot.q_reference, "q")


# ---- trajectories ----------------------------------------------------------------------
@dataclass(frozen=True)
class Motion:
    """A trajectory as the viewer needs it.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times [s], non-decreasing.
    q : ndarray, shape (N, nq)
        Stacked configurations [rad].
    x_left, x_right : ndarray, shape (N, 3)
        End points, world frame [m] (planar ones get the end point's z from the model).
    x_d : ndarray, shape (3,) or None
        Target, world frame [m]; ``None`` when the trajectory has none (NaN).
    """

    t: Vector
    q: Matrix
    x_left: Matrix
    x_right: Matrix
    x_d: Vector | None

    def sample(self, model: pin.Model, t: float) -> Vector:
        """q(t) interpolated on the configuration manifold (``pin.interpolate``)."""
        i = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 1))
        if i == len(self.t) - 1 or self.t[i + 1] <= self.t[i]:
            return self.q[i].copy()
        alpha = float(np.clip((t - self.t[i]) / (self.t[i + 1] - self.t[i]), 0.0, 1.0))
        return pin.interpolate(model, self.q[i], self.q[i + 1], alpha)

    def frames(self, model: pin.Model, fps: float, speed: float) -> Iterator[tuple[float, Vector]]:
        """(playback time [s], q) at ``fps`` frames per second of playback, ``speed`` × real."""
        duration = float(self.t[-1] - self.t[0]) / speed
        for i in range(int(np.floor(duration * fps + 1e-9)) + 1):
            yield i / fps, self.sample(model, float(self.t[0]) + speed * i / fps)


def resolve_system(name: str) -> DualArm:
    """Return the system of the registered scenario ``name`` (``scenarios.get``)."""
    try:
        scenarios = importlib.import_module("coopreach.scenarios")
    except ImportError:
        raise ScenarioError(
            f"cannot resolve scenario {name!r}: coopreach.scenarios is not available; "
            "pass the system explicitly"
        ) from None
    return scenarios.get(name).system


def as_motion(system: DualArm | None, trajectory: Any) -> tuple[DualArm, Motion]:
    """Return the system and the :class:`Motion` of a trajectory or a ``.npz`` path.

    A trajectory object has ``t`` (N,), ``q`` (N, nq) (or ``q_left``/``q_right``), and
    optionally ``x_left``, ``x_right`` (N, k) and ``x_d`` (k,). A ``.npz`` file holds ``t``,
    ``q_left``, ``q_right``, ``x_left``, ``x_right``, ``x_d`` and ``scenario``; when
    ``system`` is ``None`` the scenario's system is used (:func:`resolve_system`).
    """
    if isinstance(trajectory, (str, os.PathLike)):
        with np.load(Path(trajectory), allow_pickle=False) as npz:
            fields = {k: npz[k] for k in npz.files}
        if system is None:
            if "scenario" not in fields or not str(fields["scenario"]):
                raise ScenarioError(f"{os.fspath(trajectory)!r} names no scenario; pass system=")
            system = resolve_system(str(fields["scenario"]))
        get = fields.get
    else:
        if system is None:
            raise ViewerInputError(
                f"cannot tell which arms produced {type(trajectory).__name__!r}: only a "
                "trajectory .npz file names its scenario; pass the system explicitly")
        def get(key: str, default: Any = None) -> Any:  # noqa: E306
            return getattr(trajectory, key, default)
    t = np.asarray(get("t"), dtype=float)
    q = get("q")
    if q is None or np.size(q) == 0:
        q_left, q_right = np.asarray(get("q_left")), np.asarray(get("q_right"))
        q = np.empty((len(t), system.nq))
        q[:, system.q_slices[0]], q[:, system.q_slices[1]] = q_left, q_right
    q = np.asarray(q, dtype=float)
    if t.ndim != 1 or len(t) == 0 or q.shape != (len(t), system.nq):
        raise DimensionError(
            f"trajectory has t of shape {t.shape} and q of shape {q.shape}; expected (N,) and "
            f"(N, {system.nq}) = (N, nq_left + nq_right of {system.model.name!r})"
        )
    ends = [frame_transforms(system, q[0])[f"{side}/ee"][:3, 3] for side in SIDES]
    x = []
    for side, end in zip(SIDES, ends, strict=True):
        xs = get(f"x_{side}")
        xs = np.asarray(xs, dtype=float) if xs is not None else np.empty((len(t), 0))
        if xs.shape != (len(t), system.task_dim):
            xs = np.array([frame_transforms(system, qi)[f"{side}/ee"][:3, 3] for qi in q])
        x.append(_pad_z(xs, end[2]))
    x_d = get("x_d")
    x_d = None if x_d is None or not np.all(np.isfinite(x_d)) else _pad_z(
        np.asarray(x_d, dtype=float), 0.5 * (ends[0][2] + ends[1][2]))
    return system, Motion(t, q, x[0], x[1], x_d)


def _pad_z(x: Any, z: float) -> Any:
    """Planar points (…, 2) get the given z [m]; spatial ones pass through."""
    if x.shape[-1] == 3:
        return x
    return np.concatenate([x, np.full(x.shape[:-1] + (1,), z)], axis=-1)


# ---- camera ----------------------------------------------------------------------------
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


# ---- drawing ---------------------------------------------------------------------------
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
                colors: Mapping[str, Any] | None = None, points: Any = None) -> None:
    """Send the objects, their placement at ``q`` and the camera to ``vis``."""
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
    camera = camera_placement(system, points)
    for root in ("/meshcat", "/Grid", "/Axes"):
        vis[root].set_transform(camera.scene_transform)
    vis["/Cameras/default"].set_transform(camera.transform)
    vis["/Cameras/default/rotated/<object>"].set_property("position", camera.position.tolist())


def _draw_target(vis: Any, x_d: Any, radius: float) -> None:
    mg = _meshcat().geometry
    vis["target"].set_object(mg.Sphere(radius), mg.MeshPhongMaterial(color=TARGET_COLOR))
    T = np.eye(4)
    T[:3, 3] = x_d
    vis["target"].set_transform(T)


def _draw_paths(vis: Any, x_left: Any, x_right: Any) -> None:
    mg = _meshcat().geometry
    for side, x in zip(SIDES, (x_left, x_right), strict=True):
        x = np.asarray(x, dtype=np.float32).reshape(-1, 3)
        if len(x) >= 2:
            vis[f"{side}/path"].set_object(mg.Line(mg.PointsGeometry(x.T.copy()),
                                                   mg.LineBasicMaterial(color=PATH_COLORS[side])))


# ---- static HTML -----------------------------------------------------------------------
class _SceneRecorder:
    """A stand-in for meshcat's ``ViewerWindow`` that records the scene instead of sending it.

    It keeps the scene tree as meshcat's server does and renders it as meshcat's static
    page, with ``main.min.js`` inlined.
    """

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()
        self.animation: bytes | None = None

    def send(self, command: Any) -> None:
        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        packed = umsgpack.packb(data)
        if data["type"] == "set_animation":
            self.animation = packed
            return
        path = [p for p in data["path"].split("/") if p]
        if data["type"] == "delete":
            if path:
                find_node(self.tree, path[:-1]).pop(path[-1], None)
            else:
                self.tree = SceneTree()
            return
        node = find_node(self.tree, path)
        if data["type"] == "set_object":
            node.object, node.properties = packed, []
        elif data["type"] == "set_transform":
            node.transform = packed
        elif data["type"] == "set_property":
            node.properties.append(packed)

    def get_scene(self) -> str:
        from meshcat.servers.tree import walk

        blobs: list[bytes] = []
        for node in walk(self.tree):
            blobs += [b for b in (node.object, *node.properties, node.transform) if b]
        if self.animation is not None:
            blobs.append(self.animation)
        commands = ",\n".join(f'"{base64.b64encode(b).decode("ascii")}"' for b in blobs)
        js = Path(_meshcat().__file__).parent / "viewer" / "dist" / "main.min.js"
        return _PAGE.format(mainminjs=js.read_text(encoding="utf-8"), commands=commands)


_PAGE = """<!DOCTYPE html>
<html>
  <head> <meta charset=utf-8> <title>coopreach · MeshCat</title> </head>
  <body>
    <div id="meshcat-pane"></div>
    <script>
{mainminjs}
    </script>
    <script>
      var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
      [{commands}].forEach(function (b64) {{
        var bytes = Uint8Array.from(atob(b64), function (c) {{ return c.charCodeAt(0); }});
        viewer.handle_command_bytearray(bytes);
      }});
      window.coopreachSceneLoaded = true;
    </script>
    <style>
      body {{ margin: 0; }}
      #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
    </style>
  </body>
</html>
"""


def scene_html(system: DualArm | None, trajectory: Any, fps: float = 30.0, *,
               speed: float = 1.0, show: Collection[str] = PARTS,
               colors: Mapping[str, Any] | None = None) -> str:
    """Return the self-contained HTML page of :func:`export_html` as a string."""
    meshcat = _meshcat()
    fps = check_positive_float(fps, "fps")
    speed = check_positive_float(speed, "speed")
    system, motion = as_motion(system, trajectory)
    recorder = _SceneRecorder()
    vis = meshcat.Visualizer(window=recorder)
    points = [motion.x_left, motion.x_right] + ([motion.x_d[None]] if motion.x_d is not None
                                                else [])
    _draw_scene(vis, system, motion.q[0], show=show, x_d=motion.x_d,
                paths=(motion.x_left, motion.x_right), colors=colors,
                points=np.concatenate(points))
    if {"robot", "frames"} & set(show):
        kin = _kinematics(system)
        animation = meshcat.animation.Animation(default_framerate=fps)
        for i, (_, q) in enumerate(motion.frames(system.model, fps, speed)):
            with animation.at_frame(vis, i) as frame:
                for path, T in frame_transforms(system, q).items():
                    drawn = path.startswith("robot/") if "robot" in show else False
                    drawn |= path.endswith("/ee") and "frames" in show
                    if path in kin.dynamic and drawn:
                        frame[path].set_transform(T)
        vis.set_animation(animation, play=True, repetitions=1)
    return recorder.get_scene()


def export_html(system: DualArm | None, trajectory: Any, path: str | os.PathLike[str],
                fps: float = 30.0, *, speed: float = 1.0, show: Collection[str] = PARTS,
                colors: Mapping[str, Any] | None = None) -> Path:
    """Write a self-contained HTML replay of ``trajectory`` (opens offline); return its path.

    Parameters
    ----------
    system : DualArm or None
        The arms; ``None`` resolves the ``scenario`` named in a ``.npz`` file.
    trajectory : object or path
        See :func:`as_motion`.
    path : path
        The ``.html`` file, written atomically (temporary sibling, then ``os.replace``).
    fps : float
        Animation frames per second of playback [1/s].
    speed : float
        Playback speed; 1 is real time, 2 twice as fast.
    show : collection of str
        Parts of :data:`PARTS` to draw; ``()`` gives an empty scene with the same camera.
    colors : mapping of str to rgba, optional
        Colour per side (``"left"``, ``"right"``, ``"body"``); ``None`` keeps the URDF's.
    """
    text = scene_html(system, trajectory, fps, speed=speed, show=show, colors=colors)
    path = Path(path)
    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))
    return path


def notebook_html(system: DualArm | None, trajectory: Any, fps: float = 30.0, *,
                  height: int = 400, **kwargs: Any) -> str:
    """Return an ``<iframe srcdoc=...>`` snippet of :func:`scene_html` for a notebook.

    Show it with ``IPython.display.HTML(notebook_html(...))``; no server is needed.
    """
    page = html_lib.escape(scene_html(system, trajectory, fps, **kwargs), quote=True)
    return (f'<iframe srcdoc="{page}" style="width: 100%; height: {int(height)}px; '
            'border: none"></iframe>')


# ---- live viewer -----------------------------------------------------------------------
_SERVER_CODE = """
import sys
from meshcat.servers.zmqserver import ZMQWebSocketBridge
host = sys.argv[1]
class LocalBridge(ZMQWebSocketBridge):
    def make_app(self):
        app = super().make_app()
        listen = app.listen
        app.listen = lambda port, **kw: listen(port, address=host, **kw)
        return app
bridge = LocalBridge(host=host)
print("zmq_url=" + bridge.zmq_url, flush=True)
print("web_url=" + bridge.web_url, flush=True)
bridge.run()
"""
"""meshcat's server with both sockets bound to ``host``: meshcat binds ZeroMQ to
127.0.0.1 but its web server (tornado ``listen(port)``) to every interface."""


class LocalServer:
    """A meshcat server subprocess that listens on 127.0.0.1 only.

    Attributes
    ----------
    zmq_url, web_url : str
        Where Python sends commands and where a browser opens the viewer.
    """

    def __init__(self, timeout: float = 20.0) -> None:
        _meshcat()
        self._log = tempfile.TemporaryFile()
        self.process = subprocess.Popen(
            [sys.executable, "-u", "-c", _SERVER_CODE, LOCALHOST], stdout=subprocess.PIPE,
            stderr=self._log, stdin=subprocess.DEVNULL, start_new_session=True)
        urls: dict[str, str] = {}
        deadline = time.monotonic() + timeout
        while len(urls) < 2 and time.monotonic() < deadline:
            line = self.process.stdout.readline().decode("utf-8").strip()  # type: ignore[union-attr]
            if not line and self.process.poll() is not None:
                break
            key, _, value = line.partition("=")
            if key in ("zmq_url", "web_url"):
                urls[key] = value
        if len(urls) < 2:
            self.close()
            self._log.seek(0)
            raise CoopreachError("the meshcat server did not start: "
                                 + self._log.read().decode("utf-8", "replace")[-2000:])
        self.zmq_url, self.web_url = urls["zmq_url"], urls["web_url"]
        atexit.register(self.close)

    def close(self) -> None:
        """Stop the server process (idempotent)."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(5.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


class Viewer:
    """Both arms of ``system`` in a live meshcat scene served on 127.0.0.1.

    Parameters
    ----------
    system : DualArm
        The arms (load them with ``with_visuals=True`` to see their geometry).
    x_d : ndarray, shape (k,), optional
        Target to mark and frame [m].
    zmq_url : str, optional
        An existing meshcat server; ``None`` starts a :class:`LocalServer`.
    colors : mapping of str to rgba, optional
        Colour per side, see :func:`export_html`.
    open : bool
        Open the viewer in the default web browser.
    """

    def __init__(self, system: DualArm, *, x_d: Any = None, zmq_url: str | None = None,
                 colors: Mapping[str, Any] | None = None, open: bool = False) -> None:
        meshcat = _meshcat()
        self.system = system
        self.server = LocalServer() if zmq_url is None else None
        self.vis = meshcat.Visualizer(zmq_url=zmq_url or self.server.zmq_url)  # type: ignore[union-attr]
        self.url: str = self.vis.url()
        self._kin = _kinematics(system)
        self._colors = colors
        self._x_d = None
        self.reset(reference_configuration(system), x_d=x_d)
        if open:
            self.vis.open()

    def __repr__(self) -> str:
        return f"Viewer({self.system!r}, url={self.url!r})"

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def reset(self, q: Any, *, x_d: Any = None, paths: tuple[Any, Any] | None = None) -> None:
        """Redraw the whole scene at ``q`` with a target and end-point paths (N, 3) [m]."""
        self.vis["robot"].delete()
        for side in SIDES:
            self.vis[side].delete()
        self.vis["target"].delete()
        if x_d is not None:
            x_d = _pad_z(np.asarray(x_d, dtype=float), float(
                frame_transforms(self.system, q)["left/ee"][2, 3]))
        self._x_d = x_d
        points = [p for p in (*(paths or ()), None if x_d is None else x_d[None])
                  if p is not None]
        _draw_scene(self.vis, self.system, np.asarray(q, dtype=float), x_d=x_d, paths=paths,
                    colors=self._colors, points=np.concatenate(points) if points else None)

    def display(self, q: Any) -> dict[str, Matrix]:
        """Move the arms to the stacked configuration ``q`` [rad]; return the frames sent."""
        frames = frame_transforms(self.system, q)
        for path in self._kin.dynamic:
            self.vis[path].set_transform(frames[path])
        return frames

    def show_paths(self, x_left: Any, x_right: Any) -> None:
        """Draw the end-point paths, each (N, 3) world frame [m]."""
        _draw_paths(self.vis, x_left, x_right)

    def replay(self, trajectory: Any, speed: float = 1.0, fps: float = 30.0) -> None:
        """Play ``trajectory`` at ``speed`` × real time, ``fps`` frames per wall-clock second."""
        speed, fps = check_positive_float(speed, "speed"), check_positive_float(fps, "fps")
        _, motion = as_motion(self.system, trajectory)
        self.reset(motion.q[0], x_d=motion.x_d, paths=(motion.x_left, motion.x_right))
        start = time.perf_counter()
        for tau, q in motion.frames(self.system.model, fps, speed):
            delay = start + tau - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            self.display(q)

    def close(self) -> None:
        """Stop the server this viewer started (if any)."""
        if self.server is not None:
            self.server.close()


def replay(system: DualArm | None, trajectory: Any, speed: float = 1.0, *, fps: float = 30.0,
           viewer: Viewer | None = None) -> Viewer:
    """Replay ``trajectory`` (object or ``.npz`` path) in a live viewer; return the viewer."""
    system, _ = as_motion(system, trajectory)
    viewer = viewer or Viewer(system)
    viewer.replay(trajectory, speed=speed, fps=fps)
    return viewer


class LiveView:
    """A simulation callback that shows the arms at ``fps`` frames per simulated second.

    Pass it as ``simulate(..., callback=LiveView(system))``; it is called as
    ``live(t, q, ...)`` and sends a frame only when at least 1/fps seconds of simulated
    time have passed since the last one (the first call always sends). It also draws the
    end-point paths so far.

    Parameters
    ----------
    system : DualArm
        The arms being simulated.
    fps : float
        Frames per second of simulated time [1/s].
    viewer : Viewer, optional
        Where to draw; ``None`` starts a new :class:`Viewer`.
    x_d : ndarray, shape (k,), optional
        Target to mark [m].
    trail : bool
        Draw the end-point paths.
    """

    def __init__(self, system: DualArm, fps: float = 30.0, *, viewer: Any = None,
                 x_d: Any = None, trail: bool = True) -> None:
        self.system = system
        self.period = 1.0 / check_positive_float(fps, "fps")
        self.viewer = viewer if viewer is not None else Viewer(system, x_d=x_d)
        self.trail = trail
        self.frames_sent = 0
        self._t_last = -np.inf
        self._trail: tuple[list[Vector], list[Vector]] = ([], [])

    def __call__(self, t: float, q: Any, *_: Any) -> bool:
        """Show ``q`` (nq,) at simulated time ``t`` [s] if a frame is due; True if sent."""
        if t < self._t_last:  # a new run restarted the clock
            self._t_last, self._trail = -np.inf, ([], [])
        # 1e-9 relative: sample times like k·dt_out carry round-off of ~1e-16·t.
        if t - self._t_last < self.period * (1.0 - 1e-9):
            return False
        frames = self.viewer.display(q)
        self._t_last = t
        self.frames_sent += 1
        if self.trail:
            for side, points in zip(SIDES, self._trail, strict=True):
                points.append(frames[f"{side}/ee"][:3, 3])
            if len(self._trail[0]) >= 2:
                self.viewer.show_paths(np.array(self._trail[0]), np.array(self._trail[1]))
        return True


__all__ = [
    "PARTS",
    "CameraPlacement",
    "LiveView",
    "LocalServer",
    "Motion",
    "Viewer",
    "ViewerInputError",
    "arm_reach",
    "as_motion",
    "camera_placement",
    "export_html",
    "frame_transforms",
    "notebook_html",
    "reference_configuration",
    "replay",
    "resolve_system",
    "scene_box",
    "scene_html",
]
