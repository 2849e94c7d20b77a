"""The live viewer: both arms in a meshcat scene on a local server, moved as time passes.

:meth:`Viewer.replay` (and :func:`replay`) plays a finished trajectory; :class:`LiveView`
is a simulation callback that shows the arms while they are simulated.
"""

from __future__ import annotations

import time
from collections.abc import Collection, Mapping
from typing import Any

import numpy as np

from .._checks import Matrix, Vector, check_positive_float
from ..camera import CameraRig
from ..system.dual_arm import DualArm
from ._common import PARTS, SIDES, _meshcat
from .camera import sampled_configurations, scene_box
from .carried import OBJECT_PATH, CarriedBody
from .drawing import PATH_TUBE_RADIUS, _draw_paths, _draw_scene
from .frames import _kinematics, frame_transforms, reference_configuration
from .frustums import CAMERA_PATH
from .motion import _pad_z, as_motion
from .server import LocalServer


class Viewer:
    """Both arms of ``system`` in a live meshcat scene served on 127.0.0.1.

    Parameters
    ----------
    system : DualArm
        The arms (load them with ``with_visuals=True`` to see their geometry).
    x_d : ndarray, shape (k,), optional
        Target to mark and frame [m].
    zmq_url : str, optional
        An existing meshcat server; ``None`` starts a :class:`~coopreach.visualization.LocalServer`.
    colors : mapping of str to rgba, optional
        Colour per side, see :func:`~coopreach.visualization.export_html`.
    open : bool
        Open the viewer in the default web browser.
    show : collection of str
        Parts of :data:`~coopreach.visualization.PARTS` to draw (as for
        :func:`~coopreach.visualization.export_html`).
    """

    def __init__(self, system: DualArm, *, x_d: Any = None, zmq_url: str | None = None,
                 colors: Mapping[str, Any] | None = None, open: bool = False,
                 show: Collection[str] = PARTS) -> None:
        meshcat = _meshcat()
        self.system = system
        self.server = LocalServer() if zmq_url is None else None
        self.vis = meshcat.Visualizer(zmq_url=zmq_url or self.server.zmq_url)  # type: ignore[union-attr]
        self.url: str = self.vis.url()
        self._kin = _kinematics(system)
        self._colors = colors
        self._show = tuple(show)
        lo, hi = scene_box(system)
        self._tube_radius = PATH_TUBE_RADIUS * max(float(np.max(hi - lo)), 0.1)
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

    def reset(self, q: Any, *, x_d: Any = None, paths: tuple[Any, Any] | None = None,
              carried: CarriedBody | None = None, camera: CameraRig | None = None,
              framed_qs: Any = None) -> None:
        """Redraw the whole scene at ``q`` with a target, end-point paths and a held object.

        ``paths`` are (N, 3) world frame [m]; ``carried`` (a carrying run's object) is drawn
        at its first placement; ``camera`` (a scenario's rig) as its frustums, true and as
        calibrated (:mod:`~coopreach.visualization.frustums`). Spatial arms are framed as
        they are at ``framed_qs`` (K, nq) [rad] (default ``q``; :meth:`replay` passes a few
        configurations of its run).
        """
        self.vis["robot"].delete()
        for side in SIDES:
            self.vis[side].delete()
        self.vis["target"].delete()
        self.vis[OBJECT_PATH].delete()
        self.vis[CAMERA_PATH].delete()
        if x_d is not None:
            x_d = _pad_z(np.asarray(x_d, dtype=float), float(
                frame_transforms(self.system, q)["left/ee"][2, 3]))
        self._x_d = x_d
        points = [p for p in (*(paths or ()), None if x_d is None else x_d[None],
                              None if carried is None else carried.centres)
                  if p is not None]
        _draw_scene(self.vis, self.system, np.asarray(q, dtype=float), show=self._show,
                    x_d=x_d, paths=paths,
                    colors=self._colors, points=np.concatenate(points) if points else None,
                    carried=carried, camera=camera, framed_qs=framed_qs)

    def display(self, q: Any, carried_at: Any = None) -> dict[str, Matrix]:
        """Move the arms to ``q`` [rad] (and the held object to ``carried_at``); return frames.

        ``q`` is the stacked configuration; ``carried_at`` a (4, 4) world placement of the
        object of a carrying run. Returns the arms' frames sent.
        """
        frames = frame_transforms(self.system, q)
        for path in self._kin.dynamic:
            self.vis[path].set_transform(frames[path])
        if carried_at is not None:
            self.vis[OBJECT_PATH].set_transform(np.asarray(carried_at, dtype=float))
        return frames

    def show_paths(self, x_left: Any, x_right: Any) -> None:
        """Draw the end-point paths, each (N, 3) world frame [m]."""
        if "paths" in self._show:
            _draw_paths(self.vis, x_left, x_right, tube_radius=self._tube_radius)

    def replay(self, trajectory: Any, speed: float = 1.0, fps: float = 30.0,
               max_frames: int | None = None, camera: CameraRig | None = None) -> None:
        """Play ``trajectory`` at ``speed`` × real time, ``fps`` frames per wall-clock second.

        At most ``max_frames`` frames (``None``: ``COOPREACH_MAX_FRAMES``, else
        :data:`coopreach.budget.DEFAULT_MAX_FRAMES`); above, BudgetExceeded is raised
        before anything is drawn. ``camera``: the run's cameras, drawn as in :meth:`reset`.
        """
        speed, fps = check_positive_float(speed, "speed"), check_positive_float(fps, "fps")
        _, motion = as_motion(self.system, trajectory)
        motion.frame_count(fps, speed, max_frames)
        carried = motion.carried
        self.reset(motion.q[0], x_d=motion.x_d, paths=(motion.x_left, motion.x_right),
                   carried=carried, camera=camera,
                   framed_qs=sampled_configurations(motion.q))
        start = time.perf_counter()
        for tau, q in motion.frames(self.system.model, fps, speed, max_frames):
            delay = start + tau - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            self.display(q, None if carried is None else carried.at(
                float(motion.t[0]) + speed * tau))

    def close(self) -> None:
        """Stop the server this viewer started (if any)."""
        if self.server is not None:
            self.server.close()


def replay(system: DualArm | None, trajectory: Any, speed: float = 1.0, *, fps: float = 30.0,
           viewer: Viewer | None = None, max_frames: int | None = None,
           camera: CameraRig | None = None) -> Viewer:
    """Replay ``trajectory`` (object or ``.npz`` path) in a live viewer; return the viewer.

    The trajectory and the frame budget (see :meth:`Viewer.replay`) are checked before a
    server starts; ``camera`` is the run's cameras (:meth:`Viewer.reset`).
    """
    speed, fps = check_positive_float(speed, "speed"), check_positive_float(fps, "fps")
    system, motion = as_motion(system, trajectory)
    motion.frame_count(fps, speed, max_frames)
    viewer = viewer or Viewer(system)
    viewer.replay(trajectory, speed=speed, fps=fps, max_frames=max_frames, camera=camera)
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

