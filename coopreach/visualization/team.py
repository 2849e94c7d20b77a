"""A team of N arms in one meshcat scene, every arm in its own colour (issue 29).

The pair's machinery generalised to N arms: each arm's visual geometry under
``robot/arm{i}/…`` (placed by the arm's own Pinocchio model at its slice of the stacked q),
drawn in arm i's colour (:data:`coopreach.team.results.ARM_PALETTE`, the colours of the
team's plot); each end point's path under ``arm{i}/path`` (a line and a tube, the same
colour); the targets of the arms that have one; the camera as for a pair: planar teams from
above, framing the arms' reach, spatial ones along :data:`~.camera.VIEW_DIRECTION_3D`,
framing what their bodies occupy over the run (:func:`~.camera._fit_points`). The scene is
recorded into a static page by the pair's recorder (:mod:`~.html`: meshcat's script
inlined, identical meshes of identical arms sent once) or sent to a live meshcat server.
"""

from __future__ import annotations

import os
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .._checks import Matrix, Vector, check_positive_float
from ..budget import check_frame_count
from ..exceptions import DimensionError
from ..files.atomic import atomic_write
from ..system.arm import reach_bound
from ..team.results import ARM_PALETTE
from ..trajectory import check_finite, check_sample_times
from ._common import _Y_TO_Z, ViewerInputError, _meshcat
from .camera import (
    BODY_SAMPLES,
    CAMERA_MARGIN,
    FIELD_OF_VIEW_DEG,
    CameraPlacement,
    _fit_points,
    _local_corners,
)
from .drawing import (
    BACKGROUND_3D,
    PATH_TUBE_RADIUS,
    _draw_target,
    _shapes,
    path_tube,
)
from .motion import path_indices

TEAM_PARTS = ("robot", "target", "paths")
"""What a team's scene shows: the arms' geometry, the targets and the end-point paths."""


def team_colors(n_arms: int) -> list[int]:
    """Arm i's colour, 0xRRGGBB, for i < ``n_arms`` (distinct for up to 12 arms)."""
    return [ARM_PALETTE[i % len(ARM_PALETTE)] for i in range(n_arms)]


@dataclass
class _ArmScene:
    """One arm's model, data, visual geometry and the meshcat path of each geometry."""

    arm: Any
    data: Any
    visual: Any
    geometry_data: Any
    paths: list[str]
    moving: list[bool]


def _arm_scenes(team: Any) -> list[_ArmScene]:
    out = []
    for i, arm in enumerate(team.arms):
        visual = arm.robot.visual_model
        paths: list[str] = []
        moving: list[bool] = []
        if visual is not None:
            for g in visual.geometryObjects:
                path = base = f"robot/arm{i}/{g.name.replace('/', '_')}"
                while path in paths:
                    path = f"{base}_{len(paths)}"
                paths.append(path)
                moving.append(g.parentJoint != 0)
        out.append(_ArmScene(arm, arm.model.createData(), visual,
                             None if visual is None else pin.GeometryData(visual), paths,
                             moving))
    return out


def team_frame_transforms(team: Any, q: Any, scenes: list[_ArmScene] | None = None
                          ) -> dict[str, Matrix]:
    """World transform (4, 4) of every meshcat path of the team's scene at stacked ``q``.

    ``robot/arm{i}/<geometry>`` for each visual geometry of arm i (its ``oMg``) and
    ``arm{i}/ee`` (the end-point frame); translations in metres, world frame.
    """
    q = team.check_q(q)
    scenes = scenes or _arm_scenes(team)
    out: dict[str, Matrix] = {}
    for i, sc in enumerate(scenes):
        model = sc.arm.model
        qi = q[team.q_slices[i]]
        pin.forwardKinematics(model, sc.data, qi)
        pin.updateFramePlacements(model, sc.data)
        if sc.visual is not None:
            pin.updateGeometryPlacements(model, sc.data, sc.visual, sc.geometry_data)
            for path, placement in zip(sc.paths, sc.geometry_data.oMg, strict=True):
                out[path] = placement.homogeneous.copy()
        out[f"arm{i}/ee"] = sc.data.oMf[sc.arm.ee_frame_id].homogeneous.copy()
    return out


@dataclass(frozen=True)
class TeamMotion:
    """A team's run as the viewer needs it: t (N,), stacked q (N, nq), targets (3,) each."""

    t: Vector
    q: Matrix
    targets: tuple[Vector, ...]

    def sample(self, model: Any, t: float) -> Vector:
        """q(t) interpolated on the combined model's configuration manifold."""
        i = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 1))
        if i == len(self.t) - 1:
            return self.q[i].copy()
        alpha = float(np.clip((t - self.t[i]) / (self.t[i + 1] - self.t[i]), 0.0, 1.0))
        return pin.interpolate(model, self.q[i], self.q[i + 1], alpha)


def team_motion(team: Any, traj: Any) -> TeamMotion:
    """The :class:`TeamMotion` of a run: ``t``, ``q`` and optionally ``x_d`` (one per arm).

    Raises
    ------
    DimensionError
        q is not (N, nq) of the team, t not strictly increasing, a value not finite.
    """
    t = np.asarray(getattr(traj, "t", None), dtype=float)
    q = np.asarray(getattr(traj, "q", None), dtype=float)
    if t.ndim != 1 or len(t) == 0 or q.shape != (len(t), team.nq):
        raise DimensionError(f"team trajectory has t of shape {t.shape} and q of shape "
                             f"{q.shape}; expected (N,) and (N, {team.nq}) = (N, Σ nq of the "
                             f"team {team.model.name!r})")
    check_sample_times(t, "team trajectory", DimensionError)
    check_finite(q, "q", "team trajectory", DimensionError)
    targets = []
    for x_d in getattr(traj, "x_d", ()) or ():
        x_d = np.asarray(x_d, dtype=float)
        if x_d.size and np.all(np.isfinite(x_d)):
            x3 = np.zeros(3)
            x3[:x_d.size] = x_d[:3]
            if not any(np.allclose(x3, other, rtol=0, atol=1e-12) for other in targets):
                targets.append(x3)  # one sphere for a target the arms share
    return TeamMotion(t, q, tuple(targets))


def _camera(team: Any, scenes: list[_ArmScene], motion: TeamMotion, points: Matrix
            ) -> tuple[CameraPlacement, bool]:
    """The view, and whether it is the robot view (spatial arms drawn from meshes)."""
    meshes = not team.planar and any(
        getattr(g.geometry, "num_vertices", 0) > 0 for sc in scenes if sc.visual is not None
        for g in sc.visual.geometryObjects)
    if meshes:  # framed by what the bodies occupy over the run, as a pair of Pandas
        idx = np.unique(np.linspace(0, len(motion.q) - 1, min(BODY_SAMPLES, len(motion.q)))
                        .round().astype(np.intp))
        body = [points]
        for q in motion.q[idx]:
            frames = team_frame_transforms(team, q, scenes)
            for sc in scenes:
                for path, g, moves in zip(sc.paths, sc.visual.geometryObjects, sc.moving,
                                          strict=True):
                    if moves:
                        T = frames[path]
                        body.append(_local_corners(g.geometry) @ T[:3, :3].T + T[:3, 3])
        return _fit_points(np.concatenate(body)), True
    lo, hi = points.min(axis=0), points.max(axis=0)
    for arm in team.arms:  # each arm's reach ball about its first joint
        origin, reach = reach_bound(arm)
        c = np.zeros(3)
        c[:origin.size] = origin[:3]
        lo, hi = np.minimum(lo, c - reach), np.maximum(hi, c + reach)
    if team.planar:
        z = float(np.mean(points[:, 2]))
        lo[2], hi[2] = z, z
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * CAMERA_MARGIN
    half_fov = np.radians(FIELD_OF_VIEW_DEG) / 2
    if team.planar:
        offset = np.array([0.0, 0.0, max(half[0], half[1]) / np.tan(half_fov)])
    else:
        direction = np.array([1.0, 0.55, 0.45]) / np.linalg.norm([1.0, 0.55, 0.45])
        offset = direction * np.linalg.norm(half) / np.sin(half_fov)
    shift = np.eye(4)
    shift[:3, 3] = -centre
    return CameraPlacement(centre, np.eye(4), _Y_TO_Z[:3, :3].T @ offset, shift), False


def draw_team(vis: Any, team: Any, motion: TeamMotion, *, show: Collection[str] = TEAM_PARTS,
              fps: float | None = None, speed: float = 1.0, max_frames: int | None = None
              ) -> list[_ArmScene]:
    """Draw the team at the run's first sample into ``vis``; with ``fps``, its animation.

    ``vis`` is a meshcat visualizer (live, or the HTML recorder). Every geometry of arm i
    gets arm i's colour (:func:`team_colors`), as do its path's line and tube.

    Raises
    ------
    ViewerInputError
        A part not in :data:`TEAM_PARTS`.
    BudgetExceeded
        An animation of more than ``max_frames`` frames (checked before drawing).
    """
    meshcat = _meshcat()
    mg = meshcat.geometry
    unknown = set(show) - set(TEAM_PARTS)
    if unknown:
        raise ViewerInputError(f"cannot show {sorted(unknown)} for a team; the parts are "
                               f"{list(TEAM_PARTS)}")
    count = None
    if fps is not None:
        fps = check_positive_float(fps, "fps")
        speed = check_positive_float(speed, "speed")
        count = check_frame_count(float(motion.t[-1] - motion.t[0]), fps, speed, max_frames)
    scenes = _arm_scenes(team)
    colors = team_colors(team.n_arms)
    idx = path_indices(len(motion.t))
    ends = np.empty((team.n_arms, len(idx), 3))
    for k, j in enumerate(idx):
        frames = team_frame_transforms(team, motion.q[j], scenes)
        for i in range(team.n_arms):
            ends[i, k] = frames[f"arm{i}/ee"][:3, 3]
    points = np.concatenate([ends.reshape(-1, 3), *(x[None] for x in motion.targets)])
    view, robot = _camera(team, scenes, motion, points)
    scale = max(float(np.max(points.max(axis=0) - points.min(axis=0))), 0.1)
    first = team_frame_transforms(team, motion.q[0], scenes)
    if "robot" in show:
        for i, sc in enumerate(scenes):
            if sc.visual is None:
                continue
            material = mg.MeshPhongMaterial(color=colors[i])
            for path, g in zip(sc.paths, sc.visual.geometryObjects, strict=True):
                for k, (shape, T) in enumerate(_shapes(mg, g, sc.arm.robot.package_dirs)):
                    node = vis[path][f"shape_{k}"]
                    node.set_object(shape, material)
                    if not np.allclose(T, np.eye(4)):
                        node.set_transform(T)
                vis[path].set_transform(first[path])
    if "target" in show:
        for k, x_d in enumerate(motion.targets):
            _draw_target(vis if k == 0 else vis[f"target_{k}"], x_d, 0.012 * scale)
    if "paths" in show:
        for i in range(team.n_arms):
            x = ends[i].astype(np.float32)
            if len(x) >= 2:
                vis[f"arm{i}/path"].set_object(mg.Line(
                    mg.PointsGeometry(x.T.copy()), mg.LineBasicMaterial(color=colors[i])))
            tube = path_tube(x, PATH_TUBE_RADIUS * scale)
            if tube is not None:
                vis[f"arm{i}/path_tube"].set_object(mg.TriangularMeshGeometry(*tube),
                                                    mg.MeshLambertMaterial(color=colors[i]))
    for root in ("/meshcat", "/Grid", "/Axes"):
        vis[root].set_transform(view.scene_transform)
    if robot:
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        for key, rgb in (("top_color", BACKGROUND_3D[0]), ("bottom_color", BACKGROUND_3D[1])):
            vis["/Background"].set_property(key, list(rgb))
    vis["/Cameras/default"].set_transform(view.transform)
    vis["/Cameras/default/rotated/<object>"].set_property("position", view.position.tolist())
    if count is not None and "robot" in show:
        moving = {p for sc in scenes for p, m in zip(sc.paths, sc.moving, strict=True) if m}
        animation = meshcat.animation.Animation(default_framerate=fps)
        t0 = float(motion.t[0])
        for k in range(count):
            q = motion.sample(team.model, t0 + speed * k / fps)  # type: ignore[operator]
            with animation.at_frame(vis, k) as frame:
                for path, T in team_frame_transforms(team, q, scenes).items():
                    if path in moving:
                        frame[path].set_transform(T)
        vis.set_animation(animation, play=True, repetitions=1)
    return scenes


def team_scene_html(team: Any, traj: Any, fps: float = 30.0, *, speed: float = 1.0,
                    show: Collection[str] = TEAM_PARTS, max_frames: int | None = None) -> str:
    """The self-contained HTML page of a team's run (meshcat's script inlined, offline).

    Parameters
    ----------
    team : Team
        The arms, loaded with their visual geometry
        (:meth:`TeamScenario.viewer_system <coopreach.scenarios.team.TeamScenario.viewer_system>`).
    traj : TeamTrajectory or object
        ``t`` (N,), stacked ``q`` (N, nq) and optionally ``x_d`` (one target per arm).
    fps, speed, max_frames :
        As :func:`~coopreach.visualization.export_html`.
    show : collection of str
        Parts of :data:`TEAM_PARTS`.
    """
    from .html import _SceneRecorder

    meshcat = _meshcat()
    motion = team_motion(team, traj)
    recorder = _SceneRecorder()
    vis = meshcat.Visualizer(window=recorder)
    draw_team(vis, team, motion, show=show, fps=fps, speed=speed, max_frames=max_frames)
    return recorder.get_scene()


def export_team_html(team: Any, traj: Any, path: str | os.PathLike[str], fps: float = 30.0,
                     **kwargs: Any) -> Path:
    """Write :func:`team_scene_html` to ``path`` atomically; return the path."""
    text = team_scene_html(team, traj, fps, **kwargs)
    path = Path(path)
    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))
    return path


def serve_team(team: Any, traj: Any, fps: float = 30.0, *, speed: float = 1.0,
               show: Collection[str] = TEAM_PARTS, max_frames: int | None = None
               ) -> tuple[Any, str]:
    """Replay a team's run in meshcat on a new local server; ``(server, url)``.

    The caller closes the server (:meth:`LocalServer.close
    <coopreach.visualization.LocalServer.close>`); it is closed here if drawing fails.
    """
    from .server import LocalServer

    meshcat = _meshcat()
    motion = team_motion(team, traj)
    server = LocalServer()
    try:
        vis = meshcat.Visualizer(zmq_url=server.zmq_url)
        draw_team(vis, team, motion, show=show, fps=fps, speed=speed, max_frames=max_frames)
        return server, vis.url()
    except BaseException:
        server.close()
        raise
