"""A replay as one self-contained HTML page, with meshcat's ``main.min.js`` inlined.

The page opens offline; :func:`notebook_html` wraps it in an ``<iframe srcdoc=...>``.
"""

from __future__ import annotations

import base64
import hashlib
import html as html_lib
import os
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._checks import check_positive_float
from ..camera import CameraRig
from ..files.atomic import atomic_write
from ..system.dual_arm import DualArm
from ._common import PARTS, _meshcat
from .camera import sampled_configurations
from .carried import OBJECT_PATH
from .drawing import _draw_scene
from .frames import _kinematics, frame_transforms
from .motion import as_motion


class _SceneRecorder:
    """A stand-in for meshcat's ``ViewerWindow`` that records the scene instead of sending it.

    It keeps the scene tree as meshcat's server does and renders it as meshcat's static
    page, with ``main.min.js`` inlined. A triangle mesh sent again (the other arm's copy of
    the same link) is recorded once: later copies carry an empty geometry and the key of
    the first (``userData.coopreachMesh``), and the page's script gives them the first
    one's geometry after loading (:data:`_SHARE_MESHES_JS`), so a pair of identical arms
    costs one arm's meshes.
    """

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()
        self.animation: bytes | None = None
        self.meshes: set[str] = set()

    def _share_mesh(self, obj: dict[str, Any]) -> None:
        """Mark a triangle mesh with its content's key; empty it if that key was seen."""
        from meshcat.geometry import pack_numpy_array

        geometries = obj.get("geometries") or []
        inner = obj.get("object") or {}
        if len(geometries) != 1 or inner.get("type") != "Mesh":
            return
        data = geometries[0].get("data") or {}
        if geometries[0].get("type") != "BufferGeometry" or "index" not in data:
            return
        digest = hashlib.sha1(data["attributes"]["position"]["array"].data)
        digest.update(data["index"]["array"].data)
        key = digest.hexdigest()[:16]
        inner["userData"] = {"coopreachMesh": key}
        if key in self.meshes:
            empty = np.zeros((3, 0), dtype=np.float32)
            geometries[0]["data"] = {"attributes": {"position": pack_numpy_array(empty)}}
        self.meshes.add(key)

    def send(self, command: Any) -> None:
        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        if data["type"] == "set_object":
            self._share_mesh(data["object"])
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
        return _PAGE.format(mainminjs=js.read_text(encoding="utf-8"), commands=commands,
                            share_meshes=_SHARE_MESHES_JS)


_SHARE_MESHES_JS = """      (function () {
        var meshes = {};
        var keyed = [];
        viewer.scene.traverse(function (o) {
          var key = o.userData && o.userData.coopreachMesh;
          if (key === undefined || !o.geometry) return;
          keyed.push(o);
          if (o.geometry.attributes.position.count > 0) meshes[key] = o.geometry;
        });
        keyed.forEach(function (o) {
          var shared = meshes[o.userData.coopreachMesh];
          if (shared && o.geometry !== shared) { o.geometry.dispose(); o.geometry = shared; }
        });
        viewer.set_dirty();
      })();"""
"""The page's script that gives every emptied mesh copy the geometry of its first copy."""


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
{share_meshes}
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
               colors: Mapping[str, Any] | None = None, max_frames: int | None = None,
               camera: CameraRig | None = None) -> str:
    """Return the self-contained HTML page of :func:`export_html` as a string."""
    meshcat = _meshcat()
    fps = check_positive_float(fps, "fps")
    speed = check_positive_float(speed, "speed")
    system, motion = as_motion(system, trajectory)
    motion.frame_count(fps, speed, max_frames)  # refuse before drawing anything
    recorder = _SceneRecorder()
    vis = meshcat.Visualizer(window=recorder)
    carried = motion.carried if "object" in show else None
    points = [motion.x_left, motion.x_right] + ([motion.x_d[None]] if motion.x_d is not None
                                                else [])
    if carried is not None:
        points.append(carried.centres)
    _draw_scene(vis, system, motion.q[0], show=show, x_d=motion.x_d,
                paths=(motion.x_left, motion.x_right), colors=colors,
                points=np.concatenate(points), carried=carried,
                carried_at=None if carried is None else carried.at(float(motion.t[0])),
                camera=camera, framed_qs=sampled_configurations(motion.q))
    if {"robot", "frames"} & set(show) or carried is not None:
        kin = _kinematics(system)
        animation = meshcat.animation.Animation(default_framerate=fps)
        t0 = float(motion.t[0])
        for i, (tau, q) in enumerate(motion.frames(system.model, fps, speed, max_frames)):
            with animation.at_frame(vis, i) as frame:
                for path, T in frame_transforms(system, q).items():
                    drawn = path.startswith("robot/") if "robot" in show else False
                    drawn |= path.endswith("/ee") and "frames" in show
                    if path in kin.dynamic and drawn:
                        frame[path].set_transform(T)
                if carried is not None:
                    frame[OBJECT_PATH].set_transform(carried.at(t0 + speed * tau))
        vis.set_animation(animation, play=True, repetitions=1)
    return recorder.get_scene()


def export_html(system: DualArm | None, trajectory: Any, path: str | os.PathLike[str],
                fps: float = 30.0, *, speed: float = 1.0, show: Collection[str] = PARTS,
                colors: Mapping[str, Any] | None = None, max_frames: int | None = None,
                camera: CameraRig | None = None) -> Path:
    """Write a self-contained HTML replay of ``trajectory`` (opens offline); return its path.

    Parameters
    ----------
    system : DualArm or None
        The arms; ``None`` resolves the ``scenario`` named in a ``.npz`` file.
    trajectory : object or path
        See :func:`~coopreach.visualization.as_motion`.
    path : path
        The ``.html`` file, written atomically (temporary sibling, then ``os.replace``).
    fps : float
        Animation frames per second of playback [1/s].
    speed : float
        Playback speed; 1 is real time, 2 twice as fast.
    show : collection of str
        Parts of :data:`~coopreach.visualization.PARTS` to draw; ``()`` gives an empty
        scene with the same camera. ``"object"`` draws a carrying run's object (a
        trajectory from :func:`~coopreach.visualization.carried_run`), moving with it.
    colors : mapping of str to rgba, optional
        Colour per side (``"left"``, ``"right"``, ``"body"``); ``None`` keeps the URDF's.
    max_frames : int, optional
        Most animation frames to record (duration / speed × fps + 1); ``None`` reads
        ``COOPREACH_MAX_FRAMES``, else :data:`coopreach.budget.DEFAULT_MAX_FRAMES`.
    camera : CameraRig, optional
        The run's cameras (:meth:`Scenario.camera_rig
        <coopreach.scenarios.Scenario.camera_rig>`), drawn as frustums at the target's depth,
        true and as calibrated, when ``show`` holds ``"camera"``
        (:mod:`~coopreach.visualization.frustums`); ``None``: no cameras.

    Raises
    ------
    BudgetExceeded
        If the animation needs more than ``max_frames`` frames (checked before drawing).
    """
    text = scene_html(system, trajectory, fps, speed=speed, show=show, colors=colors,
                      max_frames=max_frames, camera=camera)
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

